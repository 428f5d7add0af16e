"""The command a real arm accepts: the box, the bounded solves, the ramp, the limits' files."""

import math

import numpy as np
import pytest

from skin_reflex.core import bounded_command as bc
from skin_reflex.ros.paths import default_urdf
from skin_reflex.wire.joint_limits import (joint_limits, JointLimitsError, limits_yaml,
                                           read_limits_yaml, urdf_limits)

URDF = """<robot name="two">
  <link name="base"/><link name="a"/><link name="b"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
    <axis xyz="0 0 1"/><limit lower="-1.0" upper="1.0" velocity="2.0" effort="1"/></joint>
  <joint name="j2" type="continuous"><parent link="a"/><child link="b"/>
    <axis xyz="0 1 0"/><limit velocity="0.3" effort="1"/></joint>
</robot>"""


def limits(acceleration=2.0, jerk=None):
    entries = None
    if jerk is not None:
        entries = read_limits_yaml(
            'joint_limits:\n' + ''.join(
                f'  {j}:\n    has_acceleration_limits: true\n    max_acceleration: '
                f'{acceleration}\n    has_jerk_limits: true\n    max_jerk: {jerk}\n'
                for j in ('j1', 'j2')))
    return joint_limits(['j1', 'j2'], urdf_limits(URDF), entries, [acceleration], 1.0)


def test_limits_come_from_the_urdf_and_the_file_and_bad_ones_say_why():
    lim = limits()
    assert lim.lower.tolist() == [-1.0, -math.inf] and lim.upper.tolist() == [1.0, math.inf]
    # the URDF's velocity, below the node's cap; the parameter's acceleration; no jerk
    assert lim.velocity.tolist() == [1.0, 0.3] and lim.acceleration.tolist() == [2.0, 2.0]
    assert np.isinf(lim.jerk).all()
    again = joint_limits(['j1', 'j2'], urdf_limits(URDF),
                         read_limits_yaml(limits_yaml(limits(jerk=50.0))), [9.0], 1.0)
    assert again.acceleration.tolist() == [2.0, 2.0] and again.jerk.tolist() == [50.0, 50.0]
    with pytest.raises(JointLimitsError, match=r"joints \['j3'\] are not moving joints"):
        joint_limits(['j1', 'j3'], urdf_limits(URDF), None, [2.0], 1.0)
    with pytest.raises(JointLimitsError, match=r"names joints \['elbow'\]"):
        joint_limits(['j1'], urdf_limits(URDF), read_limits_yaml(
            'joint_limits:\n  elbow:\n    has_acceleration_limits: true\n'
            '    max_acceleration: 1.0\n'), [2.0], 1.0)
    with pytest.raises(JointLimitsError, match=r"no acceleration limit for \['j2'\]"):
        joint_limits(['j1', 'j2'], urdf_limits(URDF), read_limits_yaml(
            'joint_limits:\n  j1:\n    has_acceleration_limits: true\n'
            '    max_acceleration: 1.0\n'), [2.0], 1.0)
    for text, says in (('joint_limits: [1, 2]', 'no joint_limits: mapping'),
                       ('joint_limits:\n  j1:\n    max_acceleration: .nan\n', 'finite number'),
                       ('joint_limits:\n  j1:\n    speed: 1\n', "unknown keys \\['speed'\\]"),
                       ('joint_limits:\n  j1:\n    has_jerk_limits: true\n', 'not above zero'),
                       ('{{{', 'not valid YAML')):
        with pytest.raises(JointLimitsError, match=says):
            read_limits_yaml(text)
    # a ROS parameter file of ros2_control's shape reads the same
    assert read_limits_yaml('node:\n  ros__parameters:\n    joint_limits:\n      j1: {}\n') \
        == {'j1': {}}


def test_the_shipped_kuka_urdf_has_bounds_and_velocities_for_every_joint():
    with open(default_urdf()) as f:
        found = urdf_limits(f.read())
    assert len(found) == 7
    assert all(lo < 0 < hi and 0 < v < 10 for lo, hi, v in found.values())


