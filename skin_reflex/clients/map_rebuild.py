"""
``python -m skin_reflex map rebuild BAG --out MAP``: the tiles of the explorations in a bag.

Everything the explorer used is on the graph, so a recorded exploration can be computed
again offline, with the method used online or another one. What a bag must hold
(``python -m skin_reflex record --topics`` with ``REBUILD_TOPICS``):

- ``/pose_explorer/progress``: ``<label>: dof d/n <joint>`` as each joint's pattern begins
  (``(retry k)`` when it is played again) and ``aborted: ...`` when an exploration stops;
- ``/skin/units`` (the row order) and ``/skin/accel`` (the frames);
- ``/joint_states``: the pose (the last state before ``dof 1/n``) and the joint motion
  (the regression's Jacobian, kept in every tile).

Each joint's record is what the explorer took: the ``pre_s + duration_s + post_s``
seconds of frames at ``skin_rate_hz`` from the first one it recorded, which its
``recorded`` line names by ``frame_digest``, turned into a column of the tile by the same
functions (``core.exploration``: ``fill_gaps``, ``joint_column``): the same weights, to
the bit. Without that line (a bag of an older explorer), or where the bag lacks that
frame, the record is the frames that arrived after the joint's progress line (the
explorer publishes the line and starts recording at once; the recorder sees both streams
in nearly the order the explorer did, a few frames off on a busy machine), and the tile's
line in the report says which joints were so aligned. The pattern's parameters are the
explorer's defaults. ``/sensory_motor_map/new_tile``, when
recorded, holds the tiles the explorer sent: each rebuilt tile is compared with its own.
"""

from dataclasses import dataclass, field

import numpy as np
from rclpy.serialization import deserialize_message
from skin_reflex.core.exploration import (check_weight_method, ExplorationAborted, fill_gaps,
                                          joint_column, MIN_FRAME_SHARE, rest_gravity)
from skin_reflex.core.names import METHOD_PAPER, METHOD_REGRESSION
from skin_reflex.core.smmap import MapError, SensoryMotorMap, Tile
from skin_reflex.ros import messages
from skin_reflex.ros.parameters.tables import POSE_EXPLORER
from skin_reflex.wire.bag import BagError, BagReader
from skin_reflex.wire.progress import DofLine, frame_digest, parse_line, RecordedLine
from skin_reflex.wire.tile_message import tile_from_yaml
from std_msgs.msg import String, UInt16MultiArray

PROGRESS, UNITS, ACCEL, JOINT_STATES, NEW_TILE = ('/' + t for t in (
    messages.EXPLORER_PROGRESS, messages.SKIN_UNITS, messages.SKIN_ACCEL,
    messages.JOINT_STATES, messages.NEW_TILE))
REBUILD_TOPICS = (PROGRESS, UNITS, ACCEL, JOINT_STATES, NEW_TILE)
DEFAULTS = {row.name: row.default for row in POSE_EXPLORER}
# a joint state this soon after an exploration began still gives its pose: the explorer
# reads it, then holds the arm still, before the first pattern
POSE_AFTER_NS = 50_000_000
# how far from where the progress line falls a record's first frame is looked for
SEARCH_FRAMES = 500


class RebuildError(RuntimeError):
    """A bag from which no map can be rebuilt; the message says what is missing."""


@dataclass
class Exploration:
    """One pose's exploration as the progress lines tell it: when each joint began."""

    label: str
    joints: list
    start_ns: int                                  # receive time of 'dof 1/n'
    joint_start_ns: dict = field(default_factory=dict)   # joint -> its last attempt's line
    first_frame: dict = field(default_factory=dict)      # joint -> its record's digest
    aborted: str = ''


def find_explorations(progress):
    """Return the Explorations of [(receive time, progress text)], in order."""
    explorations, current = [], None
    for stamp_ns, text in progress:
        line = parse_line(text)
        if line == 'aborted':
            if current is not None:
                current.aborted = text
                explorations.append(current)
                current = None
            continue
        if isinstance(line, RecordedLine):
            of = line.of
            if current is not None and of is not None and of.n == len(current.joints) \
                    and current.joints[of.d - 1] == of.joint:
                current.first_frame[of.joint] = line.digest
            continue
        if not isinstance(line, DofLine):
            continue            # 'pose 2/3: moving there'
        if line.d == 1 and (current is None or line.joint not in current.joint_start_ns
                            or len(current.joint_start_ns) > 1):
            if current is not None:
                explorations.append(current)
            current = Exploration(line.label, [None] * line.n, stamp_ns)
        if current is None:
            continue            # the bag began mid-exploration
        current.joints[line.d - 1] = line.joint
        current.joint_start_ns[line.joint] = stamp_ns
        current.first_frame.pop(line.joint, None)    # an attempt's record: its own line
    if current is not None:
        explorations.append(current)
    return explorations


