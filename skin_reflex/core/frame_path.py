"""
The one path of the skin's frames to a command, whatever carries them.

The reflex mixer takes its frames from ``/skin/proximity`` and ``/skin/accel`` over DDS
(``nodes/reflex_mixer.py``), or from the skin bridge of its own process
(``nodes/reflex_path.py``). Both hand each batch to ``FramePath.on_frames``: the steps
that turn a frame into a command (the loop went round, the quiet mixer drops it, each
branch's frame is heard and put into the union, the impact and then eqs. 7-8) exist
once, here.

A skin of several branches (one bridge each) is reacted to as one: the union holds the
newest frame of every branch in its rows of the union (``branch.rows``; NaN for a branch
not heard yet), one array a stream. Frames come as ``(branch, values)`` pairs; ``branch``
is anything with ``name`` and ``rows``.
"""

import numpy as np


class FramePath:
    """The skin's frames of every branch into the mixer, and its command out."""

    def __init__(self, mixer):
        self.mixer = mixer
        self.union = {}      # stream -> the newest frame of every branch, as one

    def set_units(self, su_ids, branch_names, now):
        """Take the union of the branches' unit lists: the mixer's units, an empty union."""
        self.union.clear()
        self.mixer.set_units(su_ids, branch_names, now)

    def put(self, stream, branch, values):
        """Write a branch's frame into its rows of a stream's union; return the union."""
        union = self.union.get(stream)
        if union is None or union.shape[0] != len(self.mixer.su_ids) \
                or union.shape[1:] != values.shape[1:]:
            union = self.union[stream] = np.full((len(self.mixer.su_ids),) + values.shape[1:],
                                                 np.nan)
        union[branch.rows] = values
        return union

    def on_frames(self, now, read_proximity, read_accel=None, count=None):
        """
        React to the proximity frames that came since the last call; return the command.

        ``read_proximity()`` and ``read_accel()`` return the frames as ``[(branch,
        values)]``, oldest first; each is called only when the mixer reacts (quiet, the
        frames are dropped unread), ``read_accel`` (None: no accelerometer frames here)
        only when a proximity frame fits. ``count`` is how many frames came (default: as
        many as fit). None: no command.
        """
        mixer = self.mixer
        mixer.went_round(now)
        if not mixer.reacting:
            return None
        proximity = None
        read = read_proximity()
        for branch, values in read:
            # the newest of each branch, in its rows of the union
            proximity = self.put('proximity', branch, values)
            mixer.heard(branch.name, now)
        if proximity is None:
            return None
        if read_accel is not None:
            self.on_accel(read_accel(), now)
        return mixer.react(proximity, now, len(read) if count is None else count)

    def on_accel(self, read, now):
        """Update the impact reaction with accelerometer frames ``[(branch, values)]``."""
        frames = [values for _, values in read]
        if len(self.mixer.branch_names) > 1 and read:
            for branch, values in read:
                union = self.put('accel', branch, values)
            frames = [union.copy()]    # the branches' newest, as one frame
        self.mixer.update_impact(frames, now)

    def on_temperature(self, read, now):
        """Update the chill reaction with temperature frames ``[(branch, values)]``."""
        for branch, values in read:
            self.mixer.update_chill(self.put('temperature', branch, values), now)