def test_the_box_stops_motion_toward_a_bound_inside_the_margin_and_brakes_before_it():
    lim = limits()
    lower, upper, bounded, _ = bc.velocity_box([0.95, 0.0], lim, 0.1)
    assert upper[0] == 0.0 and lower[0] == -1.0 and bounded[0]
    assert (lower[1], upper[1], bounded[1]) == (-0.3, 0.3, False)
    # 0.05 rad before the margin, braking at half of 2 rad/s^2: sqrt(2 * 1 * 0.05) rad/s
    lower, upper, _, _ = bc.velocity_box([0.85, 0.0], lim, 0.1)
    assert upper[0] == pytest.approx(math.sqrt(0.1))
    lower, upper, _, _ = bc.velocity_box([np.nan, 0.0], lim, 0.1)
    assert lower[0] == upper[0] == 0.0


def braking_run(positions, velocity, lim, margin, steps=2000):
    """Follow the box at 1 ms steps from a velocity toward the upper bound."""
    ramp = bc.Ramp(lim.acceleration, lim.jerk)
    ramp.velocity = np.array(velocity, dtype=float)
    q = np.array(positions, dtype=float)
    for k in range(steps):
        box = bc.velocity_box(q, lim, margin)
        command, _ = ramp.step(np.clip(ramp.velocity + 1.0, box.lower, box.upper), box)
        q = q + command * 0.001
    return q


def test_a_joint_driven_at_its_bound_stops_before_it():
    lim = limits()
    q = braking_run([0.0, 0.0], [1.0, 0.0], lim, 0.1)
    assert q[0] <= 1.0 - 0.1 + 1e-3


def test_the_ramp_keeps_the_acceleration_and_the_direction_of_the_change():
    lim = limits(acceleration=2.0)
    ramp = bc.Ramp(lim.acceleration, lim.jerk)
    target = np.array([0.4, -0.2])
    commands = []
    for k in range(400):
        command, kinds = ramp.step(target)
        commands.append(command)
    steps = np.abs(np.diff(np.vstack([np.zeros(2)] + commands), axis=0))
    assert steps.max() <= 2.0 * 0.001 + 1e-12
    # scaled as a whole: every command on the way from rest to the target
    for c in commands:
        assert c[1] == pytest.approx(-0.5 * c[0])
    np.testing.assert_allclose(commands[-1], target)
    # every command counts as 1 ms, however long since the last one: a late thread's
    # commands may reach the arm 1 ms apart
    command, kinds = ramp.step(np.zeros(2))
    assert np.abs(command - target).max() == pytest.approx(2.0 * 0.001)
    assert kinds == {'acceleration'}


def test_the_jerk_limited_ramp_keeps_the_jerk_and_lands_on_the_target():
    lim = limits(acceleration=2.0, jerk=40.0)
    ramp = bc.Ramp(lim.acceleration, lim.jerk)
    accels, commands = [np.zeros(2)], []
    for k in range(1500):
        command, _ = ramp.step(np.array([0.3, 0.0]) if k < 700 else np.zeros(2))
        commands.append(command)
        accels.append(ramp.acceleration.copy())
    jerks = np.abs(np.diff(np.array(accels), axis=0)) / 0.001
    assert jerks.max() <= 40.0 * 1.05
    assert np.abs(np.array(accels)).max() <= 2.0 + 1e-9
    assert commands[699][0] == pytest.approx(0.3, abs=1e-3)
    assert np.abs(commands[-1]).max() < 1e-3


@pytest.mark.parametrize('turn_at', [60, 150, 400])
def test_a_target_that_turns_back_while_the_ramp_accelerates_keeps_the_jerk(turn_at):
    # the target drops to zero while the command still speeds up toward 0.3: the
    # acceleration comes down at the jerk limit (the command goes on rising a little)
    # before it turns, not in a step to a held command
    lim = limits(acceleration=2.0, jerk=40.0)
    ramp = bc.Ramp(lim.acceleration, lim.jerk)
    accels, commands = [np.zeros(2)], []
    for k in range(2500):
        command, _ = ramp.step(np.array([0.3, 0.0]) if k < turn_at else np.zeros(2))
        commands.append(command)
        accels.append(ramp.acceleration.copy())
    jerks = np.abs(np.diff(np.array(accels), axis=0)) / 0.001
    assert jerks.max() <= 40.0 * 1.05, (jerks.max(), int(np.argmax(jerks.max(axis=1))))
    assert np.abs(np.array(accels)).max() <= 2.0 + 1e-9
    assert max(c[0] for c in commands) <= 0.3 + 1e-9
    assert np.abs(commands[-1]).max() < 1e-3


