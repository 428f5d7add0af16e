"""
Per-unit reactions, psi gains and their mapping into joint velocities (II-C, eqs. 7-8).

Every sensor unit runs the same small controller per modality m, giving a reaction
rho_im in [0, 1]. A gain psi_im per unit and modality activates (psi > 0), inhibits
(psi = 0) or inverts (psi < 0) it. Eq. 7 superposes a unit's modalities, eq. 8 maps
every unit through its row of the selected tile and sums:

    rho_i = sum_m psi_im rho_im                 (7)
    omega = sum_i w_i rho_i                     (8)

and the result is clamped to the joint velocity limits.
"""

import numpy as np
from skin_reflex.core import bounded_command

PROXIMITY_THRESHOLD_TICKS = 350.0
PROXIMITY_FULL_SCALE_TICKS = 1000.0
DEFAULT_PSI = 0.4
PROXIMITY_MODES = ('switch', 'proportional')


def proximity_reaction(ticks, threshold_ticks=PROXIMITY_THRESHOLD_TICKS, mode='switch',
                       full_scale_ticks=PROXIMITY_FULL_SCALE_TICKS):
    """
    Return rho per unit from raw proximity ticks; NaN (no data) gives 0.

    ``switch``: 1 above the threshold (the paper's); ``proportional``: rises linearly
    from 0 at the threshold to 1 at ``full_scale_ticks``.
    """
    ticks = np.asarray(ticks, dtype=np.float64)
    if mode == 'switch':
        return (ticks > threshold_ticks).astype(np.float64)   # NaN > x is False
    if mode == 'proportional':
        span = max(full_scale_ticks - threshold_ticks, 1e-9)
        rho = np.clip((ticks - threshold_ticks) / span, 0.0, 1.0)
        return np.where(np.isnan(rho), 0.0, rho)
    raise ValueError(f'unknown proximity mode {mode!r}, expected one of {PROXIMITY_MODES}')


# a reaction inferred from a change (chill, impact) ends this long after its onset while
# the reading no longer changes: a lasting state is not an event, and nothing that a
# unit reads may hold the arm in motion for good
CHILL_MAX_S = 3.0
IMPACT_MAX_S = 2.0
# below a chill's margin, a fall or a rise of this share of the margin is a change
CHILL_CHANGE_SHARE = 0.25


