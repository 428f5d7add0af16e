"""
A skin of two branches over DDS (issue #9), with the real nodes and sim.

The sim sends units 1-8 to one skin bridge and 9-15 to another; the explorer and the
mixer take the union of both.
"""

import numpy as np
import pytest
from skin_reflex.core.smmap import SensoryMotorMap
from skin_reflex.demo.trials import TouchTrials
from skin_reflex.ros import messages
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

pytestmark = pytest.mark.sim


@pytest.fixture(scope='module')
def branched(graph, domain_id, tmp_path_factory):
    bringup, client = graph
    map_file = str(tmp_path_factory.mktemp('map') / 'map.yaml')
    ports = [45000 + 2 * domain_id, 45001 + 2 * domain_id]
    bringup.start('kuka_sim', skin_ports=ports)
    bringup.start('skin_bridge', name='skin_bridge_arm', branch='arm', listen_port=ports[0])
    bringup.start('skin_bridge', name='skin_bridge_hand', branch='hand',
                  listen_port=ports[1])
    bringup.start('map_server', map_file=map_file)
    mixer = bringup.start('reflex_mixer')
    bringup.start('pose_explorer')
    trials = TouchTrials(client, list(range(1, 16)))
    trials.wait_ready()
    explorer = bringup.nodes['pose_explorer']
    client.wait(lambda: "(branches ['arm', 'hand'])" in mixer.output()
                and "(branches ['arm', 'hand'])" in explorer.output(), 60.0,
                'the mixer and the explorer to know both branches')
    answer = client.call(Trigger, '/pose_explorer/explore', timeout_s=400.0)
    assert answer.success, answer.message
    return bringup, client, trials, map_file


def test_the_explorer_records_both_branches_into_one_tile(branched):
    _, _, _, map_file = branched
    smmap = SensoryMotorMap.load(map_file)
    assert smmap.su_ids == tuple(range(1, 16))     # arm 1-8, then hand 9-15
    lateral = smmap.tiles[0].lateral
    # units 11-14 side by side on one face (branch hand), unit 4 (branch arm) moved by
    # joint 2 above all: the single bridge's Fig. 8 result, from two bridges
    top = lateral[10:14]
    strong = np.abs(top.mean(axis=0)) > 0.2
    assert strong.sum() >= 2 and np.max(np.abs(top - top.mean(axis=0))[:, strong]) < 0.12
    assert np.argmax(np.abs(lateral[3])) == 1


def test_touching_a_unit_of_either_branch_moves_it_away(branched):
    _, client, trials, _ = branched
    for unit in (11, 4):         # hand, arm
        back = client.call(Trigger, '/pose_explorer/return_to_pose', timeout_s=120.0)
        assert back.success, back.message
        moved = trials.touch([unit], duration_s=0.15)[unit]
        assert moved < -0.002, (unit, moved)


def test_a_branch_that_stops_stops_the_arm_while_the_other_goes_on(branched):
    bringup, client, _, _ = branched
    client.subscribe(Float64MultiArray, messages.COMMANDS, messages.RELIABLE)
    bringup.nodes.pop('skin_bridge_hand').stop()
    mixer = bringup.nodes['reflex_mixer']
    client.wait(lambda: "skin branches ['hand'] sent no frame for over" in mixer.output(),
                30.0, 'the silent branch said')
    count = client.counts[messages.COMMANDS]
    client.wait(lambda: client.counts[messages.COMMANDS] > count, 10.0, 'a command')
    assert not np.any(client.latest[messages.COMMANDS].data)
    bringup.check_alive()
