"""
The tile's texts on the graph: a new tile, the answer to it, the active tile's info.

- ``/sensory_motor_map/new_tile`` (std_msgs/String, YAML): the explorer's tile, as a map
  file's tile entry (``core.smmap.tile_dict``) with its ``su_ids`` and ``dof_names`` and
  the request's ``id``;
- ``/sensory_motor_map/tile_result`` (String, YAML): ``id``, ``stored`` (bool),
  ``message``: the map server's answer to it;
- ``/sensory_motor_map/active_tile_info`` (String, YAML): the active tile's ``index``,
  ``distance`` (rad, to 12 significant digits), ``pose`` by joint name, the table's
  row and column labels ``su_ids`` and ``dof_names``, the map's ``tiles``, the tile's
  ``method``, whether it has a Jacobian, the digests of its table and Jacobians
  (``tile_identity``: which arrays it goes with), and with tile blending the ``blend``.

Every text is read with the limits of ``wire.yaml_text``.
"""

import math
import zlib

import numpy as np
from skin_reflex.core.smmap import MapError, Tile, tile_dict
from skin_reflex.wire.yaml_text import dump_yaml_text, load_yaml_text


class TileRefused(MapError):
    """A new_tile message that cannot be stored; ``request_id`` is its id, if it had one."""

    def __init__(self, message, request_id=''):
        super().__init__(message)
        self.request_id = request_id


def tile_to_yaml(tile, request_id=''):
    """Return the new_tile message text of a tile."""
    return dump_yaml_text({'id': request_id, 'su_ids': list(tile.su_ids),
                           'dof_names': list(tile.dof_names), **tile_dict(tile)},
                          default_flow_style=None)


def tile_from_yaml(text):
    """Return (request id, Tile) of a new_tile message, or raise TileRefused saying why not."""
    try:
        data = load_yaml_text(text, 'tile message', MapError)
    except MapError as err:
        raise TileRefused(str(err)) from None
    if not isinstance(data, dict):
        raise TileRefused('tile message is not a YAML mapping')
    request_id = str(data.get('id', ''))   # the answer names it, refused or not
    missing = [k for k in ('su_ids', 'dof_names', 'pose', 'lateral') if k not in data]
    if missing:
        raise TileRefused(f'tile message lacks {missing}', request_id)
    try:
        jacobian, gravity = data.get('jacobian'), data.get('gravity')
        tile = Tile(data['su_ids'], data['dof_names'], np.array(data['pose'], dtype=float),
                    np.array(data['lateral'], dtype=float), float(data.get('duration_s', 0.0)),
                    str(data.get('created', '')), str(data.get('method', 'unknown')),
                    None if jacobian is None else np.array(jacobian, dtype=float),
                    None if gravity is None else np.array(gravity, dtype=float))
    except (TypeError, ValueError) as err:
        raise TileRefused(f'tile message holds a bad value: {err}', request_id) from None
    return request_id, tile


def tile_result_text(request_id, stored, message):
    """Return the tile_result message text: the answer to a new tile."""
    return dump_yaml_text({'id': request_id, 'stored': stored, 'message': message})


def parse_tile_result(text):
    """Return {'id', 'stored', 'message'} of a tile_result text; ValueError if it is not one."""
    try:
        result = load_yaml_text(text, 'tile result')
        return {'id': str(result['id']), 'stored': bool(result['stored']),
                'message': str(result['message'])}
    except (KeyError, TypeError) as err:
        raise ValueError(f'tile result lacks {err}') from None


def array_digest(values):
    """Return the CRC-32 of an array as a Float32MultiArray carries it (float32 bytes)."""
    return zlib.crc32(np.ascontiguousarray(values, dtype=np.float32).tobytes())


def tile_identity(lateral, jacobian=None):
    """
    Return the info's identity of a tile: the digests of its table and its Jacobians.

    The table, its info and its Jacobians go out on three topics and may come in any
    order: a reader takes them as one tile only when the info's digests are those of
    the arrays in hand (``core.mixer``).
    """
    return {'table_crc32': array_digest(lateral),
            'jacobian_crc32': None if jacobian is None else array_digest(jacobian)}


def tile_info(index, distance, tile, su_ids, dof_names, tiles, lateral, jacobian, **extra):
    """Return the active_tile_info of a map's active tile (the arrays it goes with)."""
    return {'index': index, 'distance': info_distance(distance), 'pose': tile.pose_by_name(),
            'su_ids': list(su_ids), 'dof_names': list(dof_names), 'tiles': tiles,
            'method': tile.method, 'jacobian': jacobian is not None,
            **tile_identity(lateral, jacobian), **extra}


def info_distance(distance):
    """
    Return a distance as the info gives it: to 12 significant digits.

    An arm at rest reads a distance that differs in its last bits from one selection to
    the next; so rounded, the info of a period is the last one's.
    """
    return float(f'{float(distance):.12g}')


def tile_info_text(*args, **extra):
    """Return the active_tile_info text of a map's active tile (``tile_info``'s arguments)."""
    return _info_text(tile_info(*args, **extra))


def _info_text(info):
    return dump_yaml_text(info, default_flow_style=None)


class TileInfoTexts:
    """
    ``tile_info_text`` for its publisher, every period; a repeat is not written again.

    An info equal to the last one (an arm at rest on its tile) gives the last text: one
    of a thousand units' ids is slow to write (doc/benchmarks.md).
    """

    def __init__(self):
        self._info, self._text = None, None

    def text(self, *args, **extra):
        info = tile_info(*args, **extra)
        if info != self._info:
            self._info, self._text = info, _info_text(info)
        return self._text


def parse_tile_info(text):
    """Return the info of an active_tile_info text; ValueError saying why it is not one."""
    try:
        info = load_yaml_text(text, 'active tile info')
        info['su_ids'] = [int(u) for u in info['su_ids']]
        info['dof_names'] = [str(n) for n in info['dof_names']]
        info['distance'] = float(info['distance'])
        info['table_crc32'] = int(info['table_crc32'])
        info['jacobian_crc32'] = (None if info.get('jacobian_crc32') is None
                                  else int(info['jacobian_crc32']))
    except (KeyError, TypeError) as err:
        raise ValueError(f'active tile info lacks or mistypes {err}') from None
    if not math.isfinite(info['distance']) or info['distance'] < 0.0:
        # NaN > limit is False: a NaN distance would pass the distance check
        raise ValueError(f'distance {info["distance"]} is not a distance')
    return info
