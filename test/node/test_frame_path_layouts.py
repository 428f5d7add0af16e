"""
The two layouts of the mixer give the same command for the same frames.

``reflex_mixer`` reads its frames over DDS (``on_proximity_frames``), ``reflex_path``'s
mixer is handed each frame by its bridge (``on_skin_frame``); both go through
``core.frame_path``. Here the two real nodes run side by side in this process, on wall
time, with the same unit list, tile and psi, and each is given the same script of frames
(touches that begin, move and end) the way its layout gets them. Every frame's command
is kept as the node publishes it.
"""

from chain_arm import CHAIN_URDF
import numpy as np
import pytest
import rclpy
from skin_reflex.nodes.reflex_mixer import ReflexMixer
from skin_reflex.nodes.reflex_path import InProcessMixer
from skin_reflex.ros.messages import to_multiarray
from skin_reflex.wire.tile_message import tile_identity
from std_msgs.msg import String, UInt16MultiArray
import yaml

UNITS = [3, 7, 11]
JOINTS = ['j1', 'j2']
TILE = np.array([[0.5, -0.25], [-1.0, 0.75], [0.0, 0.1]])


@pytest.fixture(scope='module')
def mixers(domain_id):
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id, args=[
        '--ros-args', '-p', 'use_sim_time:=false', '-p', f'joints:={JOINTS}',
        '-p', "modalities:=['proximity']", '-p', 'proximity_mode:=proportional',
        '-p', 'tile_timeout_s:=60.0', '-p', 'stale_timeout_s:=1.0',
        '-p', f'robot_urdf:={CHAIN_URDF}', '-p', 'acceleration_limits_rad_s2:=[1000000.0]'])
    nodes = (ReflexMixer(context=context), InProcessMixer(context=context))
    units = to_multiarray(np.array(UNITS), ('unit',), UInt16MultiArray)
    tile = to_multiarray(TILE, ('unit', 'dof'))
    info = String(data=yaml.safe_dump({'index': 0, 'distance': 0.0, 'su_ids': UNITS,
                                       'dof_names': JOINTS, **tile_identity(TILE)}))
    for node in nodes:
        node.on_units(units)
        node.on_tile(tile)
        node.on_tile_info(info)
    yield nodes
    for node in nodes:
        node.close()
        node.destroy_node()
    rclpy.shutdown(context=context)


def commands_of(node, feed, frames):
    """Return the command the node published for each frame (None: it published none)."""
    published = []
    node.publish_command = lambda command: published.append(
        None if command is None else np.array(command))
    out = []
    for prox in frames:
        with node.lock:     # the node's own loop publishes nothing meanwhile
            published.clear()
            node.mixer.set_joint_state(JOINTS, [0.0, 0.0], 0.0)   # the arm's, fresh
            feed(node, np.asarray(prox, dtype=np.float32))
            out.append(next((c for c in published if c is not None), None))
    return out


def over_dds(node, prox):
    node.on_proximity_frames([to_multiarray(prox, ('unit',))])


def handed_over(node, prox):
    node.on_skin_frame(np.zeros((len(prox), 3), dtype=np.float32), prox)


def test_both_layouts_give_the_same_command_for_the_same_frames(mixers):
    dds, in_process = mixers
    rng = np.random.default_rng(7)
    script = ([[30, 30, 30]] * 5 + [[400, 30, 30]] * 5 + [[700, 30, 1000]] * 5
              + rng.uniform(0, 1100, (40, 3)).round().tolist() + [[30, 30, 30]] * 5)
    a = commands_of(dds, over_dds, script)
    b = commands_of(in_process, handed_over, script)
    touched = [k for k, c in enumerate(a) if c is not None and np.count_nonzero(c)]
    assert len(touched) > 30, a       # the script moves the arm, and both layouts answer
    for k, (x, y) in enumerate(zip(a, b)):
        # no command is an idle one that the keepalive period holds back (wall time):
        # the zero command in force stands
        x, y = (np.zeros(len(JOINTS)) if c is None else c for c in (x, y))
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12, err_msg=f'frame {k}')


def test_a_frame_that_does_not_fit_gives_neither_layout_a_command(mixers):
    dds, in_process = mixers
    short = [[400, 400]]
    for node, feed in ((dds, over_dds), (in_process, handed_over)):
        command = commands_of(node, feed, short)[0]
        assert command is None or not np.count_nonzero(command), command
