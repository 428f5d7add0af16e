"""
Reflexes everywhere, over DDS with the real nodes and the sim: a touch far from every tile.

The map holds three tiles near the key poses, as an ideal exploration measures them; the
skin model beside it is what ``map calibrate`` makes of them. The arm starts at a pose
more than 1 rad from every tile. With ``tile_source`` ``explored`` the mixer refuses the
nearest tile as too far and a touch moves nothing; with ``auto`` the map server gives the
skin model's tile and the touched unit evades along its normal.

At rest, the arm rests: after a warm hand of 10 s, and after random touch scripts
(``sim.random_touches``), under both reactions and every tile source, once every unit
reads its normal again the mixer commands nothing and no unit moves.
"""

from pathlib import Path

import numpy as np
import pytest
from skin_reflex.core.calibration import calibrate_robot
from skin_reflex.core.compare import ideal_lateral
from skin_reflex.core.robot_model import RobotModel
from skin_reflex.core.smmap import SensoryMotorMap, Tile
from skin_reflex.demo.far_touch import FAR_POSE, FAR_UNIT, STILL_MM
from skin_reflex.demo.trials import STILL_AT_REST_MM, TouchTrials
from skin_reflex.ros import messages
from skin_reflex.sim.random_touches import random_touch_script, script_yaml_events
from skin_reflex.wire.skin_urdf import beside_map
from skin_reflex.wire.tile_message import parse_tile_info
from std_msgs.msg import String

pytestmark = pytest.mark.sim

URDF = Path(__file__).resolve().parents[2] / 'urdf' / 'kuka_lbr_skin.urdf'
KEY_POSES = np.array([[0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0],
                      [0.0, 0.9, 0.0, -0.7, 0.0, 0.6, 0.0],
                      [0.3, 0.7, 0.2, -1.0, 0.1, 0.7, 0.2]])


def ideal_map_and_model(path):
    text = URDF.read_text()
    truth = RobotModel(text)
    smmap = SensoryMotorMap()
    for pose in KEY_POSES:
        jacobian, rest = truth.unit_readings(truth.joint_names, pose)
        lateral = np.array([ideal_lateral(c) for c in jacobian])
        smmap.add(Tile(truth.su_ids, truth.joint_names, pose, lateral, method='regression',
                       jacobian=jacobian, gravity=rest))
    smmap.save(path)
    _, skin, _ = calibrate_robot(text, smmap)
    Path(beside_map(str(path))).write_text(skin)
    return str(path)


@pytest.fixture(scope='module')
def far_system(graph, domain_id, tmp_path_factory):
    bringup, client = graph
    map_file = ideal_map_and_model(tmp_path_factory.mktemp('map') / 'map.yaml')
    assert np.min(np.linalg.norm(KEY_POSES - FAR_POSE, axis=1)) > 1.0
    port = 42000 + domain_id
    bringup.start('kuka_sim', skin_port=port, initial_positions=FAR_POSE)
    bringup.start('skin_bridge', listen_port=port)
    bringup.start('reflex_mixer', reaction='normal_dls')
    bringup.start('map_server', map_file=map_file, tile_source='explored')
    trials = TouchTrials(client, list(range(1, 16)))
    client.subscribe(String, messages.ACTIVE_TILE_INFO, messages.LATCHED)
    trials.wait_ready()
    return bringup, client, trials


def source_of(client):
    latest = client.latest.get(messages.ACTIVE_TILE_INFO)
    return None if latest is None else parse_tile_info(latest.data).get('source')


def test_far_from_every_tile_explored_moves_nothing_and_auto_evades_along_the_normal(
        far_system):
    bringup, client, trials = far_system
    client.wait(lambda: source_of(client) == 'explored', 30.0, 'an explored tile')
    mixer = bringup.nodes['reflex_mixer']
    too_far = 'rad away (limit 0.60): no motion'
    # the mixer says why it does not move once it has the tile and its clock runs: until
    # then (a moment after start) a touch gives no motion for another reason
    for _ in range(5):
        moved = trials.touch([FAR_UNIT], duration_s=0.15)[FAR_UNIT]
        if too_far in mixer.output():
            break
    assert too_far in mixer.output(), mixer.output()
    assert abs(moved) * 1000.0 < STILL_MM, moved
    assert client.set_parameters('map_server', tile_source='auto')[0].successful
    client.wait(lambda: source_of(client) == 'skin_model', 30.0, "the skin model's tile")
    moved = trials.touch([FAR_UNIT], duration_s=0.15)[FAR_UNIT]
    assert moved * 1000.0 < -1.0, moved
    assert trials.normal_fraction(FAR_UNIT) >= 0.9
    bringup.check_alive()


# the case first: a warm hand resting 10 s on unit 11, under the skin model's tile
AT_REST_CASES = [('lateral_eq8', 'skin_model', None), ('normal_dls', 'auto', 1),
                 ('lateral_eq8', 'explored', 2), ('normal_dls', 'skin_model', 3)]


@pytest.mark.parametrize('reaction, tile_source, seed', AT_REST_CASES)
def test_at_rest_the_arm_rests(far_system, reaction, tile_source, seed):
    bringup, client, trials = far_system
    if seed is None:
        events = [{'units': [FAR_UNIT], 'at_s': 0.0, 'distance_mm': 1.0, 'duration_s': 10.0}]
    else:
        events = script_yaml_events(random_touch_script(
            np.random.default_rng(seed), list(range(1, 16)), 3.0, max_duration_s=1.5))
    assert client.set_parameters('reflex_mixer', reaction=reaction)[0].successful
    assert client.set_parameters('map_server', tile_source=tile_source)[0].successful
    client.wait(lambda: source_of(client) == ('explored' if tile_source == 'explored'
                                              else 'skin_model'), 30.0, 'the tile source')
    start = trials.poses()
    rest = trials.at_rest_after(events)
    assert rest['nonzero_commands'] == 0 and rest['moved_mm'] < STILL_AT_REST_MM, (rest, events)
    assert rest['commands'] > 0         # the mixer is there, sending its zeros
    if seed is None:     # and the hand was evaded while it was there
        assert np.max(np.linalg.norm(trials.poses()[:, :3] - start[:, :3], axis=1)) > 0.005
    bringup.check_alive()
