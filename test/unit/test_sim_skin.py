"""
The simulated arm and skin, in-process (pybullet itself, no ROS).

The accelerometer is checked against two things the sim does not use to compute it: the
unit orientations an independent forward kinematics of the URDF gives, and the point
acceleration pybullet's own Jacobian predicts at each unit.
"""

import math
from pathlib import Path
import xml.etree.ElementTree as ET

import numpy as np
from panda_robot import panda_urdf_text
import pybullet
import pytest

from skin_reflex.ros.paths import default_urdf
from skin_reflex.sim.random_skin import random_skin
from skin_reflex.sim.robot import DEFAULT_POSE, rest_drift, SimError, SimulatedArm
from skin_reflex.sim.skin import (distance_to_ticks, ray_box_distances, SimulatedSkin,
                                  SkinFrame, StuckSensors, TouchScriptPlayer)
from skin_reflex.wire.touch import load_touch_script, TouchScriptError

pytestmark = pytest.mark.sim

G = 9.81


def rpy_matrix(r, p, y):
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), \
        math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def axis_matrix(axis, q):
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(q) * k + (1 - math.cos(q)) * k @ k


def urdf_orientations(path, positions):
    """Return {link: world rotation} from the URDF text alone (base fixed, identity)."""
    joints = ET.parse(path).getroot().findall('joint')
    by_child = {j.find('child').get('link'): j for j in joints}
    cache = {}

    def world(link):
        if link not in by_child:
            return np.eye(3)
        if link not in cache:
            j = by_child[link]
            origin = j.find('origin')
            rot = rpy_matrix(*[float(v) for v in origin.get('rpy', '0 0 0').split()])
            if j.get('type') == 'revolute':
                axis = [float(v) for v in j.find('axis').get('xyz').split()]
                rot = rot @ axis_matrix(np.array(axis), positions[j.get('name')])
            cache[link] = world(j.find('parent').get('link')) @ rot
        return cache[link]
    return {c: world(c) for c in by_child}


@pytest.fixture
def world():
    arm = SimulatedArm(default_urdf(), velocity_lag_s=0.0)
    arm.reset(DEFAULT_POSE)
    skin = SimulatedSkin(arm, accel_noise_m_s2=0.05, seed=1)
    skin.update()
    yield arm, skin
    arm.close()


def test_the_default_robot_has_15_units_and_7_joints(world):
    arm, skin = world
    assert skin.su_ids == list(range(1, 16))
    assert arm.joint_names == [f'lbr_iiwa_joint_{i}' for i in range(1, 8)]


def test_at_rest_every_unit_reads_gravity_as_the_urdf_orientation_predicts(world):
    arm, skin = world
    readings = []
    for _ in range(300):
        arm.step()
        skin.update()
        readings.append(skin.sample().accel_counts * (2 * 9.80665 / 512))
    mean = np.mean(readings[100:], axis=0)
    rotations = urdf_orientations(default_urdf(), dict(zip(arm.joint_names, DEFAULT_POSE)))
    for row, unit in enumerate(skin.su_ids):
        expected = rotations[f'su_{unit}'].T @ np.array([0.0, 0.0, G])
        # noise averages out over 200 samples; what is left is quantization (0.038 m/s^2)
        assert np.allclose(mean[row], expected, atol=0.06), (unit, mean[row], expected)


def test_a_joint_with_known_acceleration_gives_the_jacobians_point_acceleration(world):
    arm, skin = world
    accel_rad_s2 = 3.0
    joint = 1                       # lbr_iiwa_joint_2: moves every unit but 1 and 2
    for _ in range(5):
        arm.step()
        skin.update()
    history = []
    for k in range(1, 40):
        command = np.zeros(arm.n_joints)
        command[joint] = accel_rad_s2 * k * arm.time_step_s
        arm.command_velocity(command)
        arm.step()
        skin.update()
        history.append((arm.joint_states(), skin.accel_m_s2.copy(), skin.rotations.copy()))
    (q, qd, _), accel, rotations = history[-1]
    qdd = (qd - history[-2][0][1]) / arm.time_step_s
    assert qdd[joint] == pytest.approx(accel_rad_s2, rel=0.02)
    moved = 0
    for row, link in enumerate(arm.su_links):
        state = pybullet.getLinkState(arm.body, link, computeForwardKinematics=1,
                                      physicsClientId=arm.client)
        com, com_rot = np.array(state[0]), np.array(
            pybullet.getMatrixFromQuaternion(state[1])).reshape(3, 3)
        local = com_rot.T @ (np.array(state[4]) - com)
        jac, _ = pybullet.calculateJacobian(arm.body, link, local.tolist(), q.tolist(),
                                            qd.tolist(), [0.0] * arm.n_joints,
                                            physicsClientId=arm.client)
        predicted_world = np.array(jac) @ qdd
        measured = accel[row] - rotations[row].T @ np.array([0.0, 0.0, G])
        predicted = rotations[row].T @ predicted_world
        # the centripetal part at qd <= 0.12 rad/s is below 0.015 m/s^2
        assert np.allclose(measured, predicted, atol=0.03 + 0.03 * np.linalg.norm(predicted)), \
            (skin.su_ids[row], measured, predicted)
        moved += np.linalg.norm(predicted) > 0.3
    assert moved >= 10