def read_bag(path):
    """Return what a rebuild needs from a bag, or raise RebuildError naming what it lacks."""
    with BagReader(path) as bag:
        topics = bag.topics()
        missing = [t for t in REBUILD_TOPICS[:4] if topics.get(t, (None, 0))[1] == 0]
        if missing:
            raise RebuildError(f'{path} holds no exploration: it lacks {missing} (record '
                               f'them: --topics {" ".join(REBUILD_TOPICS)})')
        data = {'progress': [], 'units': None, 'accel': [], 'js': [], 'tiles': []}
        states = messages.JointStateReader()
        for topic, _, stamp_ns, raw in bag.messages([t for t in REBUILD_TOPICS if t in topics]):
            if topic == PROGRESS:
                data['progress'].append((stamp_ns, deserialize_message(raw, String).data))
            elif topic == UNITS:
                data['units'] = [int(u) for u in deserialize_message(raw, UInt16MultiArray).data]
            elif topic == ACCEL:
                data['accel'].append((stamp_ns, raw))
            elif topic == JOINT_STATES:
                try:
                    data['js'].append((stamp_ns, states.read(raw)))
                except ValueError:
                    continue
            elif topic == NEW_TILE:
                try:
                    data['tiles'].append(tile_from_yaml(deserialize_message(raw, String).data)[1])
                except MapError:
                    continue
    return data


def rebuild(path, method=METHOD_PAPER):
    """
    Return the tiles of a bag's complete explorations and what was left out.

    ([(rebuilt tile, the explorer's tile or None, the joints whose record was aligned by
    arrival)], [why each other one was left out]); RebuildError when no tile can be
    rebuilt, saying what is missing.
    """
    check_weight_method(method)
    data = read_bag(path)
    explorations = find_explorations(data['progress'])
    if not explorations:
        raise RebuildError(f'{path} holds no exploration: no "dof d/n" line on {PROGRESS}')
    rebuilt, left_out = [], []
    for exploration in explorations:
        try:
            tile, by_arrival = rebuild_tile(exploration, data, method)
        except (RebuildError, ExplorationAborted) as err:
            left_out.append(f'{exploration.label} at {exploration.start_ns * 1e-9:.3f} s: {err}')
            continue
        rebuilt.append((tile, explorer_tile(tile, data['tiles']), by_arrival))
    if not rebuilt:
        raise RebuildError(f'{path} holds no complete exploration: ' + '; '.join(left_out))
    return rebuilt, left_out


