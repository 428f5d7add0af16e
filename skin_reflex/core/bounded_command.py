"""
The command a real arm accepts: joint bounds, acceleration, jerk, singular poses, a task.

Every frame the mixer's wish (the reflex of the touched units, a task's joint
velocities) becomes one command in three steps:

1. **The box** (``velocity_box``): per joint, the velocities allowed at the joint's
   position. Inside ``margin`` of a position bound no joint moves toward it; outside it,
   no joint moves faster toward it than it can still brake before the margin at
   ``BRAKE_SHARE`` of its acceleration limit (``sqrt(2 a d)``: the rest is for a ramp that
   lags behind the box, the whole command's change being scaled); never beyond the
   velocity limit.
2. **The target**, one small bounded problem (a QP, solved by DAQP, a dual active-set
   solver for small dense problems):
   - ``normal_command``: the joint velocities that move each touched unit along its
     normal at its speed, by least squares over the touched units' Jacobians (3 x n
     each, the unit's own frame), damped only near a singular pose (the damping follows
     the smallest singular value), within the box. With a task: the command closest to
     the task's that still moves every touched unit away (inverted: toward) at its
     reflex speed, within the box.
   - ``lateral_command``: eq. 8's command plus what of the task moves no touched unit
     toward what it senses (along its lateral weights), per joint within the box.
3. **The ramp** (``Ramp``): the change from the last command is scaled, as a whole
   vector, until no joint's velocity changes by more than its acceleration limit times
   1 ms, and, where jerk limits are given, no joint's acceleration by more than its
   jerk limit times 1 ms. A real arm holds each command for its 1 ms control period
   until the next one comes, and accepts a change of a times the time between two
   commands, counted as 1 to 3 ms (``CommandCheck``); the ramp counts every command as
   1 ms, the least, because the time the arm sees between two commands is when they were
   sent, not when they were computed: a thread that is late between the two (a busy
   machine) would otherwise send two steps of 3 ms a millisecond apart. A scaled change
   keeps the command on the line from the last one to the target: it never turns toward
   what a unit senses. Only a jerk-limited arm's command may go on a little beyond the
   last one, away from a target that turned back, while its acceleration comes down at
   the jerk limit (the arm's own motion would, and a held command is an acceleration
   step). A joint the ramp left outside its box is then brought back into it as far as
   its acceleration allows (the bound wins over the direction).

Each step says what bounded it (``LIMIT_KINDS``), for the mixer's status.
"""

from collections import namedtuple
from ctypes import c_int
import math

import numpy as np

try:
    import daqp
except ImportError:          # said by missing_solver(), which the nodes ask at start
    daqp = None

# what can bound a command, as the status names it
LIMIT_KINDS = ('bound', 'acceleration', 'jerk', 'singular', 'conflict')
# the time between two commands, as a real arm counts it: it holds a command for its
# control period (MIN_PERIOD_S) until the next one comes; a longer gap counts as
# MAX_PERIOD_S at most. The ramp counts every command as MIN_PERIOD_S
MIN_PERIOD_S = 0.001
MAX_PERIOD_S = 0.003
# normal_dls: a unit's speed along its normal for rho_i = 1 (m/s); the damping of the
# least squares (m/rad) at a singular pose, and the singular value (m/rad) below which a
# direction is damped. The box keeps the joints from racing near a singular pose; the
# damping only keeps the problem well posed there, so it is small
NORMAL_SPEED_M_S = 0.1
MAX_DAMPING_M_PER_RAD = 0.01
SINGULAR_BELOW_M_PER_RAD = 0.005
# alone_speeds of up to this many units in plain floats; of more, as arrays (numpy's cost
# a call is then shared by enough units to pay)
ALONE_LOOP_UNITS = 24
# the share of the acceleration limit the box brakes at before a bound's margin
BRAKE_SHARE = 0.5
_INEQUALITY, _SOFT = 0, 8
_SOLVED = (1, 2)     # DAQP: optimal; optimal with soft constraints relaxed
_NO_BOUND = 1e30


