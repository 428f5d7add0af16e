"""
The exploration pattern of one DoF: eqs. 3-5 of the paper, cut by a window F(t).

omega(t) = A sin(2 pi f t) F(t) for 0 <= t <= T and zero outside. The paper uses a
rectangular F (eqs. 3-5 hold inside the window); for compliant robots it asks for a
smooth velocity, acceleration and jerk, which the Hann window gives
(F(t) = sin^2(pi t / T): acceleration starts and ends at zero, jerk is bounded).
The duration must hold a whole number of periods so that phi(T) = phi(0).
"""

from dataclasses import dataclass
import math

import numpy as np

WINDOWS = ('rectangular', 'hann')


class PatternError(ValueError):
    """A pattern that cannot be played: bad numbers or limits exceeded."""


@dataclass(frozen=True)
class ExplorationPattern:
    """A windowed sine of joint velocity, the same for every DoF."""

    amplitude_rad_s: float = 0.4
    frequency_hz: float = 2.0
    duration_s: float = 0.5
    window: str = 'rectangular'

    def __post_init__(self):
        for name in ('amplitude_rad_s', 'frequency_hz', 'duration_s'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise PatternError(f'{name} must be a positive number, got {value!r}')
        if self.window not in WINDOWS:
            raise PatternError(
                f'unknown window {self.window!r}, expected one of {", ".join(WINDOWS)}')
        periods = self.duration_s * self.frequency_hz
        if abs(periods - round(periods)) > 1e-6:
            raise PatternError(
                f'duration_s * frequency_hz = {periods:g} is not a whole number of periods: '
                'the joint would not return to its start position')

    @property
    def _omega0(self):
        return 2.0 * math.pi * self.frequency_hz

    def _inside(self, t):
        t = np.asarray(t, dtype=np.float64)
        return t, (t >= 0.0) & (t <= self.duration_s)

    def velocity(self, t):
        """Return omega(t) in rad/s (eq. 3 times the window), zero outside the pattern."""
        t, inside = self._inside(t)
        w = self.amplitude_rad_s * np.sin(self._omega0 * t)
        if self.window == 'hann':
            w = w * np.sin(math.pi * t / self.duration_s) ** 2
        return np.where(inside, w, 0.0)

    def acceleration(self, t):
        """Return alpha(t) = d omega / dt in rad/s^2 (eq. 4 for the rectangular window)."""
        t, inside = self._inside(t)
        a, w0 = self.amplitude_rad_s, self._omega0
        if self.window == 'rectangular':
            alpha = w0 * a * np.cos(w0 * t)
        else:
            wb = math.pi / self.duration_s
            window = np.sin(wb * t) ** 2
            d_window = wb * np.sin(2.0 * wb * t)
            alpha = a * (w0 * np.cos(w0 * t) * window + np.sin(w0 * t) * d_window)
        return np.where(inside, alpha, 0.0)

    def position(self, t):
        """Return phi(t) - phi(0) in rad (eq. 5 for the rectangular window)."""
        t = np.asarray(t, dtype=np.float64)
        tc = np.clip(t, 0.0, self.duration_s)
        a, w0 = self.amplitude_rad_s, self._omega0
        phi = a / w0 * (1.0 - np.cos(w0 * tc))
        if self.window == 'hann':
            # omega = A sin(w0 t) (1 - cos(wb t)) / 2 with wb = 2 pi / T, integrated in closed form
            wb = 2.0 * math.pi / self.duration_s
            cross = (1.0 - np.cos((w0 + wb) * tc)) / (w0 + wb)
            if abs(w0 - wb) > 1e-12:
                cross = cross + (1.0 - np.cos((w0 - wb) * tc)) / (w0 - wb)
            phi = 0.5 * (phi - 0.5 * a * cross)
        return phi

    def peak_velocity(self):
        """Return max |omega| in rad/s."""
        return float(np.max(np.abs(self.velocity(self._grid()))))

    def peak_acceleration(self):
        """Return max |alpha| in rad/s^2."""
        return float(np.max(np.abs(self.acceleration(self._grid()))))

    def peak_displacement(self):
        """Return max |phi - phi(0)| in rad: how far the joint leaves its pose."""
        return float(np.max(np.abs(self.position(self._grid()))))

    def _grid(self):
        return np.linspace(0.0, self.duration_s, 20001)

    def check_limits(self, max_velocity_rad_s, max_acceleration_rad_s2):
        """Return self, or raise PatternError naming the limit that A and f exceed."""
        v, acc = self.peak_velocity(), self.peak_acceleration()
        where = (f'(A={self.amplitude_rad_s:g} rad/s, f={self.frequency_hz:g} Hz, '
                 f'{self.window} window)')
        if v > max_velocity_rad_s:
            raise PatternError(f'pattern peak velocity {v:.3g} rad/s exceeds the limit '
                               f'{max_velocity_rad_s:g} rad/s {where}')
        if acc > max_acceleration_rad_s2:
            raise PatternError(f'pattern peak acceleration {acc:.3g} rad/s^2 exceeds the limit '
                               f'{max_acceleration_rad_s2:g} rad/s^2 {where}')
        return self

    def check_arm(self, limits, period_s=0.001):
        """
        Return self, or raise PatternError for an arm's joint whose limits it breaks.

        ``limits``: {joint: (max acceleration or None, max jerk or None)} of the arm's
        joint_limits.yaml. The pattern is sent a command every ``period_s``: its
        acceleration is the change of two commands over it, its jerk the change of that,
        the edges included (the arm is at rest before and after).
        """
        t = np.arange(-2, int(round(self.duration_s / period_s)) + 3) * period_s
        acceleration = np.diff(self.velocity(t)) / period_s
        peak_acceleration = float(np.max(np.abs(acceleration)))
        peak_jerk = float(np.max(np.abs(np.diff(acceleration)))) / period_s
        where = (f'A={self.amplitude_rad_s:g} rad/s, f={self.frequency_hz:g} Hz, '
                 f'{self.window} window')
        for joint, (max_acceleration, max_jerk) in limits.items():
            if max_acceleration is not None and peak_acceleration > max_acceleration:
                raise PatternError(
                    f'the pattern ({where}) asks {peak_acceleration:.3g} rad/s^2 of {joint}, '
                    f'beyond its acceleration limit {max_acceleration:g} (joint_limits_file): '
                    'a smaller amplitude_rad_s or frequency_hz')
            if max_jerk is not None and peak_jerk > max_jerk:
                raise PatternError(
                    f'the pattern ({where}) asks a jerk of {peak_jerk:.3g} rad/s^3 of {joint}'
                    f', beyond its jerk limit {max_jerk:g} (joint_limits_file): '
                    + ('window hann, whose edges are smooth, or ' if self.window != 'hann'
                       else '') + 'a smaller amplitude_rad_s or frequency_hz')
        return self


# simultaneous excitation (beyond the paper, issue #10): every joint at once
SIMULTANEOUS_S = 1.6          # the patterns' duration
SIMULTANEOUS_EDGE_S = 0.1     # recorded at rest before and after


def simultaneous_patterns(n_joints, amplitude_rad_s, max_acceleration_rad_s2,
                          duration_s=SIMULTANEOUS_S):
    """
    Return one Hann-windowed pattern a joint, all played at once: joint j at (2j + 6) / T.

    Whole numbers of periods 2 / T apart (3.75 to 11.25 Hz for 7 joints in 1.6 s), so
    that each comes back to the pose and, over the record, the joints' accelerations are
    uncorrelated but for neighbours in frequency (1/6: the Hann lobes touch). At these
    frequencies the tangential acceleration C q'' outweighs what gravity's turning and
    the centripetal terms add (their share of C goes as 1 / (2 pi f)^2: under 2 % at 3.75
    Hz), which lets the regression fit C alone. The amplitude is ``amplitude_rad_s``, or
    less where the acceleration limit (one for all, or one a joint) asks for it.
    """
    limits = np.broadcast_to(np.asarray(max_acceleration_rad_s2, dtype=float), (n_joints,))
    patterns = []
    for j in range(n_joints):
        frequency = (2 * j + 6) / duration_s
        unit = ExplorationPattern(1.0, frequency, duration_s, 'hann')
        amplitude = min(amplitude_rad_s, 0.98 * float(limits[j]) / unit.peak_acceleration())
        patterns.append(ExplorationPattern(amplitude, frequency, duration_s, 'hann'))
    return patterns
