"""
Tiles, the sensory-motor map that stacks them, and its YAML file (II-B.3, II-C.2).

A tile is the pose a set of weights was explored in plus the lateral weight table,
one row per sensor unit and one column per DoF. The map selects the tile whose pose
is nearest to the current joint pose (Euclidean distance, joints matched by name).

A tile may also hold each unit's Jacobian in its own frame (``jacobian``, units x 3 x
DoFs, m/rad), which the ``regression`` weight method estimates, and what each unit's
accelerometer read at rest before the pose's excitation (``gravity``, units x 3, m/s^2,
the unit's frame: the reaction to gravity, +9.81 m/s^2 up), from which ``core.calibration``
finds where each unit sits on the robot.

The file (see the README) is YAML::

    format: skin_reflex/sensory_motor_map
    version: 3                          # versions 1 (no jacobian) and 2 (no gravity) load
    su_ids: [1, 2, ...]                 # row order of every ``lateral`` table
    dof_names: [joint_a, joint_b, ...]  # column order, and order of every ``pose``
    tiles:
      - pose: [0.0, 0.5, ...]
        lateral: [[w_1a, w_1b, ...], ...]
        duration_s: 11.8
        created: '2026-12-12T14:00:00+00:00'
        method: paper_eq6
        jacobian: [[[c_1xa, ...], [c_1ya, ...], [c_1za, ...]], ...]   # if the tile has one
        gravity: [[g_1x, g_1y, g_1z], ...]                           # if the tile has it
    tile_count: 1                       # written last: a truncated file lacks it
"""

from dataclasses import dataclass, field, replace
import datetime
import math
import os

import numpy as np
from skin_reflex.wire.atomic import write_text
from skin_reflex.wire.yaml_text import dump_yaml_text, read_yaml_file

FILE_FORMAT = 'skin_reflex/sensory_motor_map'
FILE_VERSION = 3
READABLE_VERSIONS = (1, 2, 3)    # version 1: no jacobian; version 2: no gravity
# eq. 6: |w| = Az / (Ax + Ay + Az) can be 1 at the most
MAX_ABS_LATERAL_WEIGHT = 1.0
# no joint of an arm moves a point of it 10 m per radian
MAX_ABS_JACOBIAN_M_PER_RAD = 10.0
# an accelerometer at rest reads gravity: a unit's reading beyond this is no rest
MAX_REST_ACCEL_M_S2 = 50.0


# where the map server's active tile comes from (its tile_source): the nearest explored
# tile, the calibrated skin model's tile of the pose (core.model_tile), or either
EXPLORED, SKIN_MODEL, AUTO = 'explored', 'skin_model', 'auto'
TILE_SOURCES = (EXPLORED, SKIN_MODEL, AUTO)


class MapError(ValueError):
    """A tile, map or map file that is inconsistent; the message says what is wrong."""


def _now_iso():
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')