# the velocities allowed per joint: lower and upper, the joints whose position bound
# narrows them (bool), and the velocity limits alone
Box = namedtuple('Box', 'lower upper bounded velocity')


def velocity_box(positions, limits, margin_rad):
    """
    Return the Box of velocities allowed per joint at positions (rad).

    ``bounded`` marks the joints whose position bound narrows them.

    A position that is NaN (not known) allows no motion.
    """
    q = np.asarray(positions, dtype=float)
    room_up = limits.upper - margin_rad - q
    room_down = q - (limits.lower + margin_rad)
    brake = 2.0 * BRAKE_SHARE * limits.acceleration
    with np.errstate(invalid='ignore'):
        brake_up = np.sqrt(brake * np.maximum(room_up, 0.0))
        brake_down = np.sqrt(brake * np.maximum(room_down, 0.0))
    upper = np.minimum(limits.velocity, brake_up)
    lower = -np.minimum(limits.velocity, brake_down)
    unknown = ~np.isfinite(q)
    upper[unknown] = lower[unknown] = 0.0
    bounded = (upper < limits.velocity) | (lower > -limits.velocity)
    return Box(lower, upper, bounded, limits.velocity)


def damped_gram(jacobian):
    """
    Return (J'J plus its damping, n x n; whether a singular direction was damped).

    Each singular direction of the stacked Jacobians (rows x n) is damped by itself (Buss
    and Kim's selective damping): not at all while its singular value is at least
    ``SINGULAR_BELOW_M_PER_RAD``, below it rising to ``MAX_DAMPING_M_PER_RAD`` (the
    variable damping of Nakamura and Hanafusa, and of Chiaverini). A direction that moves
    the units well is solved exactly, whatever the others do; the directions that move
    no unit (more joints than rows) get the full damping, the least joint motion.
    """
    gram = jacobian.T @ jacobian
    n = len(gram)
    if len(jacobian) >= n:
        # every singular value above the threshold: G - s^2 I is positive definite, which
        # a Cholesky factorisation tells at a third of an eigendecomposition's cost
        try:
            np.linalg.cholesky(gram - SINGULAR_BELOW_M_PER_RAD ** 2 * np.eye(n))
            return gram, False
        except np.linalg.LinAlgError:
            pass
    squares, vectors = np.linalg.eigh(gram)            # ascending: sigma^2 and V
    low = squares < SINGULAR_BELOW_M_PER_RAD ** 2
    if not np.count_nonzero(low):
        return gram, False
    rank_rows = min(jacobian.shape)           # the directions that can move a unit
    singular = bool(np.count_nonzero(low[len(squares) - rank_rows:]))
    sigma = np.sqrt(np.maximum(squares[low], 0.0))
    weight = MAX_DAMPING_M_PER_RAD ** 2 * (1.0 - (sigma / SINGULAR_BELOW_M_PER_RAD) ** 2)
    return gram + (vectors[:, low] * weight) @ vectors[:, low].T, singular


def missing_solver():
    """Return why the QP solver cannot run (it is not installed), or None."""
    if daqp is None:
        return ('the QP solver daqp is not installed (it has no rosdep key): pip install '
                'daqp==0.11.0')
    return None


def solve_qp(hessian, gradient, rows, upper, lower, soft, box_lower, box_upper):
    """
    Return the x minimising x'Hx/2 + g'x within the box and lower <= rows x <= upper.

    ``soft``: the rows that may be broken if they cannot all be kept (DAQP's soft
    constraints). Returns (x, whether every row was kept), or (None, False) when DAQP
    finds no solution.
    """
    if daqp is None:
        raise RuntimeError(missing_solver())
    n = len(gradient)
    # DAQP's bounds: the box's first, then the rows'; an infinite one as _NO_BOUND
    all_upper = np.minimum(np.concatenate([box_upper, upper]), _NO_BOUND)
    all_lower = np.maximum(np.concatenate([box_lower, lower]), -_NO_BOUND)
    sense = np.zeros(n + len(rows), dtype=c_int)
    if len(rows):
        sense[n:] = np.where(soft, _SOFT, _INEQUALITY)
    x, _, flag, _ = daqp.solve(
        np.ascontiguousarray(hessian), np.ascontiguousarray(gradient),
        np.ascontiguousarray(rows.reshape(len(rows), n)), all_upper, all_lower, sense)
    if flag not in _SOLVED:
        return None, False
    return np.minimum(np.maximum(x, all_lower[:n]), all_upper[:n]), flag == 1