@pytest.mark.parametrize('acceleration', [4.0, -4.0, 0.0])
def test_a_jerk_limited_stop_from_any_acceleration_ends_at_zero_exactly(acceleration):
    # a ramp down that only neared zero would never stop commanding (Ramp.moving)
    ramp = bc.Ramp(np.full(2, 10.0), np.full(2, 400.0))
    ramp.velocity, ramp.acceleration = np.array([0.3, 0.0]), np.array([acceleration, 0.0])
    accels = [ramp.acceleration.copy()]
    for k in range(1000):
        ramp.step(np.zeros(2))
        accels.append(ramp.acceleration.copy())
        if not ramp.moving():
            break
    assert not ramp.moving() and k < 100, k
    assert np.abs(np.diff(np.array(accels), axis=0)).max() / 1e-3 <= 400.0 * 1.05


def test_normal_command_moves_the_unit_along_its_normal_and_keeps_the_box():
    rng = np.random.default_rng(1)
    jacobian = rng.normal(scale=0.3, size=(1, 3, 7))
    lim = bc.velocity_box(np.zeros(7), FakeLimits(7), 0.1)
    omega, kinds = bc.normal_command(jacobian, [1.0], lim)
    np.testing.assert_allclose(jacobian[0] @ omega, [0, 0, -0.1], atol=1e-6)
    assert kinds == set()
    # joint 0 at its bound: it does not move up, the others evade instead
    box = bc.velocity_box(np.array([0.95] + [0] * 6), FakeLimits(7), 0.1)
    omega, kinds = bc.normal_command(jacobian, [1.0], box)
    assert omega[0] <= 1e-12
    assert (jacobian[0] @ omega)[2] < -0.09


def test_normal_command_is_the_bounded_least_squares_whether_a_bound_is_active_or_not():
    # inside the position bounds the least squares is solved directly, the solver only
    # when a bound is active: both are the QP's optimum, as the solver finds it
    rng = np.random.default_rng(4)
    active = 0
    for _ in range(300):
        jacobian = rng.normal(scale=0.3, size=(1, 3, 7))
        rho = rng.uniform(-1.0, 1.0)
        # velocity limits far away: no scaling after the solve, the position bounds alone
        box = bc.velocity_box(rng.uniform(-1.0, 1.0, 7), FakeLimits(7, velocity=1e3), 0.1)
        omega, _ = bc.normal_command(jacobian, [rho], box)
        hessian = bc.damped_gram(jacobian[0])[0] + 1e-9 * np.eye(7)
        gradient = -jacobian[0].T @ np.array([0.0, 0.0, -rho * bc.NORMAL_SPEED_M_S])
        reference, _ = bc.solve_qp(hessian, gradient, np.zeros((0, 7)), np.zeros(0),
                                   np.zeros(0), np.zeros(0, dtype=bool), box.lower, box.upper)
        np.testing.assert_allclose(omega, reference, atol=1e-7)
        active += bool(np.any(np.isclose(omega, box.lower) | np.isclose(omega, box.upper)))
    assert 20 < active < 280, active     # both ways were taken


def test_near_a_singular_pose_the_damping_sets_in_and_conflicting_units_compromise():
    singular = np.zeros((1, 3, 3))
    singular[0, 2] = [0.2, 0.0, 0.0]
    singular[0, 0] = [0.0, 0.001, 0.0]
    box = bc.velocity_box(np.zeros(3), FakeLimits(3), 0.1)
    _, kinds = bc.normal_command(singular, [1.0], box)
    assert 'singular' in kinds
    # two units that pull joint 0 apart: the compromise is no faster than either alone
    a = np.zeros((2, 3, 3))
    a[0, 2, 0], a[1, 2, 0], a[0, 2, 1], a[1, 2, 2] = 0.2, -0.2, 0.1, 0.1
    omega, _ = bc.normal_command(a, [1.0, 1.0], box)
    alone = bc.alone_speeds(a, np.array([[0, 0, -0.1]] * 2))
    assert np.linalg.norm(omega) <= max(alone) + 1e-9


