"""Eqs. 7 and 8 on small hand-worked examples; activate, inhibit, invert; clamping."""

import numpy as np
import pytest

from skin_reflex.core.reaction import (ChillDetector, clamp_velocities, ImpactDetector,
                                       map_to_joint_velocities, proximity_reaction, psi_for,
                                       superpose_unit_reactions)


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