def test_proximity_curve_gives_350_ticks_at_about_2_mm():
    assert distance_to_ticks(0.002) >= 350
    assert 340 < distance_to_ticks(0.00206) < 360
    assert distance_to_ticks(np.inf) == pytest.approx(30)


def test_a_hand_at_2_mm_is_seen_by_that_unit_alone_and_follows_it(world):
    arm, skin = world
    skin.touch(11, 0.002)
    arm.step()
    skin.update()
    ticks = dict(zip(skin.su_ids, skin.sample().proximity_ticks))
    assert ticks[11] >= 350
    assert all(t < 60 for u, t in ticks.items() if u != 11), ticks
    # the hand follows the unit while the arm moves
    arm.command_velocity([0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0])
    for _ in range(300):
        arm.step()
        skin.update()
    assert skin.sample().proximity_ticks[skin.su_ids.index(11)] >= 350
    skin.release(11)
    arm.step()
    skin.update()
    assert skin.sample().proximity_ticks[skin.su_ids.index(11)] < 60


def test_a_hand_that_overlaps_a_link_leaves_the_arm_still(world):
    # a hand on a curved link can reach into the link beside its unit (the Panda's, seen:
    # it struck the arm, and the unit moved though the mixer commanded nothing)
    arm, skin = world
    for _ in range(300):
        arm.step()
        skin.update()
    pose = arm.positions.copy()
    skin.touch(11, 0.001)
    row = skin.su_ids.index(11)
    hand = skin.hands[11].body
    skin.hands[11].follow = False       # left where it is put: 15 mm inside the arm
    inside = skin.positions[row] - 0.015 * skin.rotations[row][:, 2]
    pybullet.resetBasePositionAndOrientation(hand, inside.tolist(), (0, 0, 0, 1),
                                             physicsClientId=arm.client)
    for _ in range(200):
        arm.step()
        skin.update()
    assert not pybullet.getContactPoints(arm.body, hand, physicsClientId=arm.client)
    assert np.max(np.abs(arm.positions - pose)) < 1e-4, arm.positions - pose


def panda_skin(folder):
    """Write the Panda of pybullet_data (fingers fixed) with a random skin of 15 units."""
    path = folder / 'panda_skin.urdf'
    path.write_text(random_skin(panda_urdf_text(), 15, np.random.default_rng(4))[0])
    return path


@pytest.mark.parametrize('robot', ['kuka', 'panda'])
def test_a_hand_is_seen_by_its_unit_at_its_distance_on_every_unit(robot, tmp_path):
    # on the Panda's curved links the rays of pybullet missed a hand at 1 mm, or saw it
    # at 0.1 mm: the distance is the box's, from the unit along its normal
    arm = SimulatedArm(default_urdf() if robot == 'kuka' else panda_skin(tmp_path))
    low, high = arm.lower_limits, arm.upper_limits
    pose = np.where(np.isfinite(low) & np.isfinite(high), 0.3 * low + 0.7 * high, 0.5)
    arm.reset(pose)
    skin = SimulatedSkin(arm)
    skin.update()
    for distance_mm in (0.0, 1.0, 2.0, 5.0, 29.0):
        for unit in skin.su_ids:
            skin.touch(unit, distance_mm / 1000.0)
            skin.update()
            seen = skin.proximity_distances()[skin.su_ids.index(unit)]
            assert seen == pytest.approx(distance_mm / 1000.0, abs=1e-9), (unit, seen)
            skin.release(unit)
    arm.close()


