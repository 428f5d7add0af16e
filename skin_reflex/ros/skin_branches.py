"""
A skin of several branches: one skin bridge each, on the same topics, and their union.

One Python process decodes about 100,000 datagrams a second: a whole-body skin (1260
units at 1 kHz) needs several bridges, one per skin branch, each on its own port (and
possibly its own machine). Each bridge names its branch (its ``branch`` parameter) in
the unit dimension of everything it publishes: ``unit`` for the one bridge of a skin,
``unit:<branch>`` for a branch. They all publish on ``/skin/units``, ``/skin/accel``,
``/skin/proximity`` and ``/skin/temperature``; the unit list is latched per bridge, so a
reader gets every branch's.

``SkinBranches`` is a reader's view: the union of the branches' units, in the order of
the branch names, each branch a slice of it (``rows``); ``read`` tells a frame's branch
by its layout (its CDR bytes, compared in place) and returns its values. The union of the
latest frames of every branch is what the mixer reacts to (``core.frame_path``) and the
explorer records.
"""

from dataclasses import dataclass
import time

import numpy as np
from skin_reflex.ros.messages import deserialize, SkinFrameReader, UNIT_LABEL
from std_msgs.msg import Float32MultiArray


# a unit list longer than this is no skin's (a whole body of HEX-O-SKIN: 1260 units)
MAX_UNITS = 10_000
# a branch's frames seen this recently (wall time) are the ones its list must fit
FRAMES_FIT_S = 0.2


class UnfitUnits(ValueError):
    """A branch's unit list of another length than the frames it sends now: held for later."""


def unit_label(branch):
    """Return the unit dimension's label of a branch: ``unit``, or ``unit:<branch>``."""
    return f'{UNIT_LABEL}:{branch}' if branch else UNIT_LABEL


def branch_of(label):
    """Return the branch of a unit dimension's label ('' for ``unit``), or None."""
    if label == UNIT_LABEL:
        return ''
    prefix = UNIT_LABEL + ':'
    return label[len(prefix):] if label.startswith(prefix) and len(label) > len(prefix) \
        else None


@dataclass
class Branch:
    """One bridge's part of the skin."""

    name: str
    su_ids: list
    reader: SkinFrameReader
    rows: slice = None          # its rows in the union
    read_s: float = -np.inf     # when a frame of it was last read (time.monotonic)


class SkinBranches:
    """The union of the skin branches a reader has heard of."""

    def __init__(self):
        self.branches = {}
        self.su_ids = None
        self.unfit = {}     # branch name -> (units, time.monotonic()) of its last frame refused
        self.held = {}      # branch name -> a unit list that did not fit its frames yet

    def __len__(self):
        return len(self.branches)

    def on_units(self, msg):
        """
        Take a branch's unit list (a UInt16MultiArray); return True if the union changed.

        Raise ValueError when the list is not a unit list (dims, ids named twice, beyond
        MAX_UNITS) or names units another branch has: that branch's list is refused, the
        others stay. A list of another length than the frames its branch sends now is held
        (UnfitUnits) until those frames stop: ``take_held``.
        """
        dims = msg.layout.dim
        # a list without dims (a hand-typed `ros2 topic pub`) is the one bridge's, as before
        name = '' if not dims else branch_of(dims[0].label) if len(dims) == 1 else None
        if name is None:
            raise ValueError(f'a unit list with dims {[d.label for d in dims]}, expected '
                             f"['{UNIT_LABEL}'] or ['{UNIT_LABEL}:<branch>']")
        if len(msg.data) > MAX_UNITS:
            raise ValueError(f'a unit list of {len(msg.data)} ids: no skin has more than '
                             f'{MAX_UNITS} units')
        su_ids = [int(u) for u in msg.data]
        if len(set(su_ids)) != len(su_ids):
            raise ValueError(f'a unit list that names ids more than once '
                             f'({len(su_ids)} ids, {len(set(su_ids))} distinct)')
        old = self.branches.get(name)
        if old is not None and old.su_ids == su_ids:
            return False
        frames = self.frame_units(name)
        if frames is not None and frames != len(su_ids):
            self.held[name] = msg
            raise UnfitUnits(f'a list of {len(su_ids)} units for branch '
                             f'{name or "(unnamed)"}, whose frames have {frames}: it does '
                             'not fit them, and waits until they stop')
        self.held.pop(name, None)
        others = {u: b.name for b in self.branches.values() if b.name != name
                  for u in b.su_ids}
        shared = sorted(set(su_ids) & set(others))
        if shared:
            raise ValueError(f'branch {name or "(unnamed)"} names units {shared}, which '
                             f'branch {others[shared[0]] or "(unnamed)"} has: its unit list '
                             'is refused')
        self.branches[name] = Branch(name, su_ids, SkinFrameReader(len(su_ids),
                                                                   unit_label(name)))
        start, union = 0, []
        for branch in (self.branches[n] for n in sorted(self.branches)):
            branch.rows = slice(start, start + len(branch.su_ids))
            start += len(branch.su_ids)
            union += branch.su_ids
        self.su_ids = union
        return True

    def names(self):
        """Return the branch names, in union order."""
        return sorted(self.branches)

    def take_held(self):
        """Take the held unit lists that fit now; return True if the union changed."""
        changed = False
        for name, msg in list(self.held.items()):
            frames = self.frame_units(name)
            if frames is None or frames == len(msg.data):
                del self.held[name]
                try:
                    changed = self.on_units(msg) or changed
                except ValueError:
                    pass      # unfit again, or another branch's units: it was said
        return changed

    def frame_units(self, name):
        """Return how many units a branch's frames had in the last FRAMES_FIT_S, or None."""
        now = time.monotonic()
        branch = self.branches.get(name)
        if branch is not None and now - branch.read_s <= FRAMES_FIT_S:
            return len(branch.su_ids)
        units, seen_s = self.unfit.get(name, (None, -np.inf))
        return units if now - seen_s <= FRAMES_FIT_S else None

    def read(self, msg, labels):
        """
        Return (branch, array) of a frame (CDR bytes or a message); raise ValueError.

        ``labels``: ``('unit',)`` or ``('unit', 'axis')``, whatever the branch's name.
        """
        if isinstance(msg, bytes):
            for branch in self.branches.values():     # in place: a byte compare each
                values = branch.reader.decode(msg, labels)
                if values is not None:
                    branch.read_s = time.monotonic()
                    return branch, values
            msg = deserialize(msg, Float32MultiArray)
        dims = msg.layout.dim
        name = branch_of(dims[0].label) if dims else None
        branch = self.branches.get(name)
        try:
            if branch is None:
                raise ValueError(f'a frame of no branch known (dims '
                                 f'{[d.label for d in dims]}; branches {self.names()})')
            values = branch.reader.read(msg, labels)
        except ValueError:
            if name is not None and dims:
                if len(self.unfit) >= 100:      # hostile frames could name ever new branches
                    self.unfit.clear()
                self.unfit[name] = (int(dims[0].size), time.monotonic())
            raise
        branch.read_s = time.monotonic()
        return branch, values

    def read_each(self, msgs, labels, warn):
        """Return [(branch, array)] of the frames that fit; warn(text) of each other one."""
        read = []
        for msg in msgs:
            try:
                read.append(self.read(msg, labels))
            except ValueError as err:
                warn(f'skin frame ignored: {err}')
        return read
