"""
The whole loop over DDS with the real nodes and the real pybullet sim.

Explore a pose, then touch units and measure in the sim how they move along their normals.
"""

import numpy as np
import pytest
from skin_reflex.core.smmap import SensoryMotorMap
from skin_reflex.nodes.kuka_sim import touch_yaml
from skin_reflex.ros import messages
from skin_reflex.ros.messages import from_multiarray
from std_msgs.msg import Float32MultiArray, String
from std_srvs.srv import Trigger

ROW = {u: u - 1 for u in range(1, 16)}    # the sim's units are 1..15 in order


@pytest.fixture(scope='module')
def system(graph, domain_id, tmp_path_factory):
    bringup, client = graph
    map_file = str(tmp_path_factory.mktemp('map') / 'map.yaml')
    port = 42000 + domain_id
    bringup.start('kuka_sim', skin_port=port)
    bringup.start('skin_bridge', listen_port=port)
    bringup.start('map_server', map_file=map_file)
    bringup.start('reflex_mixer')
    bringup.start('pose_explorer')
    client.subscribe(Float32MultiArray, '/kuka_sim/su_poses')
    client.subscribe(String, messages.ACTIVE_TILE_INFO, messages.LATCHED)
    client.wait_for_message('/kuka_sim/su_poses', 60.0)
    answer = client.call(Trigger, '/pose_explorer/explore', timeout_s=400.0)
    assert answer.success, answer.message
    return bringup, client, map_file


def test_exploring_a_pose_gives_the_papers_fig8_result(system):
    _, _, map_file = system
    smmap = SensoryMotorMap.load(map_file)
    assert len(smmap) == 1 and smmap.su_ids == tuple(range(1, 16))
    lateral = smmap.tiles[0].lateral
    top = lateral[[ROW[u] for u in (11, 12, 13, 14)]]
    # units 11-14 side by side on one face: nearly the same weights on the joints that
    # move them (a joint that barely moves them gives eq. 6 a noisy ratio, as the paper's
    # Fig. 8 shows too)
    strong = np.abs(top.mean(axis=0)) > 0.2
    assert strong.sum() >= 2
    assert np.max(np.abs(top - top.mean(axis=0))[:, strong]) < 0.12
    assert np.linalg.norm(top.mean(axis=0)) > 0.5
    # unit 10 on the opposite face: the opposite sign where the weights are large
    assert np.all(np.sign(lateral[ROW[10], strong]) == -np.sign(top.mean(axis=0)[strong]))
    # unit 4, three DoFs from the base: moved by joint 2 above all (the paper's finding)
    assert np.argmax(np.abs(lateral[ROW[4]])) == 1


def displacement_along_normal(client, unit, touch_s, **touch):
    """Touch a unit for touch_s of sim time; return how far it moved along its normal."""
    start = from_multiarray(client.wait_for_message('/kuka_sim/su_poses'), ('unit', 'value'))
    units = touch.pop('units', [unit])
    publisher = client.node.create_publisher(String, '/kuka_sim/touch', 10)
    client.wait(lambda: publisher.get_subscription_count() > 0, 10.0, 'the touch topic')
    publisher.publish(String(data=touch_yaml(units, 1.0, touch_s)))
    client.spin_for(0.5)
    # the hand is gone after touch_s of sim time; wait until the unit stops moving
    previous = None
    for _ in range(200):
        now = from_multiarray(client.wait_for_message('/kuka_sim/su_poses'), ('unit', 'value'))
        if previous is not None and np.linalg.norm(now[ROW[unit], :3]
                                                   - previous[ROW[unit], :3]) < 1e-6:
            break
        previous = now
        client.spin_for(0.2)
    client.node.destroy_publisher(publisher)
    normal = start[ROW[unit], 3:]
    return float(np.dot(now[ROW[unit], :3] - start[ROW[unit], :3], normal))


def test_touching_unit_11_moves_it_away_inverted_toward_inhibited_not(system):
    """The hand is on the unit's +z side: evading is a motion along -normal."""
    bringup, client, _ = system
    away = displacement_along_normal(client, 11, 0.2)
    assert away < -0.005, away
    client.call(Trigger, '/reflex_mixer/proximity/invert')
    toward = displacement_along_normal(client, 11, 0.2)
    assert toward > 0.005, toward
    client.call(Trigger, '/reflex_mixer/proximity/inhibit')
    still = displacement_along_normal(client, 11, 0.2)
    # what is left is the velocity-controlled arm settling at rest, not a reaction
    assert abs(still) < 0.1 * abs(away), (still, away)
    client.call(Trigger, '/reflex_mixer/proximity/activate')
    again = displacement_along_normal(client, 11, 0.2)
    assert again == pytest.approx(away, rel=0.5)
    bringup.check_alive()