class ChillDetector:
    """
    Temperature reaction: 1 while a unit grows colder than its own normal by a margin.

    A unit's normal (``baseline_c``) follows its reading slowly (``baseline_time_constant_s``)
    only while the reading is within the margin of it: a warm hand does not raise it, so a
    unit that cools back to where it was is not chilled. Below the margin the unit is
    chilled while its reading falls or rests; a rise of ``CHILL_CHANGE_SHARE`` of the
    margin (what chilled it has gone: the unit warms back) ends the reaction, a new fall
    of as much begins it again. A reading that has rested (within that share) for
    ``max_s`` becomes the unit's normal: what it rests at is what it can return to, so the
    normal never stays above it; a chill that ends so is listed in ``ended``. A unit that
    later comes back within the margin of the normal it had before has that one again
    (whatever cold it rested at has gone).
    """

    def __init__(self, n_units, drop_threshold_k=1.0, baseline_time_constant_s=30.0,
                 max_s=CHILL_MAX_S):
        self.drop_threshold_k = drop_threshold_k
        self.baseline_time_constant_s = baseline_time_constant_s
        self.max_s = max_s
        self.baseline_c = np.full(n_units, np.nan)
        # below the margin: the reading a change is measured from (NaN: not below), how
        # long the reading has rested there, and whether the unit is chilled (else warming)
        self.reference_c = np.full(n_units, np.nan)
        self.steady_s = np.zeros(n_units)
        self.chilled = np.zeros(n_units, dtype=bool)
        self.ended = np.zeros(n_units, dtype=bool)
        self.restore_c = np.full(n_units, np.nan)   # the normal before a unit settled cold

    def update(self, temperature_c, dt_s):
        """Return rho per unit for a new temperature frame (deg C) after dt_s seconds."""
        temperature_c = np.asarray(temperature_c, dtype=np.float64)
        dt_s = max(dt_s, 0.0)
        valid = np.isfinite(temperature_c)
        fresh = valid & ~np.isfinite(self.baseline_c)
        self.baseline_c[fresh] = temperature_c[fresh]
        margin, change = self.drop_threshold_k, CHILL_CHANGE_SHARE * self.drop_threshold_k
        # below the margin; a unit already below leaves only a change above it, so that
        # a reading that hovers at the margin does not begin a chill on every crossing
        below = np.zeros(temperature_c.shape, dtype=bool)
        inside = np.isfinite(self.reference_c)
        below[valid] = (self.baseline_c[valid] - temperature_c[valid]
                        > np.where(inside[valid], margin - change, margin))
        began = below & ~inside
        self.reference_c[began] = temperature_c[began]
        self.chilled[began] = True
        fell = below & (temperature_c < self.reference_c - change)
        rose = below & (temperature_c > self.reference_c + change)
        self.chilled[fell] = True
        self.chilled[rose] = False
        moved = fell | rose | began
        self.reference_c[moved] = temperature_c[moved]
        self.steady_s[moved] = 0.0
        rested = below & ~moved
        self.steady_s[rested] += dt_s
        settled = rested & (self.steady_s >= self.max_s)
        self.ended = settled & self.chilled
        if settled.any():
            keep = settled & ~np.isfinite(self.restore_c)
            self.restore_c[keep] = self.baseline_c[keep]
            self.baseline_c[settled] = temperature_c[settled]
            below &= ~settled
        # back at the normal it had before it settled cold: that normal again
        back = valid & (np.abs(temperature_c - self.restore_c) <= margin)
        if back.any():
            self.baseline_c[back] = self.restore_c[back]
            self.restore_c[back] = np.nan
        self.reference_c[~below] = np.nan
        self.steady_s[~below] = 0.0
        self.chilled &= below
        # the normal follows slowly, and only a reading within the margin of it
        gain = min(dt_s / self.baseline_time_constant_s, 1.0)
        follow = valid & (np.abs(temperature_c - self.baseline_c) <= margin)
        self.baseline_c[follow] += gain * (temperature_c[follow] - self.baseline_c[follow])
        return self.chilled.astype(np.float64)


_ONES_3 = np.ones(3)


class ImpactDetector:
    """
    Vibration reaction: 1 for ``hold_s`` after a jump in a unit's acceleration.

    A reaction held on for ``max_s`` without a pause (a vibration that lasts: a tool, the
    arm's own motion) is no impact: it ends, and the unit reacts again only after it has
    been quiet for ``hold_s``. ``update`` then lists the units whose reaction ended so
    (``ended``).
    """

    def __init__(self, n_units, threshold_m_s2=40.0, hold_s=0.2, max_s=IMPACT_MAX_S):
        self.threshold_m_s2 = threshold_m_s2
        self.hold_s = hold_s
        self.max_s = max_s
        self.previous = np.full((n_units, 3), np.nan)
        self.remaining_s = np.zeros(n_units)
        self.active_s = np.zeros(n_units)     # how long each reaction has lasted
        self.muted = np.zeros(n_units, dtype=bool)   # ended at max_s, until quiet
        self.ended = np.zeros(n_units, dtype=bool)
        self.quiet = np.zeros(n_units)
        self.quiet.setflags(write=False)

    def update(self, accel_m_s2, dt_s):
        """Return rho per unit for a new accelerometer frame (units x 3) after dt_s."""
        accel = np.asarray(accel_m_s2, dtype=np.float64)
        # a first difference is the simplest high-pass: smooth arm motion changes the
        # reading little from one 1 ms sample to the next, an impact a lot. Squared
        # lengths and ufuncs (a tenth of np.linalg.norm and np.nan_to_num on a frame):
        # a NaN (a dead unit, the first frame) compares false, as no jump
        step = accel - self.previous
        self.previous = accel
        hit = (step * step) @ _ONES_3 > self.threshold_m_s2 ** 2
        if not (np.count_nonzero(hit) or np.count_nonzero(self.remaining_s)):
            if self.ended.any():
                self.ended = np.zeros_like(self.ended)
            return self.quiet       # no impact, none held: the usual frame, five operations
        remaining = np.maximum(self.remaining_s - dt_s, 0.0)
        remaining[hit] = self.hold_s
        self.remaining_s = remaining
        held = remaining > 0.0
        # a muted unit is heard again once quiet for hold_s (its hold ran out)
        self.muted &= held
        self.active_s = np.where(held, self.active_s + dt_s, 0.0)
        self.ended = held & ~self.muted & (self.active_s >= self.max_s)
        self.muted |= self.ended
        return (held & ~self.muted).astype(np.float64)


