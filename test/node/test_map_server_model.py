"""
The map server's skin model over DDS: ``~/calibrate``, and the model's tile far from every tile.

The map holds three tiles of the default robot as an ideal exploration measures them
(each unit's Jacobian and rest reading, from the shipped URDF); the server calibrates
the skin onto that URDF without its skin, and with ``tile_source`` ``auto`` publishes,
at a pose far from every tile, the model's tile: the URDF's truth there.
"""

import os
from pathlib import Path

import numpy as np
import pytest
from sensor_msgs.msg import JointState
from skin_reflex.core.robot_model import RobotModel
from skin_reflex.core.smmap import SensoryMotorMap, Tile
from skin_reflex.ros import messages
from std_msgs.msg import Float32MultiArray, String
from std_srvs.srv import Trigger
import yaml

URDF = Path(__file__).resolve().parents[2] / 'urdf' / 'kuka_lbr_skin.urdf'
TRUTH = RobotModel(URDF.read_text())
NAMES = TRUTH.joint_names
POSES = np.random.default_rng(3).uniform(-1.5, 1.5, (3, 7))
FAR_POSE = np.array([2.4, -1.7, 2.2, 1.8, -2.5, 1.6, 2.7])


def ideal_map(path, gravity=True):
    smmap = SensoryMotorMap()
    for pose in POSES:
        jacobian, rest = TRUTH.unit_readings(NAMES, pose)
        smmap.add(Tile(TRUTH.su_ids, NAMES, pose, np.zeros((15, 7)), method='regression',
                       jacobian=jacobian, gravity=rest if gravity else None))
    smmap.save(path)
    return path


@pytest.fixture(scope='module')
def server(graph, tmp_path_factory):
    bringup, client = graph
    path = str(ideal_map(tmp_path_factory.mktemp('map') / 'map.yaml'))
    bringup.start('map_server', use_sim_time=False, map_file=path, tile_source='auto',
                  joint_state_timeout_s=0.5)
    for topic, msg_type in ((messages.ACTIVE_TILE_INFO, String),
                            (messages.ACTIVE_TILE_JACOBIAN, Float32MultiArray)):
        client.subscribe(msg_type, topic, messages.LATCHED)
    publisher = client.node.create_publisher(JointState, messages.JOINT_STATES,
                                             messages.RELIABLE)
    client.wait(lambda: publisher.get_subscription_count() > 0, 30.0, 'map_server')
    return bringup, client, publisher, path


def info_at(client, publisher, pose, check):
    """Publish joint states at a pose until the info satisfies check; return the info."""
    found = {}

    def fresh():
        msg = JointState(name=list(NAMES), position=[float(q) for q in pose])
        msg.header.stamp = client.node.get_clock().now().to_msg()
        publisher.publish(msg)
        client.spin_for(0.02)
        latest = client.latest.get(messages.ACTIVE_TILE_INFO)
        info = yaml.safe_load(latest.data) if latest is not None else None
        if info is not None and check(info):
            found.update(info)
            return True
        return False
    client.wait(fresh, 20.0, 'the tile info asked for')
    return found


def test_calibrate_writes_the_model_beside_the_map_and_says_each_unit(server):
    bringup, client, _, path = server
    answer = client.call(Trigger, '/map_server/calibrate', timeout_s=60.0)
    assert answer.success, answer.message
    assert answer.message.startswith('calibrated 15 of 15 units from 3 tiles; wrote '
                                     f'{path[:-5]}_skin.urdf'), answer.message
    assert 'su_11: on lbr_iiwa_link_7' in answer.message
    assert 'its su_ links (units [1, 2, 3' in answer.message
    assert RobotModel(Path(path[:-5] + '_skin.urdf').read_text()).su_ids == TRUTH.su_ids


def test_far_from_every_tile_the_model_tile_is_the_urdfs_truth(server):
    bringup, client, publisher, _ = server
    assert np.min(np.linalg.norm(POSES - FAR_POSE, axis=1)) > 1.0
    info = info_at(client, publisher, FAR_POSE, lambda i: i.get('source') == 'skin_model')
    assert info['distance'] == 0.0 and info['method'] == 'skin_model' and info['jacobian']
    truth, _ = TRUTH.unit_readings(NAMES, FAR_POSE)

    def published():
        msg = client.latest.get(messages.ACTIVE_TILE_JACOBIAN)
        return None if msg is None else messages.from_multiarray(msg, ('unit', 'axis', 'dof'))
    # the Jacobians and the info are two topics: wait for the Jacobians of that selection
    client.wait(lambda: published() is not None and np.allclose(published(), truth,
                                                                atol=1e-5), 10.0,
                "the model tile's Jacobians")
    np.testing.assert_allclose(published(), truth, atol=1e-5)
    # at an explored pose the explored tile, as the paper
    info = info_at(client, publisher, POSES[1], lambda i: i.get('source') == 'explored')
    assert info['index'] == 1 and info['distance'] < 1e-6


def test_tile_source_explored_keeps_the_nearest_tile_however_far(server):
    bringup, client, publisher, _ = server
    assert client.set_parameters('map_server', tile_source='explored')[0].successful
    try:
        info = info_at(client, publisher, FAR_POSE,
                       lambda i: i.get('source') == 'explored' and i['distance'] > 1.0)
        assert info['method'] == 'regression'
        refused = client.set_parameters('map_server', tile_source='urdf')[0]
        assert not refused.successful and 'skin_model' in refused.reason
    finally:
        assert client.set_parameters('map_server', tile_source='auto')[0].successful


def test_a_map_without_gravity_is_not_calibrated_and_the_server_goes_on(graph, tmp_path):
    bringup, client = graph
    path = str(ideal_map(tmp_path / 'old.yaml', gravity=False))
    node = bringup.start('map_server', name='old_map_server', use_sim_time=False,
                         map_file=path, tile_source='auto')
    try:
        answer = client.call(Trigger, '/old_map_server/calibrate', timeout_s=60.0)
        assert not answer.success
        assert 'no gravity' in answer.message and 'map version 3' in answer.message
        assert not os.path.exists(path[:-5] + '_skin.urdf')
        assert client.call(Trigger, '/old_map_server/save', timeout_s=30.0).success
        assert node.alive()
    finally:
        bringup.nodes.pop('old_map_server').stop()