@pytest.mark.parametrize('singular', [False, True])
def test_alone_speeds_of_many_units_are_those_of_each_unit_alone(singular):
    rng = np.random.default_rng(3)
    jacobians = rng.normal(size=(bc.ALONE_LOOP_UNITS + 9, 3, 7)) * 0.3
    if singular:
        jacobians[4, 0] = 1e-4 * jacobians[4, 1]      # one unit near a singular pose
    targets = rng.normal(size=(len(jacobians), 3)) * 0.1
    speeds = bc.alone_speeds(jacobians, targets)
    for unit, (jacobian, target) in enumerate(zip(jacobians, targets)):
        alone = bc.alone_speeds(jacobian[None], target[None])[0]
        assert speeds[unit] == pytest.approx(alone, rel=1e-6), unit
    # each one the norm of its own damped least squares (undamped where it is regular)
    regular = np.linalg.lstsq(jacobians[0], targets[0], rcond=None)[0]
    assert speeds[0] == pytest.approx(np.linalg.norm(regular), rel=1e-6)


def test_with_a_task_the_command_is_the_closest_that_still_evades():
    jacobian = np.zeros((1, 3, 2))
    jacobian[0, 2] = [0.2, 0.0]           # joint 0 moves the unit along its normal
    box = bc.velocity_box(np.zeros(2), FakeLimits(2), 0.1)
    omega, _ = bc.normal_command(jacobian, [1.0], box, task=[0.3, 0.25])
    # joint 1 keeps the task, joint 0 evades at the speed: -0.1 m/s / 0.2 = -0.5 rad/s
    np.testing.assert_allclose(omega, [-0.5, 0.25], atol=1e-6)
    # inverted: toward the hand at least at the speed, the task kept where it does
    omega, _ = bc.normal_command(jacobian, [-1.0], box, task=[0.9, 0.25])
    np.testing.assert_allclose(omega, [0.9, 0.25], atol=1e-6)
    # eq. 8: the task's part that moves the unit in is taken out
    omega, _ = bc.lateral_command(np.array([0.1, 0.0]), np.array([[1.0, 0.0]]), [1.0], box,
                                  task=[-0.3, 0.25])
    np.testing.assert_allclose(omega, [0.1, 0.25], atol=1e-6)


def test_the_arms_check_refuses_steps_and_bounds_and_takes_ramps():
    check = bc.CommandCheck(limits(acceleration=2.0))
    at_rest = [0.0, 0.0]
    assert check.check([0.0, 0.0], 0.0, at_rest) == set()
    assert check.check([0.002, 0.001], 0.001, at_rest) == set()          # 2 rad/s^2
    assert check.check([0.02, 0.001], 0.002, at_rest) == {'acceleration'}    # a step
    # a command that does not follow the last (one lost between) is not judged by it
    assert check.check([0.3, 0.0], 0.05, at_rest, follows=False) == set()
    assert check.check([0.3, 0.0], 0.051, [1.0, 0.0]) == {'position'}    # at the bound, on
    assert check.check([0.3, 0.5], 0.052, at_rest) == {'velocity', 'acceleration'}


@pytest.mark.parametrize('period_s', [0.001, 0.002])
def test_the_arms_check_takes_a_smooth_motion_within_its_jerk_at_any_acceleration(period_s):
    # from rest and back at 2 Hz: 2.5 rad/s^2 and 32 rad/s^3 at their peaks, within 10
    # and 100. The jerk is judged on two accelerations over the same period: judged on
    # one with the slack in its period against one without, the motion looked 0.8
    # rad/s^2 a command off at its peak acceleration
    check = bc.CommandCheck(limits(acceleration=10.0, jerk=100.0))
    t = np.arange(0.0, 1.0, period_s)
    velocity = 0.2 * (1.0 - np.cos(2 * np.pi * 2.0 * t))
    broken = set()
    for stamp, v in zip(t, velocity):
        broken |= check.check([v, 0.0], stamp, [0.0, 0.0])
    assert broken == set()
    # and a step of the acceleration is still a jerk it refuses
    assert check.check([velocity[-1] + 0.009, 0.0], t[-1] + period_s, [0.0, 0.0]) == {'jerk'}


class FakeLimits:
    """Limits of n joints: bounds +-1 rad, 1 rad/s (or velocity), 2 rad/s^2."""

    def __init__(self, n, velocity=1.0):
        self.lower, self.upper = -np.ones(n), np.ones(n)
        self.velocity, self.acceleration = np.full(n, velocity), np.full(n, 2.0)
        self.jerk = np.full(n, np.inf)
