"""
A unit's Jacobian from an exploration record by least squares (beyond the paper, issue #10).

What a unit's accelerometer reads while the joints move is, in its own frame,

    a(t) = C q''(t) + sum_jk K_jk q'_j q'_k + G (q - q0) + a0 + noise

C q'' the tangential part (C: the unit's translational Jacobian, 3 x n_dof, m/rad), the
products of joint velocities the centripetal and Coriolis parts, G (q - q0) gravity as
it turns with the small displacement of the pattern, and a0 gravity at the pose. With
every joint's measured motion as a regressor (angular acceleration, the velocity
products, the displacement, a constant), least squares gives C free of the other terms,
and the small coupled motion of joints that were not excited stands apart from the one
that was. A coefficient that does not stand out of its own standard error (``t_min``
times it) is zero, and so is a joint's whole column (its three axes) where none of them
stands out of ``t_column`` times its error: a joint that does not move a unit gets no
weight. The lateral weight follows from C as ``core.compare.ideal_lateral`` defines it.

The joint motion is differentiated by a Savitzky-Golay filter, and the accelerations
are smoothed by the same filter (``Record.matched``): the filter that gives q'' from q,
taken apart as the second difference of q and a smoothing of it. Both sides of the
equation pass the one smoothing, so the linear relation holds through it. Smoothing the
accelerations with the filter's own zeroth derivative would not match: the second
derivative of a cubic fit over the window passes less of the pattern than the fit
itself, and every Jacobian would read high (``test/unit/test_regression.py``).

The skin frames carry no time stamps, and the explorer takes them as they arrive: on a
busy machine a record's frames lag its joint states by a few to over a hundred
milliseconds (different for every record: the skin bridge's backlog when the record
began), and a lag turns the tangential term into a residual as large as itself (a joint
whose column came out zero, or the wrong signs). The lag is found from the record
itself: the accelerations against the excited joint's motion (every joint's, for a
simultaneous record) shifted by -``EARLY_LAG_S`` to ``MAX_LAG_S``, the shift of least
residual (all units and axes together: they share the one stream), first in steps of
``LAG_STEP_S``, then to the millisecond; the regression then runs on the aligned record.

A record whose frames lagged more than that is not explained by its motion at any
shift: the fit leaves a large share of what the motion should explain, the frames'
variance beyond their noise at rest before the motion began (``unexplained``), where an
aligned record leaves nearly none. The explorer plays such a record again
(``core.exploration``).

Under the paper's rectangular window a joint's displacement and its acceleration are
proportional while the sine plays (q - q0 = A / w - q'' / w^2): gravity's turning is
told apart from C only at the window's edges. The Hann window breaks the proportion,
and the columns come out closer (``test/unit/test_regression.py``).
"""

from dataclasses import dataclass

import numpy as np
from scipy.signal import deconvolve, fftconvolve, savgol_coeffs, savgol_filter
from skin_reflex.core.compare import ideal_lateral

SMOOTHING_S = 0.051      # the filter's window: a tenth of the pattern's 2 Hz period
SIMULTANEOUS_SMOOTHING_S = 0.021   # simultaneous excitation: patterns up to 11 Hz
# every joint moves every unit's record there, also those that cannot move the unit: a
# strict test of the whole column keeps their crosstalk out, and within a column that
# stands out each coefficient needs only its own error. The column's test decides
# whether the joint moves the unit; a small axis of a joint that does (the part along
# the normal of a unit moved mostly sideways: the sign of its weight) stays, where a
# strict test of each coefficient zeroed it (bench/accuracy.py: doc/benchmarks.md)
SIMULTANEOUS_T_COLUMN = 15.0
SIMULTANEOUS_T_MIN = 1.5
# a coefficient below t_min standard errors is zero: at 3 no spurious weight passes, and
# a weak joint's cell is kept (bench/accuracy.py)
T_MIN = 3.0
STILL_RAD = 1e-4         # a joint that moved less than this in a record did not move
COUPLED_FRACTION = 0.1   # nor did one that moved less than this share of the most moved
MAX_LAG_S = 0.4          # the frames may lag the joint states by up to this
EARLY_LAG_S = 0.01       # or, should the clocks disagree a little, lead them by this
LAG_STEP_S = 0.004       # the coarse search's step, refined to one sample
# a record's variance this many times its noise's (both smoothed): motion felt
FELT = 6.0


