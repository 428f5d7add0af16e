"""
The map_server node over DDS, fed with joint states by this test (wall time, no sim).

It selects the nearest tile for the newest joint state, ignores a malformed one with a
log line, and stops publishing the active tile when the joint states stop.
"""

import time

import numpy as np
import pytest
from sensor_msgs.msg import JointState
from skin_reflex.core.smmap import SensoryMotorMap, Tile
from skin_reflex.ros import messages
from std_msgs.msg import String
import yaml

JOINTS = ['j1', 'j2']


@pytest.fixture(scope='module')
def server(graph, tmp_path_factory):
    bringup, client = graph
    path = str(tmp_path_factory.mktemp('map') / 'map.yaml')
    smmap = SensoryMotorMap()
    for q in ([0.0, 0.0], [1.0, 1.0]):
        smmap.add(Tile([1, 2], JOINTS, q, np.full((2, 2), 0.5 * q[0] + 0.25)))
    smmap.save(path)
    bringup.start('map_server', use_sim_time=False, map_file=path,
                  joint_state_timeout_s=0.3)
    client.subscribe(String, messages.ACTIVE_TILE_INFO, messages.LATCHED)
    publisher = client.node.create_publisher(JointState, messages.JOINT_STATES,
                                             messages.RELIABLE)
    return bringup, client, publisher


def publish_for(client, publisher, positions, duration_s, names=JOINTS):
    end = time.monotonic() + duration_s
    while time.monotonic() < end:
        msg = JointState(name=list(names), position=list(positions))
        msg.header.stamp = client.node.get_clock().now().to_msg()
        publisher.publish(msg)
        client.spin_for(0.01)


def active_index(client):
    return yaml.safe_load(client.latest[messages.ACTIVE_TILE_INFO].data)['index']


def test_the_tile_nearest_to_the_newest_joint_state_is_active(server):
    _, client, publisher = server
    client.wait(lambda: publisher.get_subscription_count() > 0, 30.0, 'map_server')
    publish_for(client, publisher, [0.9, 1.2], 1.0)
    client.wait(lambda: messages.ACTIVE_TILE_INFO in client.latest
                and active_index(client) == 1, 10.0, 'tile 1 active')
    publish_for(client, publisher, [0.1, -0.1], 1.0)
    client.wait(lambda: active_index(client) == 0, 10.0, 'tile 0 active')


def test_a_malformed_joint_state_is_logged_and_ignored(server):
    bringup, client, publisher = server
    publisher.publish(JointState(name=JOINTS, position=[0.5]))
    client.wait(lambda: 'joint state ignored' in bringup.nodes['map_server'].output(),
                10.0, 'the log line')
    bringup.check_alive()


def test_stale_joint_states_stop_the_active_tile(server):
    bringup, client, publisher = server
    log = bringup.nodes['map_server'].output
    warning = 'no /joint_states for 0.3 s'
    publish_for(client, publisher, [1.0, 1.0], 0.5)
    before = log().count(warning)
    client.wait(lambda: log().count(warning) > before, 10.0, 'the stale warning')
    client.spin_for(0.3)   # what was on its way has arrived
    count = client.counts[messages.ACTIVE_TILE_INFO]
    client.spin_for(1.0)
    assert client.counts[messages.ACTIVE_TILE_INFO] == count
    publish_for(client, publisher, [1.0, 1.0], 0.5)
    client.wait(lambda: client.counts[messages.ACTIVE_TILE_INFO] > count, 10.0,
                'the active tile again')
    client.wait(lambda: '/joint_states back' in log(), 10.0, 'the log line')