def test_ray_box_distances_meet_a_face_start_inside_and_miss_beside_or_beyond():
    rotation = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    centres, rotations = np.array([[0.0, 0.0, 0.006]]), rotation[None]
    half = np.array([0.012, 0.012, 0.005])
    origins = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.004], [0.03, 0.0, 0.0],
                        [0.0, 0.0, -0.05], [0.011, 0.0, 0.0]])
    up = np.tile([0.0, 0.0, 1.0], (5, 1))
    distances = ray_box_distances(origins, up, centres, rotations, half, 0.03)
    np.testing.assert_allclose(distances[[0, 1, 4]], [0.001, 0.0, 0.001])
    assert np.isinf(distances[2]) and np.isinf(distances[3])    # beside, beyond range
    # tilted 45 degrees about x: the face is met further along the ray
    tilted = np.array([[0.0, np.sqrt(0.5), np.sqrt(0.5)]])
    assert ray_box_distances(origins[:1], tilted, centres, rotations, half, 0.03)[0] \
        == pytest.approx(0.001 / np.sqrt(0.5))
    # no box: nothing seen; two boxes: the nearest
    assert np.isinf(ray_box_distances(origins, up, np.zeros((0, 3)), np.zeros((0, 3, 3)),
                                      half, 0.03)).all()
    two = ray_box_distances(origins[:1], up[:1], np.array([[0.0, 0.0, 0.02], [0.0, 0.0, 0.008]]),
                            np.stack([rotation, rotation]), half, 0.03)
    assert two[0] == pytest.approx(0.003)


def test_the_robot_itself_is_never_seen(world):
    arm, skin = world
    arm.reset([0.0, 1.9, 0.0, -2.0, 0.0, 2.0, 0.0])   # folded: links close to the units
    for _ in range(3):
        arm.step()
        skin.update()
    assert np.all(np.isinf(skin.proximity_distances()))


def test_touch_script_plays_touches_and_taps(world, tmp_path):
    arm, skin = world
    script = tmp_path / 'touches.yaml'
    script.write_text('touches:\n'
                      '  - {at_s: 0.0, units: [11, 12], distance_mm: 1.0, duration_s: 0.05}\n'
                      '  - {at_s: 0.1, units: [4], tap: true}\n')
    events = load_touch_script(str(script), skin.su_ids)
    player = TouchScriptPlayer(skin, events, arm.time_s)
    seen, tapped = set(), False
    for _ in range(200):
        player.step(arm.time_s)
        arm.step()
        skin.update()
        frame = skin.sample()
        seen |= {u for u, t in zip(skin.su_ids, frame.proximity_ticks) if t > 350}
        tapped |= abs(skin._tap_signal()[skin.su_ids.index(4), 2]) > 5.0
    assert seen == {11, 12} and tapped and player.done and not skin.hands


@pytest.mark.parametrize('text, message', [
    ('[{at_s: 0, units: [99]}]', 'units \\[99\\] the robot does not have'),
    ('[{at_s: -1, units: [1]}]', 'at_s >= 0'),
    ('[{at_s: 0, units: [1], speed: 3}]', "unknown keys \\['speed'\\]"),
    ('{touches: 3}', 'a list of touches'),
])
def test_bad_touch_scripts_are_refused(text, message):
    with pytest.raises(TouchScriptError, match=message):
        load_touch_script(text + '\n', list(range(1, 16)))


def test_velocity_lag_and_clamping():
    arm = SimulatedArm(default_urdf(), velocity_lag_s=0.02)
    try:
        arm.reset(DEFAULT_POSE)
        assert arm.command_velocity([10.0] + [0.0] * 6)[0] == pytest.approx(1.71)
        for _ in range(20):
            arm.step()
        # one time constant: 1 - 1/e of the command
        assert arm.joint_states()[1][0] == pytest.approx(1.71 * (1 - math.exp(-20 / 21)),
                                                         rel=0.05)
    finally:
        arm.close()