def normal_command(jacobians, unit_reaction, box, task=None, speed_m_s=NORMAL_SPEED_M_S):
    """
    Return (joint velocities, what bounded them) that move touched units along their normals.

    ``jacobians``: the touched units' (k x 3 x n, each in its own frame, z its normal);
    ``unit_reaction``: their rho_i (k; > 0 away from what each senses, < 0 toward it);
    ``box``: the Box of ``velocity_box``; ``task``: joint velocities (n) or None.

    Without a task: least squares of every unit's velocity against (0, 0, -rho_i speed),
    damped near a singular pose, within the joints' position bounds, then scaled as a
    whole into the velocity limits (so that the unit still moves straight); no faster (in
    joint space) than the fastest unit alone would be moved. With a task: the velocities
    closest to the task's that move every unit along its normal at least at its speed
    (soft: as close as the box allows).
    """
    c = np.asarray(jacobians, dtype=float)
    rho = np.asarray(unit_reaction, dtype=float).reshape(-1)
    n = c.shape[2]
    lower, upper, bounded = box.lower, box.upper, box.bounded
    kinds = set()
    if task is None:
        stacked = c.reshape(-1, n)
        target = np.zeros((len(rho), 3))
        target[:, 2] = -rho * speed_m_s
        hessian, singular = damped_gram(stacked)
        if singular:
            kinds.add('singular')
        hessian.flat[::n + 1] += 1e-9        # (a new array: damped_gram's own)
        gradient = -stacked.T @ target.reshape(-1)
        # the position bounds in the problem, the velocity limits after it: a vector
        # scaled as a whole keeps its direction, and stays inside a box that holds zero
        qp_lower = np.where(lower > -box.velocity, lower, -np.inf)
        qp_upper = np.where(upper < box.velocity, upper, np.inf)
        # the least squares unbounded first: inside the bounds it is the problem's
        # solution (the Hessian is positive definite), and the solver is not needed
        omega = np.linalg.solve(hessian, -gradient)
        if np.count_nonzero(omega < qp_lower) or np.count_nonzero(omega > qp_upper):
            omega, _ = solve_qp(hessian, gradient, np.zeros((0, n)), np.zeros(0),
                                np.zeros(0), np.zeros(0, dtype=bool), qp_lower, qp_upper)
            if omega is None:
                return np.zeros(n), kinds | {'conflict'}
        over = float(np.max(np.abs(omega) / box.velocity))
        if over > 1.0:
            omega = omega / over
        if len(rho) > 1:
            norm = np.linalg.norm(omega)
            fastest = float(np.max(alone_speeds(c, target)))
            if norm > fastest > 0.0:
                omega = omega * (fastest / norm)
                kinds.add('conflict')
    else:
        task = np.asarray(task, dtype=float)
        # the speed along the normal, signed so that "away" (or, inverted, "toward") is
        # at least |rho| speed: sign(rho) * (-z velocity) >= |rho| speed
        rows = -np.sign(rho)[:, None] * c[:, 2, :]
        omega, kept = solve_qp(np.eye(n), -task, rows, np.full(len(rho), _NO_BOUND),
                               np.abs(rho) * speed_m_s, np.ones(len(rho), dtype=bool),
                               lower, upper)
        if omega is None:
            return np.zeros(n), kinds | {'conflict'}
        if not kept:
            kinds.add('conflict')
    if np.count_nonzero(bounded & ((omega >= upper - 1e-9) | (omega <= lower + 1e-9))):
        kinds.add('bound')
    return omega, kinds