@dataclass
class Tile:
    """One explored pose: its joint positions and its lateral weight table."""

    su_ids: tuple
    dof_names: tuple
    pose: np.ndarray       # (dofs,) joint positions in dof_names order, rad
    lateral: np.ndarray    # (units, dofs) lateral weights
    duration_s: float = 0.0
    created: str = field(default_factory=_now_iso)
    method: str = 'paper_eq6'
    jacobian: np.ndarray = None   # (units, 3, dofs) m/rad in the units' frames, or None
    gravity: np.ndarray = None    # (units, 3) m/s^2 at rest in the units' frames, or None

    def __post_init__(self):
        self.su_ids = tuple(int(i) for i in self.su_ids)
        self.dof_names = tuple(str(n) for n in self.dof_names)
        self.pose = np.asarray(self.pose, dtype=np.float64)
        self.lateral = np.asarray(self.lateral, dtype=np.float64)
        _check_labels(self.su_ids, self.dof_names)
        n_units, n_dofs = len(self.su_ids), len(self.dof_names)
        if self.pose.shape != (n_dofs,):
            raise MapError(f'pose has shape {self.pose.shape}, expected ({n_dofs},) for '
                           f'{n_dofs} dof_names')
        if self.lateral.shape != (n_units, n_dofs):
            raise MapError(f'lateral table has shape {self.lateral.shape}, expected '
                           f'({n_units}, {n_dofs}) for {n_units} su_ids x {n_dofs} dof_names')
        if not (np.all(np.isfinite(self.pose)) and np.all(np.isfinite(self.lateral))):
            raise MapError('pose and lateral weights must be finite numbers')
        if np.any(np.abs(self.lateral) > MAX_ABS_LATERAL_WEIGHT):
            raise MapError(f'a lateral weight of {np.max(np.abs(self.lateral)):.3g} is beyond '
                           f'the {MAX_ABS_LATERAL_WEIGHT:g} that eq. 6 allows')
        if not (math.isfinite(self.duration_s) and self.duration_s >= 0.0):
            raise MapError(f'duration_s must be a non-negative number, got {self.duration_s}')
        if self.jacobian is not None:
            self.jacobian = np.asarray(self.jacobian, dtype=np.float64)
            if self.jacobian.shape != (n_units, 3, n_dofs):
                raise MapError(f'jacobian has shape {self.jacobian.shape}, expected '
                               f'({n_units}, 3, {n_dofs}) for {n_units} su_ids x 3 axes x '
                               f'{n_dofs} dof_names')
            check_jacobian_values(self.jacobian)
        if self.gravity is not None:
            self.gravity = np.asarray(self.gravity, dtype=np.float64)
            if self.gravity.shape != (n_units, 3):
                raise MapError(f'gravity has shape {self.gravity.shape}, expected '
                               f'({n_units}, 3) for {n_units} su_ids x 3 axes')
            if not np.all(np.isfinite(self.gravity)) or np.any(
                    np.abs(self.gravity) > MAX_REST_ACCEL_M_S2):
                raise MapError(f'gravity entries must be finite and within '
                               f'{MAX_REST_ACCEL_M_S2:g} m/s^2')

    def pose_by_name(self):
        """Return the pose as {joint name: position}."""
        return dict(zip(self.dof_names, self.pose.tolist()))

    def reordered(self, su_ids, dof_names):
        """Return this tile with rows and columns in the given order (same sets only)."""
        su_ids, dof_names = tuple(su_ids), tuple(dof_names)
        if set(su_ids) != set(self.su_ids) or len(su_ids) != len(self.su_ids):
            raise MapError(f'tile units {sorted(self.su_ids)} do not match the map units '
                           f'{sorted(su_ids)}')
        if set(dof_names) != set(self.dof_names) or len(dof_names) != len(self.dof_names):
            raise MapError(f'tile joints {sorted(self.dof_names)} do not match the map joints '
                           f'{sorted(dof_names)}')
        rows = [self.su_ids.index(i) for i in su_ids]
        cols = [self.dof_names.index(n) for n in dof_names]
        jacobian = (None if self.jacobian is None
                    else self.jacobian[rows][:, :, cols])
        gravity = None if self.gravity is None else self.gravity[rows]
        return Tile(su_ids, dof_names, self.pose[cols], self.lateral[np.ix_(rows, cols)],
                    self.duration_s, self.created, self.method, jacobian, gravity)


# a pose closer than this to a tile's is on it (a blend of that tile alone)
ON_TILE_RAD = 1e-9


@dataclass
class Blend:
    """The k nearest tiles blended (``SensoryMotorMap.blend``), nearest first."""

    indices: list          # the tiles' indices in the map
    weights: list          # their weights, summing to 1
    distances: list        # their distances to the pose, rad
    lateral: np.ndarray    # (units, dofs), the weighted sum of their tables
    jacobian: np.ndarray   # (units, 3, dofs), or None when one of them has none


def check_jacobian_values(jacobian):
    """Raise MapError unless every entry of a tile's Jacobians is finite and possible."""
    if not np.all(np.isfinite(jacobian)) or np.any(
            np.abs(jacobian) > MAX_ABS_JACOBIAN_M_PER_RAD):
        raise MapError(f'jacobian entries must be finite and within '
                       f'{MAX_ABS_JACOBIAN_M_PER_RAD:g} m/rad')


def tile_dict(tile):
    """Return a tile's entry of the map file (its Jacobian and gravity if it has them)."""
    entry = {'pose': tile.pose.tolist(), 'lateral': tile.lateral.tolist(),
             'duration_s': float(tile.duration_s), 'created': tile.created,
             'method': tile.method}
    if tile.jacobian is not None:
        entry['jacobian'] = tile.jacobian.tolist()
    if tile.gravity is not None:
        entry['gravity'] = tile.gravity.tolist()
    return entry


def _check_labels(su_ids, dof_names):
    if len(set(su_ids)) != len(su_ids):
        raise MapError(f'su_ids contain duplicates: {list(su_ids)}')
    if len(set(dof_names)) != len(dof_names):
        raise MapError(f'dof_names contain duplicates: {list(dof_names)}')


