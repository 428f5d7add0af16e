"""
reflex_path: the skin bridge and the reflex mixer as two nodes of one process.

As a component container holds several nodes, this executable runs ``skin_bridge`` and
``reflex_mixer`` (their names, parameters and topics unchanged) with one executor, and
the bridge hands its newest complete skin frame straight to the mixer in its receive
thread, once it has read every datagram waiting: a datagram becomes a velocity command
without the two DDS hops and two Python processes between them, and after a stall the
reflex acts on the skin as it is now, not on the frames queued meanwhile. The frames
are still published on ``/skin/*`` for the explorer, the recorder and everyone else.
``ros2 launch skin_reflex skin_reflex.launch.py`` starts it (``reflex_path:=false``: the
two executables instead), or ``ros2 run skin_reflex reflex_path``. Its mixer reacts to
its own bridge's skin only, and takes its unit list from it, not from ``/skin/units``:
several bridges (skin branches) need the two executables. Rename its nodes each by its
name (``-r skin_bridge:__node:=skin``), not with a ``__node:=`` for the process, which
would give both nodes one name.
"""

import time
import traceback

from skin_reflex.nodes.reflex_mixer import ReflexMixer
from skin_reflex.nodes.skin_bridge import SkinBridge
from skin_reflex.ros import messages
from skin_reflex.ros.node_main import run


class InProcessMixer(ReflexMixer):
    """The reflex mixer of this process: its bridge hands it each frame, in its thread."""

    # time.monotonic() of the last frame. A class attribute, not one set after
    # ReflexMixer.__init__: that starts the reaction loop, which reads it at once
    frame_wall_s = -float('inf')

    def __init__(self, **node_options):
        super().__init__(in_process_skin=True, **node_options)

    def loop_once(self, timeout_s):
        """Look whether frames still come, every timeout_s (the bridge's thread reacts)."""
        # not woken by each frame: a thousand wake-ups a second cost a core's share
        time.sleep(timeout_s)
        if time.monotonic() - self.frame_wall_s > timeout_s:
            self.no_frame()

    def on_skin_frame(self, accel, prox, frames=1):
        """
        React to the bridge's newest frame, as soon as its socket is drained: no DDS hop.

        ``accel`` is units x 3 (m/s^2), ``prox`` the ticks, in /skin/units order, NaN for
        a dead unit; ``frames``: how many frames came since the last call (this one the
        newest).
        """
        try:
            with self.lock:
                self.take_arm_inputs()
                own, foreign = self.own_branch(len(prox))
                if not (foreign and self.mixer.reacting):
                    # a frame of the skin (or one the quiet mixer drops): frames still come
                    self.frame_wall_s = time.monotonic()
                self.publish_command(self.path.on_frames(
                    messages.clock_s(self), lambda: self.own_frames(own, foreign, prox),
                    lambda: [(own, accel)], frames))
        except Exception:  # noqa: B902  the bridge must go on whatever the mixer does
            if self.running and self.context.ok():
                self.get_logger().error(f'reaction failed:\n{traceback.format_exc()}',
                                        throttle_duration_sec=2.0)

    def own_branch(self, units):
        """
        Return (the branch of this process's bridge, whether a frame of units is foreign).

        The branch is None until the unit list is known. A foreign frame does not fit
        the skin: it gives no reaction, and the staleness watch stops the arm.
        """
        if self.mixer.su_ids is None:
            return None, False
        if len(self.branches) != 1 or units != len(self.mixer.su_ids):
            return None, True
        return next(iter(self.branches.branches.values())), False

    def own_frames(self, own, foreign, values):
        """Return the frame of the bridge as [(branch, values)], or [] (a foreign one said)."""
        if foreign:
            self.mixer.frame_warnings(self.mixer.foreign_units_text(len(values)))
        return [(own, values)] if own is not None else []


def connect(nodes):
    """Hand the mixer its bridge's frames and unit list; a list on the topic counts for nothing."""
    bridge, mixer = nodes
    with bridge.lock:     # the receive thread sets the units once discovered
        bridge.unit_listeners.append(mixer.on_units)
        if bridge.su_ids is not None:
            mixer.on_units(bridge.units_msg)
    bridge.frame_listeners.append(mixer.on_skin_frame)
    # the lists on /skin/units: its own bridge's is the one it has, another's a second branch
    mixer.own_bridge = bridge.get_fully_qualified_name()
    mixer.inputs.start()


def main(args=None):
    return run((SkinBridge, InProcessMixer), args, connect)


if __name__ == '__main__':
    raise SystemExit(main())