def alone_speeds(jacobians, targets):
    """
    Return |omega| of each unit's own damped least squares toward its target (k,).

    Units k x 3 x n, targets k x 3; the same damping as ``damped_gram``, one unit at a
    time. A unit whose 3 x 3 Gram matrix G = J J' has no singular value below
    ``SINGULAR_BELOW_M_PER_RAD`` is not damped, and its |omega|^2 is t' G^-1 t, from
    G's adjugate in closed form (plain floats: a few units' numbers, where numpy's cost
    a call would be most of it); where that cannot be told from G's determinant and
    trace, the singular values come from a batched eigendecomposition of G.
    """
    gram = jacobians @ jacobians.transpose(0, 2, 1)
    floor = SINGULAR_BELOW_M_PER_RAD ** 2
    if len(gram) > ALONE_LOOP_UNITS:
        return many_alone_speeds(gram, targets)
    speeds = []
    rows = zip(gram.reshape(-1, 9).tolist(), targets.tolist())
    for (a, b, c, _, d, e, _, _, f), (x, y, z) in rows:
        # the adjugate of the symmetric [[a b c] [b d e] [c e f]]
        a0, a1, a2 = d * f - e * e, c * e - b * f, b * e - c * d
        a3, a4, a5 = a * f - c * c, b * c - a * e, a * d - b * b
        det = a * a0 + b * a1 + c * a2
        trace = a + d + f
        # the smallest eigenvalue is at least det / (the other two's product), which is
        # at least 4 det / trace^2
        if 4.0 * det < floor * trace * trace:
            return damped_alone_speeds(gram, targets)
        quadratic = (a0 * x * x + a3 * y * y + a5 * z * z
                     + 2.0 * (a1 * x * y + a2 * x * z + a4 * y * z))
        speeds.append(math.sqrt(max(quadratic / det, 0.0)))
    return np.array(speeds)


def many_alone_speeds(gram, targets):
    """alone_speeds of many units (k x 3 x 3 Gram matrices): the same closed form, as arrays."""
    a, b, c = gram[:, 0, 0], gram[:, 0, 1], gram[:, 0, 2]
    d, e, f = gram[:, 1, 1], gram[:, 1, 2], gram[:, 2, 2]
    a0, a1, a2 = d * f - e * e, c * e - b * f, b * e - c * d
    a3, a4, a5 = a * f - c * c, b * c - a * e, a * d - b * b
    det = a * a0 + b * a1 + c * a2
    trace = a + d + f
    if np.count_nonzero(4.0 * det < SINGULAR_BELOW_M_PER_RAD ** 2 * trace * trace):
        return damped_alone_speeds(gram, targets)
    x, y, z = targets[:, 0], targets[:, 1], targets[:, 2]
    quadratic = (a0 * x * x + a3 * y * y + a5 * z * z
                 + 2.0 * (a1 * x * y + a2 * x * z + a4 * y * z))
    return np.sqrt(np.maximum(quadratic / det, 0.0))


def damped_alone_speeds(gram, targets):
    """alone_speeds by the eigendecomposition of each unit's Gram matrix (k x 3 x 3)."""
    squares, u = np.linalg.eigh(gram)
    sigma = np.sqrt(np.maximum(squares, 0.0))
    low = sigma < SINGULAR_BELOW_M_PER_RAD
    damped = np.where(low, MAX_DAMPING_M_PER_RAD ** 2
                      * (1.0 - (sigma / SINGULAR_BELOW_M_PER_RAD) ** 2), 0.0)
    along = np.einsum('kij,ki->kj', u, targets)          # u_i' t per singular direction
    with np.errstate(divide='ignore', invalid='ignore'):
        gain = np.where(sigma > 0.0, sigma / (sigma ** 2 + damped + 1e-9), 0.0)
    return np.linalg.norm(gain * along, axis=1)


