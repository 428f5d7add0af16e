"""The regression recovers a known Jacobian from synthetic records (core/regression.py)."""

import numpy as np
import pytest
from skin_reflex.core.compare import ideal_lateral
from skin_reflex.core.pattern import simultaneous_patterns
from skin_reflex.core.regression import MAX_LAG_S, regress_jacobians, regress_simultaneous

DT = 0.001


def record(c, excited, coupled=None, noise=0.05, seed=1, window='hann', pre_s=0.5):
    """
    Return a record: pre_s at rest, 0.5 s of the paper's pattern on one joint, 0.5 s rest.

    The units' accelerations (units x 3) are the tangential C q'' of the true Jacobians
    ``c`` (units x 3 x dofs), a centripetal term in q'^2, gravity turning with the
    displacement, gravity at the pose and noise; ``coupled`` = (joint, gain, lag_s): a
    second joint that follows the first a little, as a compliant arm's do.
    """
    rng = np.random.default_rng(seed)
    n_units, _, n_dofs = c.shape
    t = np.arange(0.0, pre_s + 1.0, DT)
    omega = np.zeros((len(t), n_dofs))
    during = (t >= pre_s) & (t < pre_s + 0.5)
    t_pattern = t[during] - pre_s
    envelope = np.sin(np.pi * t_pattern / 0.5) ** 2 if window == 'hann' else 1.0
    omega[during, excited] = 0.4 * np.sin(2 * np.pi * 2.0 * t_pattern) * envelope
    if coupled is not None:
        joint, gain, lag = coupled
        omega[:, joint] = gain * np.interp(t - lag, t, omega[:, excited], left=0.0)
    q = np.cumsum(omega, axis=0) * DT + np.linspace(0.2, -0.4, n_dofs)
    qd = np.gradient(q, DT, axis=0)
    qdd = np.gradient(qd, DT, axis=0)
    centripetal = rng.normal(0, 0.3, (n_units, 3))
    turning = rng.normal(0, 5.0, (n_units, 3, n_dofs))
    g0 = rng.normal(0, 5.0, (n_units, 3))
    accel = (np.einsum('uad,td->tua', c, qdd)
             + np.einsum('ua,t->tua', centripetal, qd[:, excited] ** 2)
             + np.einsum('uad,td->tua', turning, q - q[0]) + g0
             + rng.normal(0, noise, (len(t), n_units, 3)))
    return t, q, accel


def jacobians(seed=0, n_units=4, n_dofs=5):
    c = np.random.default_rng(seed).normal(0, 0.3, (n_units, 3, n_dofs))
    c[1, :, 2] = 0.0      # joint 2 cannot move unit 1
    return c


def test_the_excited_joints_column_is_recovered_within_5_percent():
    c = jacobians()
    t, q, accel = record(c, excited=2)
    result = regress_jacobians(t, q, accel)
    for unit in (0, 2, 3):
        true = c[unit, :, 2]
        assert np.linalg.norm(result.jacobian[unit, :, 2] - true) <= 0.05 * np.linalg.norm(true)
    # a joint that moves a unit not at all, and joints that did not move: no weight
    assert np.all(result.jacobian[1, :, 2] == 0.0)
    assert result.lateral[1, 2] == 0.0
    for joint in (0, 1, 3, 4):
        assert np.all(result.jacobian[:, :, joint] == 0.0)
    np.testing.assert_allclose(result.lateral[[0, 2, 3], 2],
                               [ideal_lateral(c[u])[2] for u in (0, 2, 3)], atol=0.03)


