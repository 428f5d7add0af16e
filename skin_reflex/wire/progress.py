"""
The explorer's progress lines (``/pose_explorer/progress``, std_msgs/String), and their parser.

- ``<label>: dof <d>/<n> <joint>`` as joint d's pattern begins (``(retry <k>)`` appended
  when it is played again), ``<label>`` being ``pose`` or ``pose <k>/<m>``;
- ``<label>: all <n> dofs at once`` as a simultaneous pattern begins;
- ``pose <k>/<m>: moving there`` on the way to a key pose;
- ``aborted: <why>`` when an exploration stops, nothing stored;
- the map server's answer to the tile (``stored tile 0 (1 tile in the map)``).

``python -m skin_reflex map rebuild`` finds each joint's record in a bag by these lines
(``clients.map_rebuild``).
"""

from dataclasses import dataclass
import re

ABORTED = 'aborted: '
_DOF = re.compile(r'^(?P<label>.*): dof (?P<d>\d+)/(?P<n>\d+) (?P<joint>\S+)'
                  r'( \(retry (?P<retry>\d+)\))?$')


def dof_line(label, d, n, joint, attempt=0):
    """Return the line of joint d (0-based) of n as its pattern begins."""
    return f'{label}: dof {d + 1}/{n} {joint}' + (f' (retry {attempt})' if attempt else '')


def all_dofs_line(label, n, attempt=0):
    """Return the line of a simultaneous pattern of n joints as it begins."""
    return f'{label}: all {n} dofs at once' + (f' (retry {attempt})' if attempt else '')


def moving_line(k, m):
    """Return the line of the way to key pose k (1-based) of m."""
    return f'pose {k}/{m}: moving there'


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


def parse_line(text):
    """Return a DofLine, 'aborted' for an abort, or None for any other line."""
    if text.startswith(ABORTED):
        return 'aborted'
    match = _DOF.match(text)
    if match is None:
        return None
    return DofLine(match['label'], int(match['d']), int(match['n']), match['joint'],
                   int(match['retry'] or 0))
