"""
reflex_path: the skin bridge and the reflex mixer as two nodes of one process.

As a component container holds several nodes, this executable runs ``skin_bridge`` and
``reflex_mixer`` (their names, parameters and topics unchanged) with one executor, and
the bridge hands each complete skin frame straight to the mixer in its receive thread:
a datagram becomes a velocity command without the two DDS hops and two Python
processes between them. The frames are still published on ``/skin/*`` for the explorer,
the recorder and everyone else. ``ros2 launch skin_reflex skin_reflex.launch.py`` starts
it (``reflex_path:=false``: the two executables instead), or ``ros2 run skin_reflex
reflex_path``. Its mixer reacts to its own bridge's skin only, and takes its unit list
from it, not from ``/skin/units``: several bridges (skin branches) need the two
executables. Rename its nodes each by its name (``-r skin_bridge:__node:=skin``), not
with a ``__node:=`` for the process, which would give both nodes one name.
"""

from skin_reflex.nodes.reflex_mixer import ReflexMixer
from skin_reflex.nodes.skin_bridge import SkinBridge
from skin_reflex.ros.node_main import run


def in_process_mixer():
    return ReflexMixer(in_process_skin=True)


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
    return run((SkinBridge, in_process_mixer), args, connect)


if __name__ == '__main__':
    raise SystemExit(main())
