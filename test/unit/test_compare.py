"""A tile against the kinematic truth (core/compare.py), and ``map compare`` on the URDF."""

import json
import subprocess
import sys

import numpy as np
import pytest
from skin_reflex.core import compare
from skin_reflex.core.smmap import SensoryMotorMap, Tile
from skin_reflex.ros.paths import default_urdf
from skin_reflex.sim.robot import DEFAULT_POSE

pytestmark = pytest.mark.sim

# a unit that joint 0 moves along -z and +x, joint 1 along +y alone, joint 2 not at all
C = np.array([[0.1, 0.0, 0.0],
              [0.0, 0.2, 0.0],
              [-0.3, 0.0, 0.0]])
# one that three joints can move in every direction
FULL = np.array([[0.1, 0.0, 0.2],
                 [0.0, 0.2, 0.05],
                 [-0.3, 0.0, 0.1]])


def test_the_ideal_weight_is_eq6s_ratio_signed_as_eq6_signs_it():
    # joint 0: -C_z / (|C_x| + |C_y| + |C_z|) = 0.3 / 0.4; joint 1 moves it sideways only
    np.testing.assert_allclose(compare.ideal_lateral(C), [0.75, 0.0, 0.0])


def test_the_normal_fraction_is_the_share_of_the_motion_straight_away():
    assert compare.normal_fraction(C, [1.0, 0.0, 0.0]) == pytest.approx(0.3 / np.hypot(0.1, 0.3))
    assert compare.normal_fraction(C, [0.0, 1.0, 0.0]) == pytest.approx(0.0)
    assert compare.normal_fraction(C, [-1.0, 0.0, 0.0]) < 0     # towards the hand
    assert np.isnan(compare.normal_fraction(C, [0.0, 0.0, 1.0]))


def test_the_normal_reaction_moves_the_unit_straight_away_as_far_as_it_can():
    # damped least squares: straight along -z, but for the damping's small tilt
    omega = compare.reaction.normal_velocities(FULL, 0.4)
    assert compare.normal_fraction(FULL, omega) > 0.995
    assert compare.normal_fraction(FULL, compare.reaction.normal_velocities(FULL, -0.4)) \
        < -0.995
    # C cannot move the unit along z alone: as close as joint 0's x-z motion allows
    closest = 0.3 / np.hypot(0.1, 0.3)
    assert compare.normal_fraction(C, compare.reaction.normal_velocities(C, 0.4)) \
        == pytest.approx(closest, abs=1e-3)
    # which is the most any command gives it: its normal reach
    assert compare.normal_reach(C) == pytest.approx(closest)
    assert compare.normal_reach(FULL) == pytest.approx(1.0)
    assert compare.normal_reach(C[:, 1:]) == pytest.approx(0.0)    # sideways only


def test_an_exact_tile_scores_perfectly_and_a_sign_flipped_one_fails():
    truth = np.stack([FULL, np.roll(C, 1, axis=1)])
    ideal = np.array([compare.ideal_lateral(c) for c in truth])
    exact = compare.compare_tile(ideal, truth)
    assert exact['mean_abs_err'] == pytest.approx(0.0)
    assert exact['sign_agreement'] == 1.0 and exact['spurious'] == 0.0
    assert exact['jacobian_error'] is None
    flipped = compare.compare_tile(-ideal, truth, stored=truth * 1.1)
    assert flipped['sign_agreement'] == 0.0
    assert flipped['jacobian_error'] == pytest.approx(0.1)
    # eq. 8 of the flipped tile moves the touched unit towards the hand; the normal
    # reaction on the stored Jacobians still moves it straight away
    assert flipped['normal_fraction']['lateral_eq8'][0] < 0
    assert flipped['normal_fraction']['normal_dls'][0] > 0.995


def run_compare(*args):
    return subprocess.run([sys.executable, '-m', 'skin_reflex', 'map', 'compare', *args],
                          capture_output=True, text=True, timeout=120)


def ideal_map(path, sign=1.0, jacobian=False):
    """Write a one-tile map of the ideal weights at the default pose (times sign)."""
    from skin_reflex.sim.kinematics import Kinematics
    kinematics = Kinematics(default_urdf())
    try:
        pose = dict(zip(kinematics.joint_names, DEFAULT_POSE))
        jacobians = kinematics.unit_jacobians(pose)
        lateral = np.array([compare.ideal_lateral(jacobians[u]) for u in kinematics.su_ids])
        smmap = SensoryMotorMap(kinematics.su_ids, kinematics.joint_names)
        smmap.add(Tile(kinematics.su_ids, kinematics.joint_names, DEFAULT_POSE,
                       sign * lateral, jacobian=np.array(
                           [jacobians[u] for u in kinematics.su_ids]) if jacobian else None))
        smmap.save(str(path))
    finally:
        kinematics.close()