def test_no_joint_passes_its_velocity_limit_even_when_the_others_drive_it():
    # compliant motors (30 % force) and every joint at full speed back and forth: without
    # the hold, joint 1 reached 1.29 times its limit
    arm = SimulatedArm(default_urdf(), max_force_scale=0.3)
    try:
        arm.reset(DEFAULT_POSE)
        worst = np.zeros(arm.n_joints)
        for step in range(3000):
            arm.command_velocity(np.full(arm.n_joints, 1e9) * (-1) ** (step // 300))
            arm.step()
            worst = np.maximum(worst, np.abs(arm.joint_states()[1]) / arm.velocity_limits)
        assert np.all(worst <= 1.0 + 1e-9), worst
    finally:
        arm.close()


def test_a_touch_message_without_at_s_starts_now_and_one_without_units_is_refused():
    events = load_touch_script('[{units: [11], distance_mm: 1.0, duration_s: 2.0}]')
    assert events[0].at_s == 0.0 and events[0].units == (11,)
    assert load_touch_script('[{unit: 4}]')[0].units == (4,)
    with pytest.raises(TouchScriptError, match='names no units'):
        load_touch_script('[{duration_s: 2.0}]')


def test_a_urdf_without_skin_units_is_refused(tmp_path):
    bare = tmp_path / 'bare.urdf'
    bare.write_text(open(default_urdf()).read().replace('su_', 'pad_'))
    with pytest.raises(SimError, match='no skin unit'):
        SimulatedArm(bare)
    with pytest.raises(SimError, match='cannot read URDF .*missing.urdf: No such file'):
        SimulatedArm(tmp_path / 'missing.urdf')


def test_with_zero_commands_the_arm_holds_its_pose_on_two_arms(tmp_path):
    # velocity motors alone let gravity creep (doc/benchmarks.md, bench_at_rest)
    xarm = tmp_path / 'xarm6_skin.urdf'
    xarm.write_text(random_skin((Path(__file__).parents[1] / 'data' / 'urdf' / 'xarm6.urdf')
                                .read_text(), 15, np.random.default_rng(5))[0])
    rng = np.random.default_rng(6)
    for urdf, pose, moved_first in ((default_urdf(), DEFAULT_POSE, False), (xarm, None, True)):
        if pose is None:
            arm = SimulatedArm(urdf)
            low, high = arm.lower_limits, arm.upper_limits
            arm.close()
            pose = low + (high - low) * rng.uniform(0.05, 0.95, len(low))
        assert rest_drift(urdf, pose, 60.0, moved_first) < 1e-3, (urdf, pose)


def test_the_start_pose_is_the_kukas_default_only_on_the_kuka(tmp_path):
    # a 7-joint arm that is not the installed KUKA starts mid-range, not at its pose
    import pybullet_data
    folder = Path(pybullet_data.getDataPath(), 'franka_panda')
    text = (folder / 'panda.urdf').read_text().replace('package://', f'{folder}/')
    panda = tmp_path / 'panda_skin.urdf'
    panda.write_text(random_skin(text, 15, np.random.default_rng(3))[0])
    kuka = SimulatedArm(default_urdf())
    try:
        assert kuka.start_pose(np.arange(7), True) == list(DEFAULT_POSE)
    finally:
        kuka.close()
    arm = SimulatedArm(str(panda))
    try:
        joints = np.arange(7)
        start = np.array(arm.start_pose(joints, False))
        np.testing.assert_allclose(start, 0.5 * (arm.lower_limits[:7] + arm.upper_limits[:7]))
        assert np.all(start > arm.lower_limits[:7]) and np.all(start < arm.upper_limits[:7])
        assert not np.allclose(start, DEFAULT_POSE)
    finally:
        arm.close()


def test_a_stuck_unit_sends_the_sample_it_had_when_it_stuck_until_it_is_released():
    stuck = StuckSensors([1, 2, 3])
    rng = np.random.default_rng(0)

    def frame():
        return SkinFrame(rng.integers(-500, 500, (3, 3)), rng.integers(30, 1000, 3),
                         rng.integers(0, 1000, 3))
    first = stuck.apply(frame(), (2,))
    held = (first.accel_counts[1].copy(), first.proximity_ticks[1], first.temperature_counts[1])
    for _ in range(5):
        later = stuck.apply(frame(), (2,))
        np.testing.assert_array_equal(later.accel_counts[1], held[0])
        assert (later.proximity_ticks[1], later.temperature_counts[1]) == held[1:]
        assert not np.array_equal(later.accel_counts[0], first.accel_counts[0])
    fresh = frame()
    expected = fresh.accel_counts.copy()
    np.testing.assert_array_equal(stuck.apply(fresh, ()).accel_counts, expected)
    assert stuck.unknown((2, 9)) == [9]