def superpose_unit_reactions(psi, rho):
    """Return rho_i = sum_m psi_im rho_im per unit (eq. 7); both are units x modalities."""
    psi = np.asarray(psi, dtype=np.float64)
    rho = np.asarray(rho, dtype=np.float64)
    if psi.shape != rho.shape:
        raise ValueError(f'psi {psi.shape} and rho {rho.shape} must have the same shape')
    # a self-comparison finds NaN; ufuncs and np.count_nonzero, cheaper than .all() on
    # every frame
    if np.count_nonzero(rho != rho):
        rho = np.where(rho == rho, rho, 0.0)
    # a product with ones: a sum along the short axis (or an einsum) costs several times
    # more on a large skin
    return (psi * rho) @ np.ones(rho.shape[1])


def map_to_joint_velocities(lateral, unit_reaction):
    """Return omega = sum_i w_i rho_i (eq. 8); lateral is units x dofs, rho_i per unit."""
    lateral = np.asarray(lateral, dtype=np.float64)
    unit_reaction = np.asarray(unit_reaction, dtype=np.float64)
    if lateral.ndim != 2 or lateral.shape[0] != unit_reaction.shape[0]:
        raise ValueError(f'lateral {lateral.shape} does not fit {unit_reaction.shape[0]} '
                         'unit reactions')
    return lateral.T @ unit_reaction


def clamp_velocities(omega, limits_rad_s):
    """
    Return omega within +-limits (per joint, or one for all); NaN becomes 0.

    The whole vector is scaled down until every joint is within its limit, so the
    command keeps its direction: clipping each joint alone would turn the motion of the
    touched unit sideways.
    """
    omega = np.asarray(omega, dtype=np.float64)
    if np.count_nonzero(omega != omega):              # NaN != NaN
        omega = np.where(omega == omega, omega, 0.0)
    # ufuncs and array methods: np.max and np.where cost several times more on 7 values,
    # and this runs on every frame
    ratio = np.abs(omega) / np.maximum(np.abs(limits_rad_s), 1e-300)
    over = ratio.max() if ratio.size else 0.0
    return omega / over if over > 1.0 else omega


def normal_velocities(jacobian, unit_reaction):
    """
    Return the joint velocities that move units straight along their normals (normal_dls).

    ``jacobian`` is one unit's (3 x n_dof, in its own frame; ``unit_reaction`` a number)
    or several units' (k x 3 x n_dof, k reactions): the least squares of
    ``core.bounded_command.normal_command`` with no joint bounds (the mixer's command
    adds them), away from what a unit senses for rho_i > 0, towards it for rho_i < 0.
    """
    c = np.asarray(jacobian, dtype=np.float64)
    c = c[None] if c.ndim == 2 else c
    n = c.shape[2]
    free = bounded_command.Box(np.full(n, -np.inf), np.full(n, np.inf), np.zeros(n, dtype=bool),
                               np.full(n, np.inf))
    return bounded_command.normal_command(c, np.asarray(unit_reaction, dtype=np.float64)
                                          .reshape(-1), free)[0]


PSI_ACTIONS = ('activate', 'inhibit', 'invert')
PSI_ACTION_DONE = {'activate': 'activated', 'inhibit': 'inhibited', 'invert': 'inverted'}


def psi_for(action, magnitude):
    """
    Return the gains an action gives: activate +|psi|, inhibit 0, invert -|psi|.

    ``magnitude`` is the gain strength to keep (per unit); inhibiting does not forget
    it, so activating again restores the same strength.
    """
    magnitude = np.abs(np.asarray(magnitude, dtype=np.float64))
    if action == 'activate':
        return magnitude
    if action == 'inhibit':
        return np.zeros_like(magnitude)
    if action == 'invert':
        return -magnitude
    raise ValueError(f'unknown psi action {action!r}, expected one of {PSI_ACTIONS}')
