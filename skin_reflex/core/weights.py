"""
Lateral weights from accelerometer records: eq. 6 of the paper (section II-B.2).

For one DoF pattern, the record of every sensor unit (samples x units x 3, m/s^2 in
the unit's own frame) becomes one signed lateral weight per unit:

1. subtract each axis' mean (sensor offsets, the nearly constant rotated gravity);
2. low-pass with a bandwidth B larger than 10 f. The filter is a 2nd-order Butterworth
   run forwards and backwards (scipy ``sosfiltfilt``, the record padded with its mirror
   image): the Butterworth passband is maximally flat, so the pattern's amplitudes are
   not bent, the low order suits the short 1.5 s record as the paper asks, and running
   it both ways removes the phase lag that would otherwise shift where half the minimum
   and half the maximum fall;
3. amplitude per axis: maximum minus minimum;
4. sign from the z axis: +1 when half the minimum comes first (the unit first moves
   along its own -z, away from what its proximity sensor sees, out of phase with the
   excitation), -1 when half the maximum comes first;
5. w = s Az / (Ax + Ay + Az).

A joint that does not move a unit at all still gives eq. 6 a ratio of noise to noise,
about 1/3 with a random sign. ``noise_floor_m_s2`` (zero here, as in the paper) sets
the weight to zero when Ax + Ay + Az stays below it; the explorer sets it from the
accelerometer's noise.
"""

from dataclasses import dataclass

import numpy as np
from scipy import signal

DEFAULT_BANDWIDTH_FACTOR = 12.5  # B = 12.5 f = 25 Hz for the paper's f = 2 Hz


@dataclass
class LateralWeightResult:
    """What eq. 6 gives for one DoF: weights and the figures they came from."""

    weights: np.ndarray      # (units,) signed lateral weights
    amplitudes: np.ndarray   # (units, 3) max - min per axis of the filtered record
    signs: np.ndarray        # (units,) s in eq. 6
    filtered: np.ndarray     # (samples, units, 3) mean-free, low-passed record


def lowpass(record, sample_rate_hz, bandwidth_hz, order=2):
    """Return the record low-passed along its first axis, without phase lag."""
    if not 0.0 < bandwidth_hz < sample_rate_hz / 2.0:
        raise ValueError(f'bandwidth {bandwidth_hz:g} Hz must lie between 0 and the Nyquist '
                         f'frequency {sample_rate_hz / 2.0:g} Hz')
    sos = signal.butter(order, bandwidth_hz, fs=sample_rate_hz, output='sos')
    # the record starts and ends at rest: padded with its mirror image ('even'), the
    # filter starts on more rest; the default point reflection ('odd') extrapolates a
    # noisy first sample and can take it past half the minimum, flipping eq. 6's sign
    return signal.sosfiltfilt(sos, record, axis=0, padtype='even')


def _first_index(mask):
    """Return the index of the first True along axis 0, or the length where there is none."""
    found = mask.any(axis=0)
    return np.where(found, mask.argmax(axis=0), mask.shape[0])


def lateral_weights(record, sample_rate_hz, pattern_frequency_hz,
                    bandwidth_factor=DEFAULT_BANDWIDTH_FACTOR, noise_floor_m_s2=0.0):
    """Return the eq. 6 lateral weights of every unit for one DoF pattern."""
    record = np.asarray(record, dtype=np.float64)
    if record.ndim != 3 or record.shape[2] != 3:
        raise ValueError(f'record must be samples x units x 3, got shape {record.shape}')
    if record.shape[0] < 16:
        raise ValueError(f'record of {record.shape[0]} samples is too short to filter')
    if not np.all(np.isfinite(record)):
        raise ValueError('record contains NaN or infinite values')
    bandwidth_hz = bandwidth_factor * pattern_frequency_hz
    centred = record - record.mean(axis=0)
    filtered = lowpass(centred, sample_rate_hz, bandwidth_hz)
    amplitudes = filtered.max(axis=0) - filtered.min(axis=0)
    z = filtered[:, :, 2]
    n_half_min = _first_index(z <= 0.5 * z.min(axis=0))
    n_half_max = _first_index(z >= 0.5 * z.max(axis=0))
    signs = np.where(n_half_max > n_half_min, 1.0, -1.0)
    total = amplitudes.sum(axis=1)
    moved = total > max(noise_floor_m_s2, 0.0)
    safe_total = np.where(moved, total, 1.0)
    weights = np.where(moved, signs * amplitudes[:, 2] / safe_total, 0.0)
    return LateralWeightResult(weights=weights, amplitudes=amplitudes, signs=signs,
                               filtered=filtered)
