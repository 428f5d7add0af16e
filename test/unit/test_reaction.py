"""Eqs. 7 and 8 on small hand-worked examples; activate, inhibit, invert; clamping."""

import numpy as np
import pytest

from skin_reflex.core.reaction import (CHILL_MAX_S, ChillDetector, clamp_velocities,
                                       IMPACT_MAX_S, ImpactDetector, map_to_joint_velocities,
                                       normal_velocities, proximity_reaction, psi_for,
                                       superpose_unit_reactions)
from skin_reflex.sim.skin import unit_temperatures

pytestmark = pytest.mark.sim


def test_proximity_reaction_switch_and_proportional():
    ticks = [0.0, 350.0, 351.0, 1000.0, np.nan]
    assert proximity_reaction(ticks).tolist() == [0.0, 0.0, 1.0, 1.0, 0.0]
    prop = proximity_reaction(ticks, mode='proportional')
    assert prop[:4] == pytest.approx([0.0, 0.0, 1 / 650, 1.0]) and prop[4] == 0.0
    with pytest.raises(ValueError, match='unknown proximity mode'):
        proximity_reaction(ticks, mode='fuzzy')


def test_eq7_superposes_modalities_per_unit():
    # two units, modalities (proximity, temperature)
    psi = [[0.4, 0.2], [-0.4, 0.0]]
    rho = [[1.0, 1.0], [1.0, 1.0]]
    assert superpose_unit_reactions(psi, rho) == pytest.approx([0.6, -0.4])
    with pytest.raises(ValueError, match='same shape'):
        superpose_unit_reactions([[0.4]], rho)


def test_eq8_maps_and_sums_unit_reactions_into_joint_velocities():
    # unit 1 weights (0.5, -0.25, 0), unit 2 weights (0.5, 0.25, 1.0)
    lateral = [[0.5, -0.25, 0.0], [0.5, 0.25, 1.0]]
    assert map_to_joint_velocities(lateral, [0.4, 0.0]) == pytest.approx([0.2, -0.1, 0.0])
    # both units touched: joint 1 adds up, joint 2 cancels
    assert map_to_joint_velocities(lateral, [0.4, 0.4]) == pytest.approx([0.4, 0.0, 0.4])
    with pytest.raises(ValueError, match='does not fit 3 unit reactions'):
        map_to_joint_velocities(lateral, [0.4, 0.4, 0.4])


def test_paper_example_one_touched_unit_gives_psi_times_its_weights():
    lateral = np.array([[0.1, 0.7, -0.2], [0.0, 0.0, 0.0]])
    rho = np.array([[proximity_reaction([400.0])[0]], [proximity_reaction([20.0])[0]]])
    unit = superpose_unit_reactions([[0.4], [0.4]], rho)
    assert map_to_joint_velocities(lateral, unit) == pytest.approx([0.04, 0.28, -0.08])


def test_activate_inhibit_invert_keep_the_strength():
    magnitude = np.array([0.4, 0.2])
    assert psi_for('activate', -magnitude).tolist() == [0.4, 0.2]
    assert psi_for('inhibit', magnitude).tolist() == [0.0, 0.0]
    assert psi_for('invert', magnitude).tolist() == [-0.4, -0.2]
    lateral = [[1.0], [1.0]]
    rho = [[1.0], [1.0]]
    for action, expected in (('activate', 0.6), ('inhibit', 0.0), ('invert', -0.6)):
        unit = superpose_unit_reactions(psi_for(action, magnitude)[:, None], rho)
        assert map_to_joint_velocities(lateral, unit) == pytest.approx([expected])
    with pytest.raises(ValueError, match='unknown psi action'):
        psi_for('boost', magnitude)


def test_clamping_scales_the_whole_command_into_the_limits_and_nan_to_zero():
    omega = [2.0, -3.0, 0.1, np.nan]
    # joint 1 is the farthest over (3 / 1.5): everything is halved, the direction kept
    assert clamp_velocities(omega, [1.0, 1.5, 1.0, 1.0]).tolist() == [1.0, -1.5, 0.05, 0.0]
    assert clamp_velocities([0.2, -0.3], 0.5).tolist() == [0.2, -0.3]
    assert clamp_velocities([0.0, 0.0], 0.0).tolist() == [0.0, 0.0]


def test_chill_detector_reacts_to_a_drop_below_baseline():
    chill = ChillDetector(2, drop_threshold_k=1.0)
    assert chill.update([25.0, 25.0], 0.1).tolist() == [0.0, 0.0]
    assert chill.update([23.5, 25.2], 0.1).tolist() == [1.0, 0.0]
    assert chill.update([23.5, np.nan], 0.1).tolist() == [1.0, 0.0]


def test_impact_detector_holds_a_reaction_after_a_jump():
    impact = ImpactDetector(2, threshold_m_s2=5.0, hold_s=0.01)
    still = np.array([[0.0, 0.0, 9.8], [0.0, 0.0, 9.8]])
    assert impact.update(still, 0.001).tolist() == [0.0, 0.0]
    hit = still.copy()
    hit[1, 2] += 10.0
    assert impact.update(hit, 0.001).tolist() == [0.0, 1.0]
    assert impact.update(hit, 0.005).tolist() == [0.0, 1.0]
    assert impact.update(hit, 0.006).tolist() == [0.0, 0.0]