def test_map_compare_finds_the_ideal_map_exact_and_a_deliberately_wrong_one_wrong(tmp_path):
    ideal_map(tmp_path / 'ideal.yaml')
    ideal_map(tmp_path / 'wrong.yaml', sign=-1.0)
    good = run_compare('--urdf', default_urdf(), '--map', str(tmp_path / 'ideal.yaml'),
                       '--json')
    assert good.returncode == 0, good.stderr
    tile = json.loads(good.stdout)['tiles'][0]
    assert tile['mean_abs_err'] == pytest.approx(0.0, abs=1e-12)
    assert tile['sign_agreement'] == 1.0
    assert set(tile['normal_fraction']) == set(tile['omega']) == {'lateral_eq8', 'normal_dls'}
    assert len(tile['omega']['lateral_eq8']) == len(tile['su_ids']) == 15
    wrong = run_compare('--urdf', default_urdf(), '--map', str(tmp_path / 'wrong.yaml'))
    assert wrong.returncode == 0, wrong.stderr
    line = wrong.stdout.splitlines()[1].split()
    assert line[0] == '0' and line[3] == '0.0%'       # no sign right
    missing = run_compare('--urdf', default_urdf(), '--map', str(tmp_path / 'none.yaml'))
    assert missing.returncode == 2
    assert missing.stderr.strip().splitlines()[-1].startswith('error: cannot read map file')


def test_from_jacobian_measures_the_weights_of_the_stored_jacobians(tmp_path):
    """The demo's second method: the same tiles, their Jacobians' weights (regression's)."""
    from skin_reflex.sim.map_compare import compare_map
    ideal_map(tmp_path / 'wrong_weights.yaml', sign=-1.0, jacobian=True)
    ideal_map(tmp_path / 'no_jacobian.yaml')
    stored, = compare_map(default_urdf(), str(tmp_path / 'wrong_weights.yaml'))
    assert stored['sign_agreement'] == 0.0 and stored['jacobian_error'] == pytest.approx(0.0)
    derived, = compare_map(default_urdf(), str(tmp_path / 'wrong_weights.yaml'),
                           from_jacobian=True)
    assert derived['method'] == 'regression' and derived['sign_agreement'] == 1.0
    assert derived['mean_abs_err'] == pytest.approx(0.0, abs=1e-12)
    assert compare_map(default_urdf(), str(tmp_path / 'no_jacobian.yaml'),
                       from_jacobian=True) == []


def test_the_calibrated_skin_marks_what_it_cannot_see_and_map_compare_says_it(tmp_path):
    from skin_reflex.core.calibration import calibrate_robot
    from skin_reflex.core.compare import ideal_lateral
    from skin_reflex.core.robot_model import RobotModel
    from skin_reflex.sim.map_compare import compare_map, table
    from skin_reflex.wire.skin_urdf import parse, unobservable_of
    text = open(default_urdf(), encoding='utf-8').read()
    truth = RobotModel(text)
    smmap = SensoryMotorMap()
    for pose in ([0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0], [0.0, 0.9, 0.0, -0.7, 0.0, 0.6, 0.0],
                 [0.3, 0.7, 0.2, -1.0, 0.1, 0.7, 0.2]):
        jacobian, rest = truth.unit_readings(truth.joint_names, pose)
        smmap.add(Tile(truth.su_ids, truth.joint_names, pose,
                       np.array([ideal_lateral(c) for c in jacobian]), method='regression',
                       jacobian=jacobian, gravity=rest))
    mounts, skin, _ = calibrate_robot(text, smmap)
    marked = unobservable_of(parse(skin))
    # the units on the first link (its axis vertical): a turn about it is not seen
    first = {m.su_id for m in mounts if m.link == 'lbr_iiwa_link_1'}
    assert first and set(marked) == first
    assert all(any('turn about' in w for w in what) for what in marked.values())
    path, map_path = tmp_path / 'skin.urdf', tmp_path / 'map.yaml'
    path.write_text(skin)
    smmap.save(str(map_path))
    results = compare_map(str(path), str(map_path))
    assert set(results[0]['unobservable']) == {str(u) for u in first}
    text = table(results)
    assert all(f'su_{u}: its mount leaves' in text for u in first)
    assert text.count('its mount leaves') == len(first)
