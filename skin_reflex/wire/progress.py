"""
The explorer's progress lines (``/pose_explorer/progress``, std_msgs/String), and their parser.

- ``<label>: dof <d>/<n> <joint>`` as joint d's pattern begins (``(retry <k>)`` appended
  when it is played again), ``<label>`` being ``pose`` or ``pose <k>/<m>``;
- ``<label>: all <n> dofs at once`` as a simultaneous pattern begins;
- that line, then ``: recorded <N> skin frames, the first crc32 <8 hex digits>``, once the
  pattern's record is taken: ``frame_digest`` of its first frame, by which a recording
  finds the very frames the explorer took;
- ``pose <k>/<m>: moving there`` on the way to a key pose;
- ``aborted: <why>`` when an exploration stops, nothing stored;
- the map server's answer to the tile (``stored tile 0 (1 tile in the map)``).

``python -m skin_reflex map rebuild`` finds each joint's record in a bag by these lines
(``clients.map_rebuild``).
"""

from dataclasses import dataclass
import re
import zlib

import numpy as np

ABORTED = 'aborted: '
_DOF = re.compile(r'^(?P<label>.*): dof (?P<d>\d+)/(?P<n>\d+) (?P<joint>\S+)'
                  r'( \(retry (?P<retry>\d+)\))?$')
_RECORDED = re.compile(r'^(?P<line>.*): recorded (?P<frames>\d+) skin frames, the first '
                       r'crc32 (?P<digest>[0-9a-f]{8})$')


def dof_line(label, d, n, joint, attempt=0):
    """Return the line of joint d (0-based) of n as its pattern begins."""
    return f'{label}: dof {d + 1}/{n} {joint}' + (f' (retry {attempt})' if attempt else '')


def all_dofs_line(label, n, attempt=0):
    """Return the line of a simultaneous pattern of n joints as it begins."""
    return f'{label}: all {n} dofs at once' + (f' (retry {attempt})' if attempt else '')


def moving_line(k, m):
    """Return the line of the way to key pose k (1-based) of m."""
    return f'pose {k}/{m}: moving there'


def frame_digest(frame):
    """Return the CRC-32 of a skin frame (units x 3) as its float32 values (the topic's)."""
    return zlib.crc32(np.ascontiguousarray(frame, dtype='<f4').tobytes())


def recorded_line(line, frames):
    """Return the line said once the record of ``line``'s pattern (frames x units x 3) is taken."""
    return (f'{line}: recorded {len(frames)} skin frames, the first crc32 '
            f'{frame_digest(frames[0]):08x}')


def aborted_line(why):
    """Return the line of an exploration that stopped."""
    return ABORTED + str(why)


@dataclass
class DofLine:
    """A parsed ``dof d/n`` line: joint d (1-based) of n began."""

    label: str
    d: int
    n: int
    joint: str
    retry: int = 0


@dataclass
class RecordedLine:
    """A parsed ``recorded`` line: the record of a pattern (``of``: its DofLine, or None)."""

    of: object
    frames: int
    digest: int


def parse_line(text):
    """Return a DofLine, a RecordedLine, 'aborted' for an abort, or None for any other line."""
    if text.startswith(ABORTED):
        return 'aborted'
    recorded = _RECORDED.match(text)
    if recorded is not None:
        of = parse_line(recorded['line'])
        return RecordedLine(of if isinstance(of, DofLine) else None, int(recorded['frames']),
                            int(recorded['digest'], 16))
    match = _DOF.match(text)
    if match is None:
        return None
    return DofLine(match['label'], int(match['d']), int(match['n']), match['joint'],
                   int(match['retry'] or 0))