def rebuild_tile(exploration, data, method):
    """
    Return (the tile of one exploration, the joints whose record was aligned by arrival).

    RebuildError when it cannot be rebuilt, saying what the bag lacks.
    """
    if exploration.aborted:
        raise RebuildError(exploration.aborted)
    joints = exploration.joints
    if None in joints:
        raise RebuildError(f'the bag begins after its joints {joints.index(None) + 1}..')
    su_ids = data['units']
    frames = messages.SkinFrameReader(len(su_ids))
    accel_ns = np.array([s for s, _ in data['accel']])
    js_ns = np.array([s for s, _ in data['js']])
    rate = DEFAULTS['skin_rate_hz']
    expected = int(round((DEFAULTS['pre_s'] + DEFAULTS['duration_s'] + DEFAULTS['post_s'])
                         * rate))
    # the pose: the last joint state before it began (the arm holds still there), or the
    # first after it in a recording that began with the exploration
    before = np.searchsorted(js_ns, exploration.start_ns) - 1
    if before < 0:
        if not len(js_ns) or js_ns[0] - exploration.start_ns > POSE_AFTER_NS:
            raise RebuildError('no joint state when it began')
        before = 0
    q0 = messages.positions_by_name(data['js'][before][1])
    lateral = np.zeros((len(su_ids), len(joints)))
    jacobian = np.zeros((len(su_ids), 3, len(joints)))
    rest, by_arrival = [], []
    for d, joint in enumerate(joints):
        first = np.searchsorted(accel_ns, exploration.joint_start_ns[joint], side='right')
        found = find_frame(data['accel'], frames, first, exploration.first_frame.get(joint))
        if found is None:
            by_arrival.append(joint)
        else:
            first = found
        chosen = data['accel'][first:first + expected]
        if len(chosen) < MIN_FRAME_SHARE * expected:
            raise RebuildError(f'{joint} has {len(chosen)} of {expected} skin frames in '
                               'the bag')
        accel = fill_gaps(
            np.stack([frames.read(raw, ('unit', 'axis')) for _, raw in chosen]), su_ids, joint)
        rest.append(accel)
        # the joint states around the record (all of them: the explorer had the newest);
        # the Jacobian column by either method, as the explorer keeps it
        around = slice(max(np.searchsorted(js_ns, chosen[0][0]) - 1, 0),
                       np.searchsorted(js_ns, chosen[-1][0]) + 1)
        record = {'js': [(state.stamp_s, list(state.name), state.position.tolist())
                         for _, state in data['js'][around]]}
        column = (rate, DEFAULTS['frequency_hz'], DEFAULTS['noise_floor_m_s2'])
        try:
            if len(record['js']) < 2:
                raise ValueError(f'{len(record["js"])} joint states in the bag while it played')
            lateral[:, d], columns, _ = joint_column(record, joints, d, accel, method, *column)
            if jacobian is not None:    # a regression of every joint so far
                jacobian[:, :, d] = columns
        except ValueError as err:
            if method == METHOD_REGRESSION:
                raise RebuildError(f'{joint}: {err}: the regression needs the joint motion')
            jacobian = None     # eq. 6 needs only the frames: a tile without Jacobians
            lateral[:, d] = joint_column(None, joints, d, accel, method, *column)[0]
    gravity = rest_gravity(rest, int(DEFAULTS['pre_s'] * rate))
    return Tile(su_ids, joints, [q0[j] for j in joints], lateral, method=method,
                jacobian=jacobian, gravity=gravity), by_arrival


def find_frame(accel, reader, near, digest):
    """
    Return the index of the frame of ``digest`` nearest to ``near``, or None.

    Looked for outward from ``near`` (the earlier of two as near first), within
    SEARCH_FRAMES: the first found is the nearest, and the search ends there.
    """
    if digest is None:
        return None
    low, high = max(near - SEARCH_FRAMES, 0), min(near + SEARCH_FRAMES, len(accel))
    for offset in range(SEARCH_FRAMES + 1):
        for k in (near - offset, near + offset) if offset else (near,):
            if not low <= k < high:
                continue
            try:
                if frame_digest(reader.read(accel[k][1], ('unit', 'axis'))) == digest:
                    return k
            except ValueError:
                continue        # a frame that does not fit the units is no record's first
    return None


def explorer_tile(tile, sent):
    """Return the tile the explorer sent for the same pose, in tile's order, or None."""
    for candidate in sent:
        try:
            candidate = candidate.reordered(tile.su_ids, tile.dof_names)
        except MapError:
            continue
        if np.linalg.norm(candidate.pose - tile.pose) < 1e-3:
            return candidate
    return None


def rebuild_map(path, out, method=METHOD_PAPER):
    """Rebuild a bag's tiles into a new map file; return the report's lines."""
    import os
    if os.path.lexists(out):
        raise RebuildError(f'{out} exists already: it is never written over')
    tiles, left_out = rebuild(path, method)
    smmap = SensoryMotorMap()
    lines = [f'left out: {why}' for why in left_out]
    for n, (tile, theirs, by_arrival) in enumerate(tiles):
        smmap.add(tile)
        pose = ', '.join(f'{q:.3f}' for q in tile.pose)
        line = f'tile {n}: pose [{pose}], {len(tile.su_ids)} units x {len(tile.dof_names)} ' \
               f'joints, {method}'
        if theirs is not None:
            diff = np.abs(tile.lateral - theirs.lateral)
            line += (f"; against the explorer's tile ({theirs.method}): mean |dw| "
                     f'{diff.mean():.4f}, max {diff.max():.4f}')
        if by_arrival:
            which = 'every joint' if by_arrival == list(tile.dof_names) else by_arrival
            line += (f'; {which} aligned by arrival (the bag holds no "recorded" line of it, '
                     'or not its first frame): a record may be a few frames off')
        lines.append(line)
    smmap.save(out)
    lines.append(f'wrote {len(tiles)} tiles to {out}')
    return lines


def main(args):
    """Run ``map rebuild``; return the exit code."""
    import sys
    try:
        lines = rebuild_map(args.bag, args.out, args.weight_method)
    except (RebuildError, BagError, MapError, ValueError, OSError) as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    print('\n'.join(lines))
    return 0