def test_a_noise_free_record_gives_the_jacobian_exactly_not_the_filters_gain():
    """
    The accelerations pass the smoothing that q'' passes: the column comes out exact.

    The sim's record, noise-free: positions stepped with the velocity (q_k = q_k-1 + dt
    v_k), the accelerometer the velocity's difference. Smoothed by the filter's zeroth
    derivative instead, every column read 1.7 % high.
    """
    t = np.arange(-0.5, 1.0, DT)
    envelope = np.sin(np.pi * np.clip(t, 0.0, 0.5) / 0.5) ** 2
    v = np.where((t >= 0.0) & (t <= 0.5), 0.4 * np.sin(2 * np.pi * 2.0 * t) * envelope, 0.0)
    q = np.column_stack([np.cumsum(v) * DT, np.zeros_like(t)])
    column = np.array([0.3, -0.1, 0.5])
    accel = (np.diff(v, prepend=0.0) / DT)[:, None, None] * column + [0.0, 0.0, 9.81]
    result = regress_jacobians(t, q, accel)
    np.testing.assert_allclose(result.jacobian[0, :, 0], column, rtol=1e-3)


def test_a_coupled_second_joint_is_told_apart_from_the_excited_one():
    c = jacobians(seed=3)
    # joint 4 follows joint 2 at a fifth of its speed, 20 ms late
    t, q, accel = record(c, excited=2, coupled=(4, 0.2, 0.02), seed=4)
    result = regress_jacobians(t, q, accel)
    for unit in (0, 2, 3):
        true = c[unit, :, 2]
        assert np.linalg.norm(result.jacobian[unit, :, 2] - true) <= 0.05 * np.linalg.norm(true)


@pytest.mark.parametrize('lag_ms', [0, 7, 48, 95, 250, 390])
def test_frames_that_lag_the_joint_states_are_aligned_first(lag_ms):
    """The explorer's frames arrive late on a busy machine: 2-48 ms in the demo, 400 ms."""
    c = jacobians(seed=5)
    t, q, accel = record(c, excited=2, seed=6, window='rectangular')
    # frame i holds the sample of lag_ms earlier (the first ones repeat the rest before)
    late = np.concatenate([np.repeat(accel[:1], lag_ms, axis=0), accel[:len(t) - lag_ms]])
    result = regress_jacobians(t, q, late)
    assert result.lag_s == pytest.approx(lag_ms / 1000.0, abs=0.0015)
    for unit in (0, 2, 3):
        true = c[unit, :, 2]
        assert np.linalg.norm(result.jacobian[unit, :, 2] - true) <= 0.05 * np.linalg.norm(true)
    if lag_ms >= 48:
        # taken as aligned, the same record misses (what the explorer stored before)
        aligned = regress_jacobians(t, q, late, max_lag_s=0.0)
        assert max(np.linalg.norm(aligned.jacobian[u, :, 2] - c[u, :, 2])
                   / np.linalg.norm(c[u, :, 2]) for u in (0, 2, 3)) > 0.05


@pytest.mark.parametrize('lag_ms', [0, 200, 500, 700])
def test_a_record_lagging_beyond_the_search_is_left_unexplained(lag_ms):
    """Frames lagged by over MAX_LAG_S: no shift explains them, and the result says so."""
    c = jacobians(seed=5)
    # a second more at rest before: frame i of the record is the sample lag_ms earlier
    t, q, accel = record(c, excited=2, seed=6, pre_s=1.5)
    first = 1000
    result = regress_jacobians(t[first:] - t[first], q[first:],
                               accel[first - lag_ms:len(t) - lag_ms])
    if lag_ms <= 1000 * MAX_LAG_S:
        assert result.lag_s == pytest.approx(lag_ms / 1000.0, abs=0.0015)
        assert result.unexplained < 0.02
    else:
        assert result.unexplained > 0.5


def test_a_record_whose_motion_is_not_felt_has_no_share_to_judge():
    t, q, accel = record(np.zeros((3, 3, 4)), excited=1, noise=0.2, seed=7)
    assert np.isnan(regress_jacobians(t, q, accel).unexplained)