def hands_on_one_unit(hands, total_s, dt_s=0.1, seed=0):
    """
    Return (times, temperatures, rho, ended) of one unit under hands, at the bridge's 10 Hz.

    ``hands``: (from_s, to_s, deg C); the sim's thermal model (25 deg C air) and noise.
    """
    rng = np.random.default_rng(seed)
    chill, temperature = ChillDetector(1), np.array([25.0])
    rows = []
    for k in range(int(round(total_s / dt_s))):
        t = k * dt_s
        hand = np.array([next((c for a, b, c in hands if a <= t < b), np.nan)])
        temperature = unit_temperatures(temperature, 25.0, hand, dt_s)
        rho = chill.update(temperature + 0.02 * rng.standard_normal(1), dt_s)
        rows.append((t, temperature[0], rho[0], chill.ended[0]))
    return [np.array(column) for column in zip(*rows)]


@pytest.mark.parametrize('seconds', [10.0, 60.0])
def test_a_unit_cooling_back_after_a_warm_hand_is_not_chilled(seconds):
    # the hand warms the unit to 31 deg C; after it left the unit cools back to the air
    t, temperature, rho, _ = hands_on_one_unit([(1.0, 1.0 + seconds, 31.0)], seconds + 60.0)
    assert temperature.max() > 30.0 and temperature[-1] < 25.1
    assert not rho.any(), f'chilled from {t[rho > 0][0]:.1f} s on'


def test_a_cold_hand_chills_at_full_strength_for_as_long_as_it_lasts():
    t, temperature, rho, ended = hands_on_one_unit([(1.0, 3.0, 15.0)], 30.0)
    below = t[temperature < 24.0]
    on = t[rho > 0]
    assert set(rho) == {0.0, 1.0}
    # from the first frame a degree below until the hand has gone (and the unit warms)
    assert on[0] == pytest.approx(below[0], abs=0.11)
    assert on[-1] >= 2.9 and on[-1] <= 3.3
    assert np.all(rho[(t >= on[0]) & (t < 3.0)] == 1.0)
    assert not ended.any()


def test_a_cold_that_rests_ends_at_the_bound_and_the_unit_chills_again_once_back():
    # a cold object for 60 s, then the air again, then a cold hand
    t, temperature, rho, ended = hands_on_one_unit([(1.0, 61.0, 15.0), (90.0, 92.0, 15.0)],
                                                   100.0)
    on = t[rho > 0]
    first = on[on < 61.0]
    # the unit rests at 15 deg C within a few seconds: CHILL_MAX_S later its reaction ends,
    # said once, and the cold level is its normal until it is back at the air's
    assert first[-1] < 1.0 + 10.0 + CHILL_MAX_S
    assert np.count_nonzero(ended) == 1 and t[ended][0] == pytest.approx(first[-1] + 0.1)
    assert not rho[(t > first[-1]) & (t < 90.0)].any()
    second = on[on >= 90.0]
    assert second.size and second[0] < 90.5 and np.all(rho[(t >= second[0]) & (t < 92.0)])


def test_the_normal_follows_the_air_but_not_a_hand():
    chill = ChillDetector(1, baseline_time_constant_s=30.0)
    chill.update([25.0], 0.1)
    for _ in range(600):        # a minute of a warm hand: the normal stays
        chill.update([31.0], 0.1)
    assert chill.baseline_c[0] == 25.0
    for k in range(3000):       # the air warming slowly by 2 K in 5 minutes: followed
        assert chill.update([25.0 + 2.0 * k / 3000], 0.1)[0] == 0.0
    # (a first-order follower lags by the rate times its time constant: 0.2 K)
    assert chill.baseline_c[0] == pytest.approx(27.0 - 2.0 / 300.0 * 30.0, abs=0.02)


def test_a_vibration_that_lasts_ends_at_the_bound_until_the_unit_is_quiet():
    impact = ImpactDetector(2, threshold_m_s2=5.0, hold_s=0.01, max_s=0.5)
    still = np.array([[0.0, 0.0, 9.8], [0.0, 0.0, 9.8]])
    rho, ended = [], []
    for k in range(1000):        # unit 1 shaken for 1 s, a jump every sample
        frame = still.copy()
        frame[1, 2] += 10.0 * (k % 2)
        rho.append(impact.update(frame, 0.001)[1])
        ended.append(impact.ended[1])
    rho, ended = np.array(rho), np.array(ended)
    assert np.all(rho[1:500] == 1.0) and not rho[501:].any()
    assert np.count_nonzero(ended) == 1
    for _ in range(20):          # quiet for more than hold_s
        impact.update(still, 0.001)
    hit = still.copy()
    hit[1, 2] += 10.0
    assert impact.update(hit, 0.001).tolist() == [0.0, 1.0]
    assert IMPACT_MAX_S >= 1.0


def test_normal_velocities_of_several_units_are_their_least_squares_compromise():
    rng = np.random.default_rng(3)
    jacobians, rho = rng.uniform(-1.0, 1.0, (4, 3, 7)), np.array([0.4, -0.4, 0.2, 1.0])
    target = np.zeros((4, 3))
    target[:, 2] = -0.1 * rho
    best = np.linalg.lstsq(jacobians.reshape(12, 7), target.reshape(-1), rcond=None)[0]
    alone = max(np.linalg.norm(normal_velocities(c, r)) for c, r in zip(jacobians, rho))
    omega = normal_velocities(jacobians, rho)
    # the least squares, no faster than the fastest unit alone would be moved
    np.testing.assert_allclose(omega, best * min(1.0, alone / np.linalg.norm(best)),
                               atol=1e-7)