class SensoryMotorMap:
    """The stack of tiles; all share one unit order and one joint order."""

    def __init__(self, su_ids=(), dof_names=(), same_pose_tolerance_rad=1e-3):
        self.su_ids = tuple(int(i) for i in su_ids)
        self.dof_names = tuple(str(n) for n in dof_names)
        _check_labels(self.su_ids, self.dof_names)
        self.same_pose_tolerance_rad = same_pose_tolerance_rad
        self.tiles = []

    def __len__(self):
        return len(self.tiles)

    def add(self, tile):
        """Add a tile, or replace the tile of the same pose; return (index, replaced)."""
        if not self.tiles and not self.su_ids:
            self.su_ids, self.dof_names = tile.su_ids, tile.dof_names
        tile = tile.reordered(self.su_ids, self.dof_names)
        for index, old in enumerate(self.tiles):
            if np.linalg.norm(old.pose - tile.pose) <= self.same_pose_tolerance_rad:
                self.tiles[index] = tile
                return index, True
        self.tiles.append(tile)
        return len(self.tiles) - 1, False

    def renamed_joints(self, names):
        """
        Return this map with its joints renamed ({old name: new name}; others keep theirs).

        Raise MapError when a name to rename is not a joint of the map, or when two
        joints would end with one name.
        """
        unknown = sorted(set(names) - set(self.dof_names))
        if unknown:
            raise MapError(f'the map has no joints {unknown}; its joints are '
                           f'{list(self.dof_names)}')
        dof_names = [names.get(n, n) for n in self.dof_names]
        renamed = SensoryMotorMap(self.su_ids, dof_names, self.same_pose_tolerance_rad)
        renamed.tiles = [replace(t, dof_names=tuple(names.get(n, n) for n in t.dof_names))
                         for t in self.tiles]
        return renamed

    def clear(self):
        """Remove every tile (the unit and joint order stay)."""
        self.tiles = []

    def copy(self):
        """Return a map of the same tiles (the tiles shared: they are not changed in place)."""
        other = SensoryMotorMap(self.su_ids, self.dof_names, self.same_pose_tolerance_rad)
        other.tiles = list(self.tiles)
        return other

    def pose_vector(self, joint_positions):
        """Return the map's dof_names positions from a {joint name: position} mapping."""
        missing = [n for n in self.dof_names if n not in joint_positions]
        if missing:
            raise MapError(f'joint pose lacks the map joints {missing}')
        return np.array([float(joint_positions[n]) for n in self.dof_names])

    def nearest(self, joint_positions):
        """Return (index, tile, distance) of the tile nearest to a joint pose, or None."""
        if not self.tiles:
            return None
        current = self.pose_vector(joint_positions)
        poses = np.stack([t.pose for t in self.tiles])
        distances = np.linalg.norm(poses - current, axis=1)
        index = int(np.argmin(distances))
        return index, self.tiles[index], float(distances[index])

    def blend(self, joint_positions, k):
        """
        Return the k nearest tiles blended by inverse distance: a Blend, or None if empty.

        Beyond the paper (issue #10's ``tile_blending``): the weights are Shepard's,
        w_i ~ 1/d_i - 1/d_(k+1), with the distance of the next tile out as the cut-off,
        so that a tile enters and leaves the blend with weight 0 and the table never
        jumps where the nearest tiles change, as the nearest tile alone does. A pose on
        a tile (d = 0) is that tile; with k tiles or fewer, plain 1/d. The Jacobians
        are blended when every blended tile has them, else the blend has none.
        """
        if not self.tiles:
            return None
        current = self.pose_vector(joint_positions)
        distances = np.linalg.norm(np.stack([t.pose for t in self.tiles]) - current, axis=1)
        order = np.argsort(distances, kind='stable')
        nearest = order[:k]
        d = distances[nearest]
        if d[0] < ON_TILE_RAD:
            weights = np.zeros(len(nearest))
            weights[0] = 1.0
        else:
            cutoff = 1.0 / distances[order[k]] if len(order) > k else 0.0
            weights = np.maximum(1.0 / d - cutoff, 0.0)
            if not weights.sum() > 0.0:         # the k nearest all as far as the next
                weights = np.ones(len(nearest))
            weights = weights / weights.sum()
        tiles = [self.tiles[i] for i in nearest]
        lateral = np.tensordot(weights, np.stack([t.lateral for t in tiles]), axes=1)
        jacobian = None
        if all(t.jacobian is not None for t in tiles):
            jacobian = np.tensordot(weights, np.stack([t.jacobian for t in tiles]), axes=1)
        return Blend([int(i) for i in nearest], weights.tolist(), d.tolist(), lateral,
                     jacobian)

    # --- the file --------------------------------------------------------------------

    def to_dict(self):
        """Return the map as the plain structure its YAML file holds."""
        return {
            'format': FILE_FORMAT,
            'version': FILE_VERSION,
            'su_ids': list(self.su_ids),
            'dof_names': list(self.dof_names),
            'tiles': [tile_dict(t) for t in self.tiles],
            'tile_count': len(self.tiles),
        }

    @classmethod
    def from_dict(cls, data):
        """Return the map a file's structure describes, or raise MapError saying why not."""
        if not isinstance(data, dict):
            raise MapError('the map file does not hold a YAML mapping')
        if data.get('format') != FILE_FORMAT:
            raise MapError(f'format is {data.get("format")!r}, expected {FILE_FORMAT!r}')
        if data.get('version') not in READABLE_VERSIONS:
            raise MapError(f'unsupported version {data.get("version")!r} '
                           f'(this build reads versions {list(READABLE_VERSIONS)})')
        for key in ('su_ids', 'dof_names', 'tiles'):
            if not isinstance(data.get(key), list):
                raise MapError(f'{key!r} is missing or is not a list')
        if not all(isinstance(i, int) and not isinstance(i, bool) for i in data['su_ids']):
            raise MapError('su_ids must be integers')
        if not all(isinstance(n, str) for n in data['dof_names']):
            raise MapError('dof_names must be strings')
        if data.get('tile_count') != len(data['tiles']):
            raise MapError(f'tile_count is {data.get("tile_count")!r} but the file holds '
                           f'{len(data["tiles"])} tiles (truncated?)')
        smmap = cls(data['su_ids'], data['dof_names'])
        for index, raw in enumerate(data['tiles']):
            try:
                if not isinstance(raw, dict):
                    raise MapError('is not a mapping')
                for key in ('pose', 'lateral', 'duration_s'):
                    if key not in raw:
                        raise MapError(f'lacks {key!r}')
                if 'jacobian' in raw and data['version'] < 2:
                    raise MapError('holds a jacobian, which a version 1 file cannot')
                if 'gravity' in raw and data['version'] < 3:
                    raise MapError(f'holds gravity, which a version {data["version"]} file '
                                   'cannot')
                try:
                    pose = np.array(raw['pose'], dtype=np.float64)
                    lateral = np.array(raw['lateral'], dtype=np.float64)
                    duration_s = float(raw['duration_s'])
                    jacobian = (np.array(raw['jacobian'], dtype=np.float64)
                                if raw.get('jacobian') is not None else None)
                    gravity = (np.array(raw['gravity'], dtype=np.float64)
                               if raw.get('gravity') is not None else None)
                except (TypeError, ValueError) as err:
                    raise MapError(f'holds a value that is not a number or a ragged table '
                                   f'({err})') from None
                tile = Tile(smmap.su_ids, smmap.dof_names, pose, lateral, duration_s,
                            str(raw.get('created', '')), str(raw.get('method', 'unknown')),
                            jacobian, gravity)
            except MapError as err:
                raise MapError(f'tile {index} {err}') from None
            smmap.tiles.append(tile)
        return smmap

    def save(self, path):
        """Write the map file atomically: a temporary file beside it, then a rename."""
        text = dump_yaml_text(self.to_dict(), sort_keys=False, default_flow_style=None)
        write_text(path, text)

    @staticmethod
    def remove_temporary_files(path):
        """Remove the temporary files an interrupted save left beside path; return them."""
        directory = os.path.dirname(os.path.abspath(path))
        prefix = '.' + os.path.basename(path) + '.'
        removed = []
        try:
            names = os.listdir(directory)
        except OSError:
            return removed
        for name in names:
            full = os.path.join(directory, name)
            # mkstemp's names: the prefix and 8 random characters
            if name.startswith(prefix) and len(name) == len(prefix) + 8 \
                    and os.path.isfile(full) and not os.path.islink(full):
                try:
                    os.unlink(full)
                    removed.append(full)
                except OSError:
                    pass
        return removed

    @classmethod
    def load(cls, path):
        """Return the map in a file, or raise MapError saying what is wrong with it."""
        data = read_yaml_file(path, 'map file', MapError)
        try:
            return cls.from_dict(data)
        except MapError as err:
            raise MapError(f'map file {path}: {err}') from None