def lateral_command(omega, weights, unit_reaction, box, task=None):
    """
    Return (joint velocities, what bounded them) of eq. 8's omega with a task beside it.

    ``weights``: the touched units' rows of the tile (k x n, command order): joint j at
    +1 rad/s moves unit i along its normal away from what it senses by w_ij (eq. 6).
    Of the task only what moves no touched unit toward what it senses is kept (toward
    for an inverted unit: what moves none away), the closest to it there is; then every
    joint is brought into its box.
    """
    command = np.asarray(omega, dtype=float)
    if task is not None:
        task = np.asarray(task, dtype=float)
        w = np.asarray(weights, dtype=float)
        rows = np.sign(np.asarray(unit_reaction, dtype=float))[:, None] * w
        if np.count_nonzero(rows @ task < 0.0):
            n = len(task)
            shaped, _ = solve_qp(np.eye(n), -task, rows, np.full(len(rows), _NO_BOUND),
                                 np.zeros(len(rows)), np.zeros(len(rows), dtype=bool),
                                 np.full(n, -_NO_BOUND), np.full(n, _NO_BOUND))
            task = np.zeros(n) if shaped is None else shaped
        command = command + task
    return into_box(command, box)


def passed_task(task, box):
    """Return (the task within the box, what bounded it): nothing is touched."""
    return into_box(task, box)


def into_box(velocities, box):
    """Return (each joint's velocity clipped into the box, {'bound'} if a bound clipped one)."""
    clipped = np.clip(velocities, box.lower, box.upper)
    return clipped, ({'bound'} if np.count_nonzero(box.bounded & (clipped != velocities))
                     else set())


def within_reach(last, target, acceleration):
    """
    Return the command nearest target that the arm accepts after the last one.

    One period's acceleration (MIN_PERIOD_S), as ``Ramp`` counts every command: the arm
    judges a change by the time between the commands as they reach it, which a sender
    that stalled and then sends two at once cannot know. A command that follows a
    trajectory by the clock would jump after a stall; it catches up instead.
    """
    reach = np.asarray(acceleration, dtype=float) * MIN_PERIOD_S
    last = np.asarray(last, dtype=float)
    return last + np.clip(np.asarray(target, dtype=float) - last, -reach, reach)


# what is left of a jerk-limited ramp's way to its target when it takes the rest at once
LAND_RAD_S = 1e-9


class Ramp:
    """
    The command's way from the last one sent to the target, within acceleration and jerk.

    ``velocity`` is the last command (what the arm holds), ``acceleration`` the change
    that led to it. ``step`` is called once for every command sent.
    """

    def __init__(self, acceleration, jerk):
        self.acceleration_limit = np.asarray(acceleration, dtype=float)
        self.jerk_limit = np.asarray(jerk, dtype=float)
        self.has_jerk = bool(np.any(np.isfinite(self.jerk_limit)))
        n = len(self.acceleration_limit)
        self.reach = self.acceleration_limit * MIN_PERIOD_S     # a command's change, at most
        self.velocity = np.zeros(n)
        self.acceleration = np.zeros(n)

    def step(self, target, box=None):
        """
        Return (the next command toward target, what bounded it), and take it as sent.

        ``box``: the velocity box, into which a joint the ramp leaves outside it is
        brought as far as its acceleration allows.
        """
        dt = MIN_PERIOD_S      # every command counts as the arm's period (the module's doc)
        v = self.velocity
        change = np.asarray(target, dtype=float) - v
        kinds = set()
        scale = 1.0
        reach = self.reach
        worst = (np.abs(change) / reach).max() if change.size else 0.0
        if worst > 1.0:
            scale = 1.0 / worst
            kinds.add('acceleration')
        if self.has_jerk:
            scale = self.jerk_scale(change, dt, scale, kinds)
            if worst <= 1.0 and (1.0 - scale) * np.abs(change).max() <= LAND_RAD_S:
                # a jerk-limited approach nears its target geometrically, never there
                scale = 1.0
        command = v + scale * change
        if box is not None:
            # into the box, as far as the acceleration allows from the last command: a
            # joint the box has left behind brakes at the limit
            lower, upper = box.lower, box.upper
            inside = np.clip(np.clip(command, lower, upper), v - reach, v + reach)
            if np.count_nonzero(inside != command):
                command = inside
                kinds.add('bound')
        self.acceleration = (command - v) / dt
        self.velocity = command
        return command, kinds

    def jerk_scale(self, change, dt, scale, kinds):
        """
        Return the largest scale of the change up to scale that keeps the jerk limits.

        Below zero when the command still accelerates away from a target that turned
        back: it goes on a little further while its acceleration comes down at the jerk
        limit, as a jerk-limited arm's own motion does, rather than stop accelerating at
        once.
        """
        rate = change / dt        # the acceleration a scale of 1 asks
        allowed = self.jerk_limit * dt
        high, low = scale, -scale
        with np.errstate(divide='ignore', invalid='ignore'):
            # |s rate - a| <= J  per joint, and, coming near the target, no faster than a
            # jerk-limited approach can still end at it with what is left of the change
            # after this step: a^2 <= 2 j (|change| - a dt), solved for a
            up = (self.acceleration + np.sign(rate) * allowed) / rate
            down = (self.acceleration - np.sign(rate) * allowed) / rate
            approach = (np.sqrt(allowed ** 2 + 2.0 * self.jerk_limit * np.abs(change))
                        - allowed) / np.abs(rate)
        moving = (rate != 0.0) & np.isfinite(self.jerk_limit)
        if np.count_nonzero(moving):
            high = min(high, float(np.min(up[moving])), float(np.min(approach[moving])))
            low = max(low, float(np.max(down[moving])))
        if high < scale:
            kinds.add('jerk')
        if low > high:
            kinds.add('jerk')       # no scale keeps every joint's jerk: the nearest
            return max(high, 0.0)
        return high

    def moving(self):
        """Return True while the last command moves a joint."""
        return bool(np.count_nonzero(self.velocity))