@dataclass
class RegressionResult:
    """Per unit: the Jacobian (3 x n_dof), its standard errors, the lateral weights."""

    jacobian: np.ndarray     # (units, 3, dofs) m/rad, unit frames
    stderr: np.ndarray       # (units, 3, dofs)
    lateral: np.ndarray      # (units, dofs)
    lag_s: float = 0.0       # how far the frames lagged the joint states
    # the share of the frames' variance beyond their noise (at rest before the motion
    # began) that the fit leaves unexplained: 0 for a record its motion explains, NaN
    # where there is no rest to tell the noise or the motion is not felt above it
    unexplained: float = float('nan')


def regress_jacobians(t_s, positions, accel, t_min=T_MIN, smoothing_s=SMOOTHING_S,
                      max_lag_s=MAX_LAG_S):
    """
    Return the RegressionResult of a record of one joint excited (sequential excitation).

    ``t_s`` (T,), ``positions`` (T, dofs) rad and ``accel`` (T, units, 3) m/s^2 in the
    units' frames, sampled together at a steady rate (1 kHz); the accelerations may lag
    the positions by up to ``max_lag_s`` (0: taken as aligned).
    """
    record = Record(t_s, positions, accel, smoothing_s)
    q, qd, qdd, n_samples = record.q, record.qd, record.qdd, len(record.q)
    lag = 0
    if max_lag_s:
        joint = int(np.argmax(np.ptp(q, axis=0)))    # the excited one
        lag = record.find_lag(np.column_stack(
            [qdd[:, joint], record.matched(qd[:, joint] ** 2),
             record.matched(q[:, joint] - q[0, joint]), np.ones(n_samples)]), max_lag_s)
    # a joint that did not move has no column: its weight is zero, with no error to it;
    # nor has one that moved only a little, dragged along by the excited one: its motion
    # follows the excited joint's acceleration, and a column for it would only share out
    # what that joint did (its own effect is at most COUPLED_FRACTION of the excited one's)
    travel = np.ptp(q, axis=0)
    moved = np.flatnonzero(travel > max(STILL_RAD, COUPLED_FRACTION * travel.max()))
    pairs = [(j, k) for n, j in enumerate(moved) for k in moved[n:]]
    regressors = np.column_stack(
        [qdd[:, moved]] + [record.matched(qd[:, j] * qd[:, k]) for j, k in pairs]
        + [record.matched(q[:, moved] - q[0, moved]), np.ones(n_samples)])
    return record.fit(regressors, moved, lag, t_min)


def regress_simultaneous(t_s, positions, accel, t_min=SIMULTANEOUS_T_MIN,
                         t_column=SIMULTANEOUS_T_COLUMN,
                         smoothing_s=SIMULTANEOUS_SMOOTHING_S, max_lag_s=MAX_LAG_S):
    """
    Return the RegressionResult of a record of every joint excited at once.

    The patterns of ``pattern.simultaneous_patterns``: each joint at a frequency of its
    own, high enough that the tangential term is what the units feel, so the model is
    a(t) = C q''(t) + a0 over every joint that moved (no velocity products, no
    displacement: over a record of several sines both would be nearly collinear with
    the accelerations, 4500 times worse conditioned). A shorter filter than the
    sequential one: the patterns reach 11 Hz. Arguments as regress_jacobians'.
    """
    record = Record(t_s, positions, accel, smoothing_s)
    travel = np.ptp(record.q, axis=0)
    moved = np.flatnonzero(travel > STILL_RAD)
    regressors = np.column_stack([record.qdd[:, moved], np.ones(len(record.q))])
    lag = record.find_lag(regressors, max_lag_s) if max_lag_s else 0
    return record.fit(regressors, moved, lag, t_min, t_column)


