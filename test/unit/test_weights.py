"""
Eq. 6 on synthetic accelerometer records made from known unit motion.

Each record is what a unit on a rigid link would read while one revolute joint plays
the pattern: tangential (alpha x r) and centripetal acceleration, the slowly rotating
gravity vector, sensor noise and 10-bit quantization, 0.5 s before and after.

The tolerance on the magnitude is not a fixed number but a bound each unit earns:
eq. 6 would give exactly |u_z| / (|u_x| + |u_y| + |u_z|) from the tangential
acceleration alone (u = axis x r in the unit frame). The rotating gravity vector,
the centripetal term and the filtered noise can each add to or take from every axis'
max - min at most their own peak-to-peak, so the extracted weight must lie between the
ratios those worst cases give. A unit "moves clearly" along z when its tangential z
amplitude is over twice those disturbances; for those the sign must be right.
"""

import math

import numpy as np
import pytest

from skin_reflex.core.pattern import ExplorationPattern
from skin_reflex.core.weights import lateral_weights
from skin_reflex.wire.datagram import ACCEL_M_S2_PER_COUNT

RATE_HZ = 1000.0
GRAVITY = np.array([0.0, 0.0, -9.81])
NOISE_M_S2 = 0.1
NOISE_PP_FILTERED = 0.25   # generous peak-to-peak of 0.1 m/s^2 rms noise after a 25 Hz low-pass


