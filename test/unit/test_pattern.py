"""The exploration pattern, eqs. 3-5, with the rectangular and the Hann window."""

import math

import numpy as np
import pytest

from skin_reflex.core.pattern import ExplorationPattern, PatternError, simultaneous_patterns

PAPER = {'amplitude_rad_s': 0.4, 'frequency_hz': 2.0, 'duration_s': 0.5}


def test_rectangular_window_is_the_papers_equations():
    p = ExplorationPattern(**PAPER)
    t = np.linspace(0.0, 0.5, 501)
    x = 2 * math.pi * 2.0 * t
    assert np.allclose(p.velocity(t), 0.4 * np.sin(x))                        # eq. 3
    assert np.allclose(p.acceleration(t), 2 * math.pi * 2.0 * 0.4 * np.cos(x))  # eq. 4
    assert np.allclose(p.position(t), 0.4 / (2 * math.pi * 2.0) * (1 - np.cos(x)))  # eq. 5
    assert p.peak_acceleration() == pytest.approx(2 * math.pi * 2.0 * 0.4, rel=1e-6)


@pytest.mark.parametrize('window', ['rectangular', 'hann'])
def test_position_is_the_integral_of_velocity_and_returns_to_start(window):
    p = ExplorationPattern(**PAPER, window=window)
    t = np.linspace(-0.1, 0.6, 70001)
    v = p.velocity(t)
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    assert np.allclose(p.position(t), integral, atol=1e-7)
    assert abs(p.position(0.5)) < 1e-12
    assert p.velocity(0.7) == 0.0 and p.velocity(-0.1) == 0.0


@pytest.mark.parametrize('window', ['rectangular', 'hann'])
def test_acceleration_is_the_derivative_of_velocity(window):
    p = ExplorationPattern(**PAPER, window=window)
    t = np.linspace(0.001, 0.499, 4981)
    h = 1e-6
    numeric = (p.velocity(t + h) - p.velocity(t - h)) / (2 * h)
    assert np.allclose(p.acceleration(t), numeric, atol=1e-5)


def test_hann_window_keeps_acceleration_and_jerk_bounded():
    smooth = ExplorationPattern(**PAPER, window='hann')
    rect = ExplorationPattern(**PAPER)
    # acceleration starts and ends at zero: no step at the window's edges
    assert abs(smooth.acceleration(0.0)) < 1e-12 and abs(smooth.acceleration(0.5)) < 1e-9
    assert abs(rect.acceleration(0.0)) == pytest.approx(2 * math.pi * 2.0 * 0.4)
    t = np.linspace(-0.05, 0.55, 60001)
    jerk_smooth = np.max(np.abs(np.diff(smooth.acceleration(t)) / np.diff(t)))
    jerk_rect = np.max(np.abs(np.diff(rect.acceleration(t)) / np.diff(t)))
    # the smooth window's jerk stays near its analytic bound, the rectangular one blows up
    # with the sampling step (a step of 5 rad/s^2 over 10 us)
    assert jerk_smooth < 3 * (2 * math.pi * 2.0) ** 2 * 0.4
    assert jerk_rect > 100 * jerk_smooth


def test_limits_are_checked_with_a_clear_error():
    p = ExplorationPattern(**PAPER)
    assert p.check_limits(max_velocity_rad_s=1.0, max_acceleration_rad_s2=10.0) is p
    with pytest.raises(PatternError, match='peak velocity 0.4 rad/s exceeds the limit 0.3'):
        p.check_limits(max_velocity_rad_s=0.3, max_acceleration_rad_s2=10.0)
    with pytest.raises(PatternError, match='peak acceleration 5.03 rad/s\\^2 exceeds the limit 4'):
        p.check_limits(max_velocity_rad_s=1.0, max_acceleration_rad_s2=4.0)


@pytest.mark.parametrize('kwargs, message', [
    ({'duration_s': 0.4}, 'not a whole number of periods'),
    ({'amplitude_rad_s': -0.1}, 'amplitude_rad_s must be a positive number'),
    ({'frequency_hz': float('nan')}, 'frequency_hz must be a positive number'),
    ({'window': 'triangle'}, "unknown window 'triangle'"),
])
def test_bad_patterns_are_refused(kwargs, message):
    with pytest.raises(PatternError, match=message):
        ExplorationPattern(**{**PAPER, **kwargs})


def test_simultaneous_patterns_are_apart_in_frequency_and_each_returns_to_the_pose():
    patterns = simultaneous_patterns(7, 0.4, 10.0)
    frequencies = [p.frequency_hz for p in patterns]
    # whole periods in 1.6 s, 2 / T apart: the Hann lobes of two joints do not overlap
    assert frequencies == pytest.approx([3.75 + 1.25 * j for j in range(7)])
    for p in patterns:
        assert p.window == 'hann' and p.duration_s == 1.6
        assert p.peak_acceleration() <= 10.0 and p.amplitude_rad_s <= 0.4
        assert abs(float(p.position(p.duration_s))) < 1e-9
    t = np.arange(0.0, 1.6, 0.001)
    # over the record two joints' accelerations are uncorrelated, but for neighbours in
    # frequency (the Hann lobes touch: 1/6)
    correlation = np.abs(np.corrcoef([p.acceleration(t) for p in patterns]))
    neighbours = np.abs(np.subtract.outer(range(7), range(7))) == 1
    assert np.all(correlation[neighbours] < 0.2)
    assert np.all(correlation[~neighbours & ~np.eye(7, dtype=bool)] < 0.01)


def test_a_pattern_beyond_an_arms_jerk_or_acceleration_limit_says_what_to_change():
    rectangular = ExplorationPattern(0.4, 2.0, 0.5, 'rectangular')
    # its edges: the acceleration jumps from 0 to 2 pi f A within one command
    with pytest.raises(PatternError, match=r'jerk of 5\.0\de\+03 rad/s\^3 of j1.*window hann'):
        rectangular.check_arm({'j1': (10.0, 1000.0)})
    with pytest.raises(PatternError, match=r'asks 5\.0\d rad/s\^2 of j2, beyond its '
                                           r'acceleration limit 4'):
        rectangular.check_arm({'j2': (4.0, None)})
    assert rectangular.check_arm({'j1': (10.0, None)}) is rectangular
    # the hann window's edges are smooth: the same jerk limit holds
    assert ExplorationPattern(0.4, 2.0, 0.5, 'hann').check_arm({'j1': (10.0, 1000.0)})