class Record:
    """A record's joint motion and its accelerations, passed through one smoothing."""

    def __init__(self, t_s, positions, accel, smoothing_s):
        t_s = np.asarray(t_s, dtype=np.float64)
        self.q = np.asarray(positions, dtype=np.float64)
        a = np.asarray(accel, dtype=np.float64)
        n_samples, self.n_dofs = self.q.shape
        if a.shape[0] != n_samples or a.ndim != 3 or a.shape[2] != 3:
            raise ValueError(f'accel of shape {a.shape} for {n_samples} samples of '
                             f'{self.n_dofs} joints: (samples, units, 3) expected')
        self.n_units = a.shape[1]
        self.dt = float(np.median(np.diff(t_s)))
        self.window = max(5, int(round(smoothing_s / self.dt)) | 1)
        if self.window >= n_samples:
            raise ValueError(f'{n_samples} samples: too short a record for a '
                             f'{self.window}-sample filter')
        self.qd, self.qdd = self.smooth(self.q, 1), self.smooth(self.q, 2)
        # the second-derivative filter is this kernel after the second difference: it is
        # the smoothing that q'' passes (its edge samples are left out of the fit)
        kernel, remainder = deconvolve(
            savgol_coeffs(self.window, 3, deriv=2, delta=self.dt, use='conv') * self.dt ** 2,
            [1.0, -2.0, 1.0])
        if np.max(np.abs(remainder)) > 1e-9 * np.max(np.abs(kernel)):
            raise ValueError(f'a {self.window}-sample filter has no matched smoothing')
        self.kernel = kernel
        self.y = self.matched(a.reshape(n_samples, -1))

    def smooth(self, x, deriv=0):
        return savgol_filter(x, self.window, 3, deriv=deriv, delta=self.dt, axis=0)

    def matched(self, x):
        """Return x (samples first) smoothed as q'' is by ``smooth(q, 2)``."""
        x = np.asarray(x, dtype=np.float64)
        kernel = self.kernel.reshape((-1,) + (1,) * (x.ndim - 1))
        return fftconvolve(x, kernel, mode='same', axes=0)

    def find_lag(self, regressors, max_lag_s):
        """Return how many samples the frames lag the motion (``find_lag``)."""
        return find_lag(regressors, self.y, self.dt, max_lag_s, self.window)

    def fit(self, regressors, moved, lag, t_min, t_column=0.0):
        """
        Return the RegressionResult of the accelerations on the regressors.

        The frames are taken ``lag`` samples later; the first len(moved) columns are those
        joints' accelerations: their coefficients, where they stand out of t_min standard
        errors and one axis of their joint's column stands out of t_column, are the
        Jacobian.
        """
        (regressors,), y = aligned(lag, (regressors,), self.y)
        window = self.window
        # the first and last half window are the filter's guesses: left out
        keep = slice(window // 2, len(y) - window // 2)
        noise = self.rest_noise(y, keep.start, max(-lag, 0))
        x, y = regressors[keep], y[keep]
        # columns scaled to unit norm: a joint that barely moved does not spoil the others
        scale = np.linalg.norm(x, axis=0)
        scale[scale == 0.0] = 1.0
        beta, _, rank, _ = np.linalg.lstsq(x / scale, y, rcond=None)
        residual = y - (x / scale) @ beta
        unexplained = unexplained_share(residual, y, noise)
        dof = max(x.shape[0] - rank, 1)
        sigma2 = np.sum(residual ** 2, axis=0) / dof
        # samples of a smoothed signal are not independent: the error of a coefficient is
        # the one of the noise before the smoothing, which left sum(kernel^2) of its
        # variance (the kernel sums to one)
        sigma2 /= np.sum(self.kernel ** 2)
        covariance = np.linalg.pinv((x / scale).T @ (x / scale))
        stderr = np.sqrt(np.outer(np.diag(covariance), sigma2)) / scale[:, None]
        beta = beta / scale[:, None]
        c = np.zeros((self.n_dofs, self.n_units * 3))
        se = np.full((self.n_dofs, self.n_units * 3), np.inf)
        c[moved], se[moved] = beta[:len(moved)], stderr[:len(moved)]
        jacobian = c.T.reshape(self.n_units, 3, self.n_dofs)
        stderr = se.T.reshape(self.n_units, 3, self.n_dofs)
        # a joint that did not move has an infinite error: no column, whatever t
        size, moved_joint = np.abs(jacobian), np.isfinite(stderr)
        error = np.where(moved_joint, stderr, 0.0)
        column = (moved_joint & (size >= t_column * error)).any(axis=1, keepdims=True)
        jacobian = np.where(column & (size >= t_min * error), jacobian, 0.0)
        return RegressionResult(jacobian, stderr,
                                np.array([ideal_lateral(j) for j in jacobian]), lag * self.dt,
                                unexplained)

    def rest_noise(self, y, first, shift):
        """
        Return the variance of the aligned frames ``y`` before the motion began (noise).

        Sample i of ``y`` goes with sample i + ``shift`` of the motion; ``first`` is the
        first sample the fit keeps (the filter's edge left out); the rest ends half a
        filter window before the first joint moved. NaN without two windows of rest.
        """
        moving = np.flatnonzero(np.any(np.abs(self.q - self.q[0]) > STILL_RAD, axis=1))
        end = (moving[0] if len(moving) else len(self.q)) - shift - self.window // 2
        if end - first < 2 * self.window:
            return np.nan
        rest = y[first:end]
        return float(np.mean((rest - rest.mean(axis=0)) ** 2))


def unexplained_share(residual, y, noise):
    """
    Return the share of y's variance beyond ``noise`` (a variance) the residual leaves.

    NaN where the motion is not felt above the noise (a variance below FELT times it) or
    the noise is unknown (NaN): nothing to tell an aligned record from another by.
    """
    spread = float(np.mean((y - y.mean(axis=0)) ** 2))
    if not spread > FELT * noise:
        return float('nan')
    return float(np.clip((np.mean(residual ** 2) - noise) / (spread - noise), 0.0, 1.0))


def find_lag(x, y, dt, max_lag_s, window):
    """
    Return by how many samples the smoothed accelerations ``y`` lag the joint motion.

    ``x``: the regressors of the motion (samples x columns). The fit of every output on
    them for each shift from -EARLY_LAG_S to ``max_lag_s``: the shift of least residual,
    first in LAG_STEP_S steps, then to the sample.
    """
    n = len(y)
    max_lag, early = int(round(max_lag_s / dt)), int(round(EARLY_LAG_S / dt))
    step = max(1, int(round(LAG_STEP_S / dt)))
    margin = window // 2 + max(max_lag, early)
    if n <= 2 * margin + 4 * window:
        return 0      # too short a record to tell
    # the motion's rows stay, only the frames shift: one basis of the motion's columns
    # (what lstsq's rank cut keeps), and each shift's residual is what it leaves out
    # (a tenth of a least squares a shift)
    x = x / np.maximum(np.linalg.norm(x, axis=0), 1e-300)
    basis, values, _ = np.linalg.svd(x[margin:n - margin], full_matrices=False)
    basis = basis[:, values > values[0] * max(x.shape) * np.finfo(float).eps]

    def residual(lag):
        shifted = y[margin + lag:n - margin + lag]
        return float(np.sum(shifted * shifted) - np.sum((basis.T @ shifted) ** 2))

    coarse = min(range(-early, max_lag + 1, step), key=residual)
    return min(range(max(coarse - step + 1, -early), min(coarse + step, max_lag + 1)),
               key=residual)


def aligned(lag, motion, y):
    """Return the motion arrays and y cut so that sample i of both goes together."""
    if lag > 0:       # sample i + lag of the frames goes with sample i of the motion
        return [m[:-lag] for m in motion], y[lag:]
    if lag < 0:
        return [m[-lag:] for m in motion], y[:lag]
    return motion, y