# a command's time (its publisher's stamp) may differ from when the ramp that made it
# read its clock by this much, as a real arm's controller's jitter allowance
CHECK_SLACK_S = 0.0005
VIOLATIONS = ('position', 'velocity', 'acceleration', 'jerk')


class CommandCheck:
    """
    A real arm controller's check of every velocity command against the joints' limits.

    ``check`` gives the kinds of ``VIOLATIONS`` a command breaks: into a position bound
    (a joint at or past it, commanded on), beyond a velocity limit, a change from the last
    command beyond the acceleration limit times the time between them (counted as 1 to 3
    ms, as the ramp counts it, plus ``CHECK_SLACK_S``), or of the acceleration beyond the
    jerk limit.
    """

    def __init__(self, limits):
        self.limits = limits
        self.last = self.last_s = None
        self.last_acceleration = np.zeros(len(limits.names))

    def check(self, command, stamp_s, positions, follows=True):
        """
        Return the set of violations of a command (joint velocities) at stamp_s.

        ``follows``: the command is the one sent after the last one checked; else (one
        lost between them, another sender's) its change from that one is not judged.
        """
        lim = self.limits
        command = np.asarray(command, dtype=float)
        q = np.asarray(positions, dtype=float)
        broken = set()
        if np.any(((q >= lim.upper) & (command > 0.0)) | ((q <= lim.lower) & (command < 0.0))):
            broken.add('position')
        if np.any(np.abs(command) > lim.velocity * (1.0 + 1e-9) + 1e-12):
            broken.add('velocity')
        if self.last is not None and follows:
            period = min(max(stamp_s - self.last_s, MIN_PERIOD_S), MAX_PERIOD_S)
            dt = period + CHECK_SLACK_S
            if np.any(np.abs(command - self.last) > lim.acceleration * dt * (1.0 + 1e-9)):
                broken.add('acceleration')
            # the jerk: two accelerations over the same period, the slack on their change
            acceleration = (command - self.last) / period
            finite = np.isfinite(lim.jerk)
            if np.any(finite) and np.any(np.abs(acceleration - self.last_acceleration)[finite]
                                         > lim.jerk[finite] * dt * 1.05):
                broken.add('jerk')
            self.last_acceleration = acceleration
        else:
            self.last_acceleration = np.zeros(len(lim.names))
        self.last, self.last_s = command, stamp_s
        return broken

    def held(self, command, stamp_s):
        """Take a command as the last one without checking it (the arm stopped, recovered)."""
        self.last, self.last_s = np.asarray(command, dtype=float), stamp_s
        self.last_acceleration = np.zeros(len(self.limits.names))