def test_noise_alone_gives_no_weight():
    c = np.zeros((3, 3, 4))
    t, q, accel = record(c, excited=1, noise=0.2, seed=7)
    result = regress_jacobians(t, q, accel)
    assert np.all(result.jacobian == 0.0) and np.all(result.lateral == 0.0)


def test_a_record_of_the_wrong_shape_is_refused():
    t, q, accel = record(jacobians(), excited=0)
    with pytest.raises(ValueError):
        regress_jacobians(t, q, accel[:, :, :2])
    with pytest.raises(ValueError):
        regress_jacobians(t[:20], q[:20], accel[:20])


def simultaneous_record(c, noise=0.05, seed=2, lag_samples=0):
    """Every joint at once (pattern.simultaneous_patterns), with gravity, centripetal, noise."""
    rng = np.random.default_rng(seed)
    n_units, _, n_dofs = c.shape
    patterns = simultaneous_patterns(n_dofs, 0.4, 10.0)
    t = np.arange(0.0, 2.0, DT)
    omega = np.array([p.velocity(t - 0.2) for p in patterns]).T
    q = np.cumsum(omega, axis=0) * DT + np.linspace(0.2, -0.4, n_dofs)
    qd = np.gradient(q, DT, axis=0)
    qdd = np.gradient(qd, DT, axis=0)
    turning = rng.normal(0, 5.0, (n_units, 3, n_dofs))
    centripetal = rng.normal(0, 0.3, (n_units, 3, n_dofs))
    accel = (np.einsum('uad,td->tua', c, qdd) + np.einsum('uad,td->tua', turning, q - q[0])
             + np.einsum('uad,td->tua', centripetal, qd ** 2) + rng.normal(0, 5.0, (n_units, 3))
             + rng.normal(0, noise, (len(t), n_units, 3)))
    if lag_samples:
        accel = np.concatenate([np.repeat(accel[:1], lag_samples, axis=0),
                                accel[:len(t) - lag_samples]])
    return t, q, accel


@pytest.mark.parametrize('lag_ms', [0, 30])
def test_a_simultaneous_record_gives_every_column_within_5_percent(lag_ms):
    c = jacobians(seed=8, n_dofs=7)
    c[2, :, 4:] = 0.0       # the last joints cannot move unit 2 (a unit near the base)
    result = regress_simultaneous(*simultaneous_record(c, lag_samples=lag_ms))
    assert result.lag_s == pytest.approx(lag_ms / 1000.0, abs=0.0015)
    for unit in range(c.shape[0]):
        error = np.linalg.norm(result.jacobian[unit] - c[unit]) / np.linalg.norm(c[unit])
        assert error <= 0.05, (unit, error)
    # no weight from joints that cannot move the unit (their crosstalk stays out)
    assert np.all(result.jacobian[2, :, 4:] == 0.0) and np.all(result.lateral[2, 4:] == 0.0)


def test_a_joint_that_moves_a_unit_mostly_sideways_keeps_the_sign_of_its_weight():
    """The column's test, not each axis's: a small z of a joint that moves the unit stays."""
    c = jacobians(seed=8, n_dofs=7)
    c[2, :, 4] = [0.06, 0.0, -0.012]   # sideways, a little away: w* = +0.17
    c[2, :, 5:] = 0.0
    # a residual of 0.25 m/s^2: what a sim record's unmodelled terms (velocity products
    # of other joints) leave beside the sensor's noise
    record = simultaneous_record(c, noise=0.25)
    result = regress_simultaneous(*record)
    assert ideal_lateral(c[2])[4] == pytest.approx(0.1667, abs=1e-4)
    assert result.lateral[2, 4] > 0.05, result.jacobian[2, :, 4]
    assert np.all(result.lateral[2, 5:] == 0.0)
    # each axis on its own at 12 errors (the test before, at 8 of the errors as they
    # were counted then) loses the weight
    assert regress_simultaneous(*record, t_min=12.0, t_column=0.0).lateral[2, 4] == 0.0
