"""
reflex_path, the skin bridge and the reflex mixer in one process, over real UDP and DDS.

The test is the skin (datagrams) and the map server (the active tile), so it knows the
command eqs. 7 and 8 must give; the frame reaches the mixer inside the process.
"""

import socket
import time

from chain_arm import ARM, publish_joint_states
import numpy as np
import pytest
from skin_reflex.bringup.processes import NodeProcess
from skin_reflex.ros import messages
from skin_reflex.ros.messages import to_multiarray
from skin_reflex.wire import datagram
from skin_reflex.wire.datagram import SkinSample
from skin_reflex.wire.tile_message import tile_identity
from std_msgs.msg import Float32MultiArray, Float64MultiArray, String, UInt16MultiArray
import yaml

UNITS = [3, 7, 11]
JOINTS = ['j1', 'j2']
TILE = np.array([[0.5, -0.25], [-1.0, 0.75], [0.0, 0.1]])


@pytest.fixture(scope='module')
def path(graph, domain_id):
    bringup, client = graph
    port = 42000 + domain_id
    bringup.nodes['reflex_path'] = NodeProcess(
        'reflex_path', {**ARM, 'listen_port': port, 'su_ids': UNITS, 'joints': JOINTS,
                        'modalities': ['proximity', 'vibration'], 'stale_timeout_s': 0.3,
                        'tile_timeout_s': 60.0},
        bringup.env, bringup.log_dir, use_sim_time=False)
    publish_joint_states(client)
    # the map server's part from a node of that name: the mixer takes tiles from it only
    map_server = client.named_node('map_server')
    tile_pub = map_server.create_publisher(Float32MultiArray, messages.ACTIVE_TILE,
                                           messages.LATCHED)
    info_pub = map_server.create_publisher(String, messages.ACTIVE_TILE_INFO, messages.LATCHED)
    tile_pub.publish(to_multiarray(TILE, ('unit', 'dof')))
    info_pub.publish(String(data=yaml.safe_dump(
        {'index': 0, 'distance': 0.0, 'su_ids': UNITS, 'dof_names': JOINTS,
         **tile_identity(TILE)})))
    commands = []
    client.subscribe(Float64MultiArray, messages.COMMANDS, messages.RELIABLE,
                     on_message=lambda msg: commands.append(np.array(msg.data)))
    client.subscribe(Float32MultiArray, messages.SKIN_PROXIMITY, messages.RELIABLE)
    client.wait(lambda: '3 skin units' in bringup.nodes['reflex_path'].output(), 30.0,
                'the mixer to know the units')
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    yield Skin(client, sender, port, commands, bringup.nodes['reflex_path'])
    sender.close()


class Skin:
    """The test's side: frames of datagrams at about 1 kHz, and the commands they gave."""

    def __init__(self, client, sender, port, commands, process):
        self.client, self.sender, self.port, self.commands = client, sender, port, commands
        self.process = process
        self.sequence = 0

    def play(self, duration_s, proximity):
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            self.sequence += 1
            # the accelerometer's last bit moves, as a real one's noise does: values that
            # stay the same for freeze_samples samples are a dead unit's, and under load
            # the tile came after 500 samples of a skin frozen so (every command zero)
            accel = (self.sequence % 2, 0, 256)
            for unit, prox in zip(UNITS, proximity):
                self.sender.sendto(datagram.encode(SkinSample(
                    unit, self.sequence, int(time.monotonic() * 1e6), accel, prox, 2500)),
                    ('127.0.0.1', self.port))
            self.client.spin_for(0.001)

    def settle(self, expected, proximity):
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:
            self.play(0.1, proximity)
            if self.commands and np.allclose(self.commands[-1], expected, atol=1e-6):
                return
        raise AssertionError(f'command {self.commands[-1:]} never became {expected}')


def test_a_touched_datagram_becomes_the_command_of_eqs_7_and_8(path):
    path.settle(0.4 * TILE[0], proximity=[400, 30, 30])
    path.settle(0.4 * (TILE[0] + TILE[2]), proximity=[400, 30, 1000])
    path.settle([0.0, 0.0], proximity=[30, 30, 30])


def test_the_frames_are_still_published_and_both_nodes_keep_their_names(path):
    count = path.client.counts.get(messages.SKIN_PROXIMITY, 0)
    path.play(0.2, proximity=[400, 30, 30])
    path.client.wait(lambda: path.client.counts[messages.SKIN_PROXIMITY] > count, 10.0,
                     'a skin frame on /skin/proximity')
    names = path.client.node.get_node_names()
    assert 'skin_bridge' in names and 'reflex_mixer' in names
    # each node answers its own parameters
    assert list(path.client.get_parameters('skin_bridge', 'su_ids')[0]) == UNITS
    assert path.client.set_parameters('reflex_mixer', **{'psi.proximity': [0.2]})[0].successful
    path.settle(0.2 * TILE[0], proximity=[400, 30, 30])
    path.client.set_parameters('reflex_mixer', **{'psi.proximity': [0.4]})


def test_frames_that_stop_stop_the_arm(path):
    path.settle(0.4 * TILE[0], proximity=[400, 30, 30])
    path.commands.clear()
    # no datagram any more: the mixer's own loop finds the skin data stale
    path.client.wait(lambda: path.commands and not np.any(path.commands[-1]), 10.0,
                     'a zero command after the frames stopped')


def test_the_skin_topics_every_nth_frame_and_every_frame_to_the_reflex(path):
    assert path.client.set_parameters('skin_bridge', skin_topic_decimation=10)[0].successful
    try:
        path.settle(0.4 * TILE[0], proximity=[400, 30, 30])
        path.client.spin_for(0.3)
        published, sequence = path.client.counts.get(messages.SKIN_PROXIMITY, 0), path.sequence
        path.commands.clear()
        path.play(1.0, proximity=[400, 30, 30])
        path.client.spin_for(0.3)
        frames = path.sequence - sequence
        published = path.client.counts[messages.SKIN_PROXIMITY] - published
        # a tenth of the frames on /skin/proximity; the reflex is handed the newest frame of
        # every read of the bridge whatever the decimation: a command for most of them
        assert 0 < published <= frames / 10 + 2, (published, frames)
        assert len(path.commands) > 3 * published, (len(path.commands), published, frames)
    finally:
        path.client.set_parameters('skin_bridge', skin_topic_decimation=1)


def test_a_second_bridge_stops_the_arm_and_says_to_run_two_processes(path):
    # last in this module: the other branch's unit list stays known to the mixer
    path.settle(0.4 * TILE[0], proximity=[400, 30, 30])
    # a second bridge: it publishes skin frames, and its unit list
    path.client.node.create_publisher(Float32MultiArray, messages.SKIN_PROXIMITY,
                                      messages.RELIABLE)
    units_pub = path.client.node.create_publisher(UInt16MultiArray, messages.SKIN_UNITS,
                                                  messages.LATCHED)
    units_pub.publish(to_multiarray(np.array([21, 22]), ('unit:b2',), UInt16MultiArray))
    path.commands.clear()
    deadline = time.monotonic() + 20.0
    # its own bridge's frames go on, still touched, but they are not the whole skin now
    while not (path.commands and not np.any(path.commands[-1])):
        assert time.monotonic() < deadline, f'no zero command: {path.commands[-3:]}'
        path.play(0.05, proximity=[400, 30, 30])
    output = path.process.output()
    assert "the skin has the branches ['', 'b2']" in output
    assert 'run skin_bridge and reflex_mixer as two processes' in output