def rotation(axis, angle):
    """Return rotation matrices about a unit axis for an array of angles (Rodrigues)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    angle = np.asarray(angle)[..., None, None]
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def random_rotation(rng):
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def synthetic_record(pattern, axis, r0, rot0, rng):
    """Return (samples x 3) specific force in the unit frame for one unit and one joint."""
    t = np.arange(0.0, pattern.duration_s + 1.0, 1.0 / RATE_HZ) - 0.5
    phi, omega, alpha = pattern.position(t), pattern.velocity(t), pattern.acceleration(t)
    rot_joint = rotation(axis, phi)
    r = rot_joint @ r0
    a = (alpha[:, None] * np.cross(axis, r)
         + omega[:, None] ** 2 * (np.dot(r, axis)[:, None] * axis - r))
    rot_unit = rot_joint @ rot0
    force = np.einsum('nji,nj->ni', rot_unit, a - GRAVITY)
    force += rng.normal(scale=NOISE_M_S2, size=force.shape) + rng.normal(scale=0.2, size=3)
    return np.round(force / ACCEL_M_S2_PER_COUNT) * ACCEL_M_S2_PER_COUNT


def random_units(n, seed):
    rng = np.random.default_rng(seed)
    units = []
    for _ in range(n):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        r0 = rng.uniform(-0.8, 0.8, size=3)
        units.append((axis, r0, random_rotation(rng)))
    return units, rng


def expected_bounds(pattern, axis, r0, rot0):
    """Return (ideal weight, lowest and highest |w| the disturbances allow, clear sign)."""
    u = rot0.T @ np.cross(axis, r0)
    tangential = pattern.peak_acceleration() * np.abs(u) * 2.0 * _pp_fraction(pattern)
    gravity = pattern.peak_displacement() * np.abs(rot0.T @ np.cross(axis, GRAVITY)) * 1.05
    centripetal = pattern.peak_velocity() ** 2 * np.linalg.norm(r0)
    disturbance = gravity + centripetal + NOISE_PP_FILTERED
    ideal = -np.sign(u[2]) * np.abs(u[2]) / np.abs(u).sum()
    low_z, high_z = max(tangential[2] - disturbance[2], 0.0), tangential[2] + disturbance[2]
    low_xy = np.maximum(tangential[:2] - disturbance[:2], 0.0).sum()
    high_xy = (tangential[:2] + disturbance[:2]).sum()
    lowest = low_z / (low_z + high_xy) if low_z > 0 else 0.0
    highest = high_z / (high_z + low_xy)
    clear = tangential[2] > 2.0 * disturbance[2]
    return ideal, lowest, highest, clear


def _pp_fraction(pattern):
    """Return max - min of alpha over twice its peak: 1 for the sine, less for Hann."""
    t = np.linspace(0, pattern.duration_s, 5001)
    alpha = pattern.acceleration(t)
    return (alpha.max() - alpha.min()) / (2.0 * np.abs(alpha).max())


@pytest.mark.parametrize('window', ['rectangular', 'hann'])
def test_sign_and_magnitude_of_eq6_on_known_motion(window):
    pattern = ExplorationPattern(0.4, 2.0, 0.5, window)
    units, rng = random_units(300, seed=6)
    record = np.stack([synthetic_record(pattern, *u, rng) for u in units], axis=1)
    result = lateral_weights(record, RATE_HZ, pattern.frequency_hz)
    n_clear, errors = 0, []
    for i, unit in enumerate(units):
        ideal, lowest, highest, clear = expected_bounds(pattern, *unit)
        w = result.weights[i]
        assert lowest - 1e-9 <= abs(w) <= highest + 1e-9, (i, w, lowest, highest)
        if clear:
            n_clear += 1
            assert np.sign(w) == np.sign(ideal), (i, w, ideal)
            errors.append(abs(w - ideal))
    assert n_clear > 100
    # on the clearly moved units, eq. 6 lands close to the ideal ratio on average
    assert np.mean(errors) < 0.06


def test_sign_convention_moving_along_minus_z_first_is_positive():
    pattern = ExplorationPattern()
    rng = np.random.default_rng(1)
    axis = np.array([0.0, 0.0, 1.0])
    r0 = np.array([0.5, 0.0, 0.0])           # axis x r0 = +y: positive velocity moves along +y
    facing_plus_y = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])   # unit z = world +y
    facing_minus_y = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # unit z = world -y
    record = np.stack([synthetic_record(pattern, axis, r0, rot, rng)
                       for rot in (facing_plus_y, facing_minus_y)], axis=1)
    w = lateral_weights(record, RATE_HZ, pattern.frequency_hz).weights
    # moving toward what its proximity sensor sees: negative; away from it: positive
    assert w[0] < -0.9 and w[1] > 0.9


def test_a_noisy_first_sample_does_not_decide_the_sign():
    """
    A weak minimum with a strong maximum: the record's mean lies above the rest level.

    A first sample two counts below rest must not reach half the minimum through the
    filter's start-up (odd padding extrapolated it there, in a system test under load).
    """
    t = np.arange(1500) / RATE_HZ
    z = (0.6 * np.exp(-((t - 0.6) / 0.04) ** 2) - 0.2 * np.exp(-((t - 0.75) / 0.04) ** 2)
         + 0.6 * np.exp(-((t - 1.0) / 0.04) ** 2))
    z[0] -= 2 * ACCEL_M_S2_PER_COUNT
    record = np.zeros((1500, 1, 3))
    record[:, 0, 2] = z - 5.04
    record[:, 0, 0] = 0.1 * np.sin(2 * math.pi * 2.0 * t)
    result = lateral_weights(record, RATE_HZ, 2.0)
    assert result.signs[0] == -1.0   # half the maximum (at 0.6 s) comes first


def test_a_joint_that_does_not_move_a_unit_gives_zero_with_a_noise_floor():
    rng = np.random.default_rng(2)
    still = np.stack([np.tile([0.0, 0.0, 9.81], (1500, 1))
                      + rng.normal(scale=NOISE_M_S2, size=(1500, 3))], axis=1)
    paper = lateral_weights(still, RATE_HZ, 2.0).weights
    gated = lateral_weights(still, RATE_HZ, 2.0, noise_floor_m_s2=1.0).weights
    assert 0.1 < abs(paper[0]) < 0.6     # eq. 6 alone: a ratio of noise to noise
    assert gated[0] == 0.0


@pytest.mark.parametrize('record, message', [
    (np.zeros((1500, 4)), 'samples x units x 3'),
    (np.zeros((5, 2, 3)), 'too short'),
    (np.full((1500, 2, 3), np.nan), 'NaN'),
])
def test_bad_records_are_refused(record, message):
    with pytest.raises(ValueError, match=message):
        lateral_weights(record, RATE_HZ, 2.0)


def test_filter_bandwidth_must_fit_the_sample_rate():
    with pytest.raises(ValueError, match='Nyquist'):
        lateral_weights(np.zeros((1500, 1, 3)), 100.0, 5.0)


def test_extraction_is_vectorized_over_all_units():
    """One call takes the record of every unit (1500 x 15 x 3) and gives one weight per unit."""
    record = np.random.default_rng(3).normal(size=(1500, 15, 3))
    result = lateral_weights(record, RATE_HZ, 2.0)
    assert result.weights.shape == (15,) and result.amplitudes.shape == (15, 3)
    assert math.isfinite(result.weights.sum())
