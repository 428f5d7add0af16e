"""
The reflex mixer's procedure, free of ROS: skin frames, a tile and psi in, a command out.

Every unit runs the paper's controller per modality (rho_im, ``core.reaction``), eq. 7
superposes them with psi, and eq. 8 (``lateral_eq8``) maps them through the active tile
into joint velocities, or each touched unit is moved along its normal on the tile's
Jacobians (``normal_dls``); the command is scaled as a whole into the velocity limit.
``Mixer`` keeps what that needs between frames and the safety rules around it:

- a tile is its table, its info and its Jacobians, which come on three topics in any
  order: only a complete tile commands (the info's digests are those of the table and
  the Jacobians in hand, ``wire.tile_message.tile_identity``), and until the next one is
  complete the last complete one serves;
- no complete tile, none completed for ``tile_timeout_s`` or one farther than
  ``max_tile_distance_rad`` from the pose: zero velocity;
- on sim time, a clock at zero (no /clock yet): zero velocity;
- skin data older than ``stale_timeout_s`` (of any branch of the skin): zero velocity;
- on sim time, a clock that has not moved while more skin frames came than
  ``skin_rate_hz`` / ``clock_rate_hz`` allow, times ``CLOCK_STOP_MARGIN``, and for
  ``CLOCK_STOP_WALL_S`` of wall time: zero velocity;
- a quiet lease (``~/react false``) that lapses only once it has passed in sim time and in
  wall time, so that no jump of the clock ends it;
- with nothing touched, zero commands at ``keepalive_period_s`` only;
- every command is one the arm accepts (``core.bounded_command``): within the box of
  its joints' positions (``/joint_states``, fresh, or no motion), found by one small
  bounded problem, and ramped within the acceleration (and jerk) limits from the last
  one; every stop is that ramp to zero, published at the loop's 1 kHz;
- a task's joint velocities (``set_task``) pass while nothing is touched and the skin can
  protect the arm (a usable tile, fresh skin data and joint states, a clock that moves,
  a proximity from every unit); while a unit is touched the command is the one closest
  to the task that evades.

``status()`` says what bounds the command now: the state, the joints at a bound, the
touched units, the task, and the limits in force (``bounded_command.LIMIT_KINDS``).

Each method that may command returns the command to publish, or None. The node (``nodes/
reflex_mixer.py``) holds one lock around every call; ``settings`` is read live, by the
parameters' own names (``skin_reflex.ros.parameters.schema``). States are said once as they begin,
then every ``STATE_PERIOD_S`` (``core.counted_log``).
"""

import math
import time

import numpy as np
from skin_reflex.core import bounded_command, reaction
from skin_reflex.core.counted_log import CountedWarning, CountedWarnings
from skin_reflex.core.smmap import check_jacobian_values, MAX_ABS_LATERAL_WEIGHT
from skin_reflex.wire.tile_message import array_digest

MODALITIES = ('proximity', 'temperature', 'vibration')
SKIN_GONE_S = 0.5    # no skin frame for this long: said even while the arm stands still
# a state's warning (stale data, no usable tile) is said as it begins, then this often
STATE_PERIOD_S = 10.0
STATE_GAP_S = 1.0      # none for this long: the state has ended
# a clock that has not moved for this many times the skin frames it should take has
# stopped (a frame or two of its rate come between two ticks; a busy machine delays one)
CLOCK_STOP_MARGIN = 5
# ... and for this long in wall time: a bridge that was starved of the CPU sends the
# frames waiting in its socket in a burst, many more than come between two ticks
CLOCK_STOP_WALL_S = 0.1
PSI_LIMIT = 10.0       # |psi| at the most
# the longest wait (wall time) for a frame before the skin data's age is looked at: a
# loop that was only late finds its frames waiting, so no stop falls between reactions
FRAME_WAIT_S = 0.1
# without a joint_limits_file: an acceleration any arm accepts (below what MoveIt's
# configurations of common arms plan with)
DEFAULT_ACCELERATION_RAD_S2 = 2.0


def check_psi(name, values, n_units):
    """Return why psi values cannot be used for n_units (None: unknown yet), or None."""
    values = np.asarray(values, dtype=float)
    if (n_units is not None and values.size not in (1, n_units)) or \
            not np.all(np.isfinite(values)):
        return f'{name} needs 1 or {n_units or "n_units"} finite values, got {values.tolist()}'
    if np.any(np.abs(values) > PSI_LIMIT):
        return f'{name} values must lie in -{PSI_LIMIT:g}..{PSI_LIMIT:g}'
    return None


def check_tile(table):
    """Raise ValueError unless a tile's table holds finite weights within eq. 6's bound."""
    if not np.all(np.isfinite(table)):
        raise ValueError(f'{int(np.sum(~np.isfinite(table)))} of its weights are NaN or '
                         'infinite')
    if np.any(np.abs(table) > MAX_ABS_LATERAL_WEIGHT):
        raise ValueError(f'a weight of {np.max(np.abs(table)):.3g} is beyond the '
                         f'{MAX_ABS_LATERAL_WEIGHT:g} that eq. 6 allows')


class Mixer:
    """Eqs. 7 and 8 for a whole skin, with the rules that keep the arm safe."""

    def __init__(self, settings, modalities, psi, joints, joint_names, logger,
                 name='reflex_mixer'):
        """
        Start with no units and no tile.

        ``settings``: the node's parameters by name (read live); ``psi``: {modality: gains};
        ``joints``: the command order (robot names; empty: the tile's order);
        ``joint_names``: ``core.joint_names.JointNames``; ``name``: the node's, for hints.
        """
        self.settings, self.modalities, self.name = settings, list(modalities), name
        self.sim_time = False     # on sim time a clock that stops is looked for
        self.joints, self.joint_names, self.logger = list(joints), joint_names, logger
        self.psi = {m: np.array(psi[m], dtype=float) for m in self.modalities}
        self.psi_magnitude = {m: np.where(np.abs(v) > 0, np.abs(v), reaction.DEFAULT_PSI)
                              for m, v in self.psi.items()}
        self.clock_stop_frames = int(math.ceil(
            CLOCK_STOP_MARGIN * settings.skin_rate_hz / settings.clock_rate_hz))
        self.clock_frames = 0
        self.clock_seen_s = self.clock_seen_wall_s = None
        self.quiet_until_s = None        # the end of a ~/react false lease (sim time)
        self.quiet_until_wall_s = None   # and in wall time: a lease lapses once both passed
        self.su_ids = None
        self.branch_names = ['']
        self.branch_rx_s = {}
        self.rho = {}
        self.rho_matrix = None
        self.rx_s = {}
        self.chill = self.impact = None
        self.mapping = self.mapped = self.psi_cache = None
        # the complete tile in force, and the pieces of the next as they came: (array, its
        # digest) of the table and of the Jacobians, and the info
        self.tile = self.tile_info = None
        self.jacobian = self.mapped_jacobian = None
        self.pending = {'table': (None, None), 'jacobian': (None, None), 'info': None}
        self.tile_rx_s = -math.inf     # when a complete tile last came
        self.fallback_said = False
        self.prox_rx_s = -math.inf
        self.last_publish_s = -math.inf
        self.last_command = None
        self.unit_reaction = None
        self.loop_alive_s = -math.inf   # sim time the reaction loop last went round
        self.loop_alive_wall_s = -math.inf   # ... and wall time (a clock jump is no hang)
        state = {'period_s': STATE_PERIOD_S, 'gap_s': STATE_GAP_S}
        self.stale_warning = CountedWarning(logger, **state)
        self.frame_warnings = CountedWarnings(logger, **state)
        self.problem_warnings = {}  # one state a kind of problem: its template -> warning
        self.clock_warning = CountedWarning(logger, **state)
        self.input_warnings = CountedWarnings(logger, **state)
        self.task_began = CountedWarning(logger, level='info', **state)
        self.joint_state_warning = CountedWarning(logger, **state)
        # the command a real arm accepts: the joints' limits (a JointLimits per command
        # order, from limits_for), their positions, the ramp, a task
        self.limits_for = None      # callable: robot joint names -> JointLimits (raises)
        self.limits_said = None     # the limits' problem the log has said already
        self.limits = self.limits_problem = None
        self.limits_names = None
        self.ramp = None
        self.positions = None        # {robot joint name: rad} of the newest /joint_states
        self.positions_rx_s = -math.inf
        self.task = None             # the newest task command (command order), checked
        self.task_rx_s = -math.inf
        self.task_refused = None     # why the newest task command was refused
        self.frame_wall_s = -math.inf
        self.box = None
        self.wall_now = -math.inf     # wall time of the call now (the joint states' age)
        self.halted = None           # why the arm stops until the next good frame
        self.blind = []              # the units of the newest frame with no proximity
        self.status_touched = ()     # the rows of the units touched now
        self.ramping = False         # the last command was on its way, short of its target
        self.status_now = {'state': 'still', 'why': '', 'joints': [], 'units': [],
                           'task': 'none', 'limits': []}

    # --- the skin ------------------------------------------------------------------------

    def set_units(self, su_ids, branch_names, now):
        """Take the skin's unit list (the union of its branches, in branch_names order)."""
        self.su_ids, self.branch_names = list(su_ids), list(branch_names)
        self.branch_grace(now)
        n = len(self.su_ids)
        self.chill = reaction.ChillDetector(n, self.settings.chill_threshold_k,
                                            max_s=self.settings.chill_max_s)
        self.impact = self.impact_detector()
        # rho per unit and modality (eq. 7's rho_im); self.rho[m] are its columns, written
        # in place, so that eq. 7 needs no stacking on every frame
        self.rho_matrix = np.zeros((n, len(self.modalities)))
        self.rho = {m: self.rho_matrix[:, k] for k, m in enumerate(self.modalities)}
        self.rx_s = {}
        self.mapping = self.mapped = self.psi_cache = None
        self.unit_reaction = None
        for m in self.modalities:
            if self.psi[m].size not in (1, n):
                self.logger.error(
                    f'psi.{m} has {self.psi[m].size} values for {n} skin units: the {m} '
                    f'reaction is off until it has 1 or {n} (ros2 param set {self.name} '
                    f'psi.{m} "[0.4]")')

    def branch_grace(self, now):
        """Give every skin branch stale_timeout_s from now to send a frame, as if it had."""
        self.branch_rx_s = {name: now for name in self.branch_names}

    def stalest_branch_rx_s(self):
        """Return when the stalest branch last sent a frame (or was given its grace)."""
        return min((self.branch_rx_s.get(name, -math.inf) for name in self.branch_names),
                   default=-math.inf)

    def heard(self, branch, now):
        """Note a frame of a branch at now."""
        self.branch_rx_s[branch] = now

    def elapsed_s(self, stream, first_s, now):
        """Return the time since the last frame of a stream (first_s for its first frame)."""
        last = self.rx_s.get(stream)
        self.rx_s[stream] = now
        return first_s if last is None else max(now - last, 0.0)

    def impact_detector(self):
        """Return a new impact reaction for the units known."""
        return reaction.ImpactDetector(len(self.su_ids), self.settings.impact_threshold_m_s2,
                                       max_s=self.settings.impact_max_s)

    def update_impact(self, frames, now):
        """Update the impact reaction with the accelerometer frames since the last ones."""
        if not frames or 'vibration' not in self.rho:
            return
        dt = self.elapsed_s('accel', 0.001 * len(frames), now) / len(frames)
        for accel in frames:
            self.rho['vibration'][:] = self.impact.update(accel, dt)
            self.say_ended('vibration', self.impact.ended,
                           f'{self.settings.impact_max_s:g} s of vibration without a pause (an '
                           'impact is a change: a vibration that lasts is none)')

    def update_chill(self, temperature, now):
        """Update the chill reaction with a temperature frame (the union's, deg C)."""
        if 'temperature' in self.rho:
            dt = self.elapsed_s('temp', 0.0, now)
            self.rho['temperature'][:] = self.chill.update(temperature, dt)
            self.say_ended('temperature', self.chill.ended,
                           f'{self.settings.chill_max_s:g} s without a further change (the '
                           'temperature it rests at is its normal now)')

    def say_ended(self, modality, ended, why):
        """Say which units' reaction of a modality ended at its time bound (counted)."""
        if np.count_nonzero(ended):
            self.frame_warnings(
                f'{modality} reaction of units {np.asarray(self.su_ids)[ended].tolist()} ended'
                f' after {why}: no {modality} reaction from them')

    def forget_stale_reactions(self, now):
        """
        Zero the chill and impact reactions whose frames stopped coming.

        They are updated only when their frames come: a unit list or stream that goes
        silent must not hold one on. Temperature frames come at a tenth of the skin rate
        or less, so they count as stopped after the chill's bound.
        """
        for modality, stream, age_s in (('vibration', 'accel', self.settings.stale_timeout_s),
                                        ('temperature', 'temp', self.settings.chill_max_s)):
            rho = self.rho.get(modality)
            if rho is not None and now - self.rx_s.get(stream, -math.inf) > age_s \
                    and np.count_nonzero(rho):
                rho[:] = 0.0

    def react(self, prox, now, frames=1, wall=None):
        """
        Eq. 7's proximity term of a frame, then eqs. 7-8; return the command or None.

        ``frames``: how many frames came since the last call (this one the newest);
        ``wall``: the wall time of the call (default: ``time.monotonic()``).
        """
        wall = time.monotonic() if wall is None else wall
        self.frame_wall_s = self.wall_now = wall
        if self.clock_stopped(now, frames, wall):
            self.clock_warning(f'the clock has not moved while over {self.clock_stop_frames} '
                               'skin frames came (/clock stopped?): zero velocity')
            return self.stop(now, 'the clock stopped')
        # the skin is as fresh as its stalest branch: one gone silent stops the arm, as
        # the whole skin does (its units could not sense what the arm runs into)
        stale_timeout_s = self.settings.stale_timeout_s
        self.prox_rx_s = self.stalest_branch_rx_s()
        if now - self.prox_rx_s > stale_timeout_s:
            silent = [name for name in self.branch_names if now - self.branch_rx_s.get(
                name, -math.inf) > stale_timeout_s]
            self.frame_warnings(f'skin branches {silent} sent no frame for over '
                                f'{stale_timeout_s:g} s: zero velocity')
            return self.stop(now, f'skin branches {silent} silent')
        # NaN >= 0 is False: one comparison finds both
        self.blind = []
        if np.count_nonzero(prox >= 0.0) != prox.size:
            prox = self.unusable_proximity(prox)
        self.rho['proximity'][:] = reaction.proximity_reaction(
            prox, self.settings.proximity_threshold_ticks, self.settings.proximity_mode)
        self.forget_stale_reactions(now)
        self.halted = None
        return self.output(self.compute(now), now)

    def clock_stopped(self, now, frames, wall):
        """
        Count skin frames since the clock last moved; return True when it has stopped.

        On sim time the timeouts run on /clock: a clock that stops (its publisher gone, a
        stray one repeating a time) while the skin still sends would keep stale data and an
        old tile fresh for ever. It has stopped once too many frames came since it last
        moved and ``CLOCK_STOP_WALL_S`` of wall time passed as well. (On wall time the
        clock always moves.)
        """
        if now != self.clock_seen_s:
            self.clock_seen_s, self.clock_seen_wall_s, self.clock_frames = now, wall, 0
            return False
        self.clock_frames += frames
        return (self.sim_time and self.clock_frames > self.clock_stop_frames
                and wall - self.clock_seen_wall_s > CLOCK_STOP_WALL_S)

    def foreign_units_text(self, n_frame):
        """Say why a frame of n_frame units from the bridge of this process does not fit."""
        if len(self.branch_names) > 1:
            return (f'skin frame ignored: this process reacts to its own bridge only, and '
                    f'the skin has the branches {self.branch_names} ({len(self.su_ids)} '
                    'units): for several bridges run skin_bridge and reflex_mixer as two '
                    'processes (reflex_path:=false): zero velocity')
        return f'skin frame ignored: {n_frame} units, {len(self.su_ids)} units known'

    def unusable_proximity(self, prox):
        """Return a frame whose impossible rows (negative, infinite) are NaN: no reaction."""
        impossible = (prox < 0.0) | np.isinf(prox)
        if impossible.any():
            self.frame_warnings(
                f'proximity of units {np.asarray(self.su_ids)[impossible].tolist()} is '
                f'{prox[impossible].tolist()}, not a proximity: no reaction from them')
            prox = np.where(impossible, np.nan, prox)
        self.blind = np.asarray(self.su_ids)[np.isnan(prox)].tolist()
        dead = np.isnan(prox) & ~impossible
        if dead.any():
            self.frame_warnings(
                f'units {np.asarray(self.su_ids)[dead].tolist()} send no proximity (dead, '
                'see /diagnostics): no reaction from them')
        return prox

    def went_round(self, now, wall=None):
        """Note that the reaction loop went round at now (sim time) and now (wall time)."""
        self.loop_alive_s = now
        self.loop_alive_wall_s = time.monotonic() if wall is None else wall

    def stale_wait_s(self):
        """Return how long (wall time) the loop waits for a frame before it looks at ages."""
        return min(self.settings.stale_timeout_s, FRAME_WAIT_S)

    def loop_timeout_s(self):
        """Return how long the loop may wait for a frame: a ramp or a task goes on at 1 kHz."""
        return bounded_command.MIN_PERIOD_S if self.active() else self.stale_wait_s()

    def active(self):
        """Return True while a ramp goes on or a task may move the arm: the loop runs at 1 kHz."""
        return self.ramping or self.task is not None

    def between_frames(self, now, wall=None):
        """
        Return the command, or None, when the loop's wait ended without a frame.

        Soon after a frame, a tick (the ramp and the task go on at 1 kHz); once the loop
        has waited ``stale_wait_s`` of wall time, the ages are looked at (``no_frame``).
        """
        wall = time.monotonic() if wall is None else wall
        if wall - self.frame_wall_s < self.stale_wait_s():
            return self.tick(now, wall)
        return self.no_frame(now, wall)

    def tick(self, now, wall=None):
        """Between two frames: the next step of the ramp or the task, or None."""
        self.wall_now = time.monotonic() if wall is None else wall
        self.went_round(now, self.wall_now)
        if not self.reacting:
            return self.stopping(now)
        if not self.active() or self.su_ids is None or self.rho_matrix is None:
            return None
        if self.halted:
            # a stop the last frame began (stale data, a stopped clock) goes on between
            # frames: the reactions it left in rho are none the arm may follow
            return self.stop(now, self.halted)
        return self.output(self.compute(now), now)

    def no_frame(self, now, wall=None):
        """No proximity frame for a while (the reaction loop): the command, or None."""
        if now - self.prox_rx_s <= self.settings.stale_timeout_s or not self.reacting:
            return self.tick(now, wall)
        self.wall_now = time.monotonic() if wall is None else wall
        self.went_round(now, self.wall_now)
        # how long the skin has been silent: since its last frame, or since it was given
        # its grace (units known, reacting again) where none came after that
        age = now - self.stalest_branch_rx_s()
        # a late frame while the arm stands still changes nothing: said only when the arm
        # was moving, or when the skin has been gone for SKIN_GONE_S
        moving = self.moving()
        if self.su_ids is not None and np.isfinite(age) and (moving or age > SKIN_GONE_S):
            self.stale_warning('skin data {} s old: zero velocity', age)
        # ramped down at once when the arm moved, else zeros at the keep-alive pace
        return self.stop(now, 'skin data stale')

    # --- psi (eq. 7's gains) -------------------------------------------------------------

    def set_psi(self, modality, values):
        """Take a modality's gains (1 or one per unit); remember their strength."""
        self.psi[modality] = np.array(values, dtype=float)
        self.psi_cache = None
        strength = np.abs(self.psi[modality])
        if np.any(strength > 0):
            self.psi_magnitude[modality] = np.where(strength > 0, strength, np.max(strength))

    def psi_for(self, modality, action):
        """Return the gains an action (activate, inhibit, invert) gives a modality."""
        return reaction.psi_for(action, self.psi_magnitude[modality])

    def psi_matrix(self):
        """Return psi, units x modalities; made again only when psi or the units change."""
        if self.psi_cache is None:
            n = len(self.su_ids)
            self.psi_cache = np.stack([
                np.broadcast_to(self.psi[m], (n,)) if self.psi[m].size in (1, n)
                else np.zeros(n) for m in self.modalities], axis=1)
        return self.psi_cache

    # --- the tile ------------------------------------------------------------------------

    def set_tile(self, table, now, digest=None):
        """Take the active tile's table (checked: see check_tile), or None: a refused one."""
        self.pending['table'] = (table, None if table is None
                                 else array_digest(table) if digest is None else digest)
        self.complete_tile(now)

    def set_jacobian(self, jacobian, now, digest=None):
        """Take the active tile's Jacobians (units x 3 x dofs), or None: refused ones."""
        if jacobian is not None:
            check_jacobian_values(jacobian)
        self.pending['jacobian'] = (jacobian, None if jacobian is None else
                                    array_digest(jacobian) if digest is None else digest)
        self.complete_tile(now)

    def set_tile_info(self, info, now):
        """Take the active tile's info (wire.tile_message.parse_tile_info), or None: refused."""
        self.pending['info'] = info
        self.complete_tile(now)

    def complete_tile(self, now):
        """
        Make the pieces in hand the tile in force when they are one tile.

        The info names the digests of its table and of its Jacobians (a tile without
        them: none); pieces of different tiles (a table that came before its info) leave
        the last complete tile in force. The same tile again (the map server's 10 Hz)
        keeps what was made of it (the tile in our order: at 1260 x 50, milliseconds).
        """
        info, (table, table_digest), (jacobian, jacobian_digest) = (
            self.pending['info'], self.pending['table'], self.pending['jacobian'])
        if info is None or table is None or info['table_crc32'] != table_digest:
            return
        if info.get('jacobian'):
            if jacobian is None or info['jacobian_crc32'] != jacobian_digest:
                return
        else:
            jacobian = None
        self.tile_rx_s = now
        labels = (info['su_ids'], info['dof_names'])
        if self.tile_info is None or labels != (self.tile_info['su_ids'],
                                                self.tile_info['dof_names']):
            self.mapping = self.mapped = self.mapped_jacobian = None
        if self.tile is None or not np.array_equal(self.tile, table):
            self.tile, self.mapped = table, None
        if jacobian is None or self.jacobian is None or \
                not np.array_equal(self.jacobian, jacobian):
            self.jacobian, self.mapped_jacobian = jacobian, None
        if self.tile_info is None or info.get('index') != self.tile_info.get('index'):
            self.fallback_said = False
        self.tile_info = info

    def motion_problem(self, now):
        """
        Return why nothing may move now, (a template, its value), or None.

        On sim time the clock reads zero until its first message: no age of a frame or a
        tile can be told (each would be 0 s old for as long as no /clock came).
        """
        if self.sim_time and now <= 0.0:
            return 'no /clock yet (use_sim_time), no age can be told: no motion', None
        if self.tile is None or self.tile_info is None:
            return 'no tile: no motion', None
        if now - self.tile_rx_s > self.settings.tile_timeout_s:
            return 'the active tile is {} s old: no motion', now - self.tile_rx_s
        if self.tile.shape != (len(self.tile_info['su_ids']), len(self.tile_info['dof_names'])):
            return 'the active tile does not match its labels: no motion', None
        limit = self.settings.max_tile_distance_rad
        if self.tile_info['distance'] > limit:
            return (f'the nearest tile is {{}} rad away (limit {limit:.2f}): no motion',
                    self.tile_info['distance'])
        return None

    def say_problem(self, template, value):
        """Say why nothing moves: once as it begins, then every STATE_PERIOD_S."""
        warning = self.problem_warnings.get(template)
        if warning is None:
            warning = self.problem_warnings[template] = CountedWarning(
                self.logger, period_s=STATE_PERIOD_S, gap_s=STATE_GAP_S, digits=2)
        warning(template, value)

    # --- eqs. 7 and 8 --------------------------------------------------------------------

    def compute(self, now):
        """
        Return the target of the current reactions and the task (command order).

        The target is within the box of the joints' positions; ``output`` ramps toward it.
        """
        self.unit_reaction = reaction.superpose_unit_reactions(self.psi_matrix(),
                                                               self.rho_matrix)  # eq. 7
        task = self.fresh_task(now)
        touched = np.flatnonzero(self.unit_reaction)
        self.status_touched = touched
        self.status_now['limits'] = []
        if not len(touched) and task is None:
            self.box = None
            return self.settle('still')    # no unit reacts and no task: eq. 8 gives zero
        problem = self.motion_problem(now)
        if problem is not None:
            self.say_problem(*problem)
            template, value = problem
            return self.settle('stopping', template.format(
                '' if value is None else f'{value:.2f}').split(': no motion')[0])
        box = self.box = self.current_box(now)
        if box is None:
            return self.settle('stopping', self.status_now['why'])
        blind = None
        if task is not None and self.blind:
            # a unit that senses nothing cannot protect the arm where the task takes it:
            # the task stops (the touched units' reflex goes on)
            blind = f'stopped: units {self.blind} send no proximity (a blind skin)'
            self.input_warnings(f'task stopped: units {self.blind} send no proximity, the '
                                'skin could not protect the arm where the task takes it')
            task = None
        if not len(touched):
            if blind is not None:
                self.settle('stopping', f'units {self.blind} send no proximity')
                self.status_now['task'] = blind
                return self.zeros()
            target, kinds = bounded_command.passed_task(task, box)
            self.settle('task', limits=kinds, box=box)
            self.status_now['task'] = 'passed'
            return target
        # a task that stands still asks nothing the reflex must keep to: the reflex alone
        # (each touched unit straight along its normal, not the least motion that evades)
        shaping = task if task is not None and np.count_nonzero(task) else None
        target, kinds = self.command_for(self.unit_reaction, touched, shaping, box)
        self.settle('reflex and task' if task is not None else 'reflex', limits=kinds, box=box)
        if task is not None:
            self.status_now['task'] = 'shaped by the reflex'
        elif blind is not None:
            self.status_now['task'] = blind
        return target

    def command_for(self, unit_reaction, touched, task, box):
        """Return (the target, what bounded it) of unit reactions rho_i through the tile."""
        if self.settings.reaction == 'normal_dls':
            jacobian = self.tile_jacobian()
            if jacobian is not None:
                return bounded_command.normal_command(jacobian[touched], unit_reaction[touched],
                                                      box, task)
            if not self.fallback_said:
                self.fallback_said = True
                self.logger.warn('normal_dls: the active tile has no Jacobians (a map '
                                 'explored before tiles kept them: explore it again): eq. 8 '
                                 'instead')
        tile = self.mapped_tile()
        omega = reaction.map_to_joint_velocities(tile, unit_reaction)  # eq. 8
        omega = reaction.clamp_velocities(omega, self.limits.velocity)
        return bounded_command.lateral_command(omega, tile[touched], unit_reaction[touched],
                                               box, task)

    def settle(self, state, why='', limits=(), box=None):
        """Note the state of the command now (for status()); return zeros."""
        joints = []
        if box is not None and 'bound' in limits:
            joints = np.asarray(self.limits.names)[box.bounded].tolist()
        self.status_now.update(state=state, why=why, joints=joints, limits=sorted(limits))
        if state in ('still', 'stopping') and self.status_now['task'] in (
                'passed', 'shaped by the reflex'):
            self.status_now['task'] = 'stopped' if state == 'stopping' else 'none'
        return self.zeros()

    # --- the arm: its limits, its positions, a task -------------------------------------

    def command_limits(self):
        """
        Return the JointLimits of the command order, or None (said: no motion).

        Made again when the command order changes (a tile of other joints).
        """
        names = tuple(self.joints) if self.joints else tuple(
            self.joint_names.to_robot(n) for n in (self.tile_info or {}).get('dof_names', ()))
        if not names:
            return None
        if names != self.limits_names:
            self.limits_names, self.limits, self.limits_problem = names, None, None
            try:
                self.limits = self.limits_for(list(names))
            except ValueError as err:
                self.limits_problem = str(err)
                if self.limits_problem != self.limits_said:     # said once
                    self.logger.error(f'no motion: {err}')
                    self.limits_said = self.limits_problem
            if self.limits is not None and (self.ramp is None or len(self.ramp.velocity)
                                            != len(names)):
                self.ramp = bounded_command.Ramp(self.limits.acceleration, self.limits.jerk)
        return self.limits

    def set_joint_state(self, names, positions, now, wall=None):
        """Take a /joint_states message's positions by name (at now, wall time)."""
        if len(names) != len(positions):
            self.input_warnings(f'/joint_states with {len(names)} names and {len(positions)}'
                                ' positions ignored: no motion until a whole one comes')
            return
        self.positions = dict(zip(names, positions))
        self.positions_rx_s = time.monotonic() if wall is None else wall

    def current_box(self, now):
        """Return the velocity box at the joints' positions now, or None (said: no motion)."""
        limits = self.command_limits()
        if limits is None:
            self.status_now['why'] = self.limits_problem or 'no joint limits'
            return None
        # (wall time: the arm's driver goes silent in wall time, whatever the clock does)
        age = self.wall_now - self.positions_rx_s
        if self.positions is None or age > self.settings.joint_state_timeout_s:
            if np.isfinite(age):
                self.joint_state_warning('no /joint_states for {} s (wall time): no motion', age)
            else:
                self.joint_state_warning('no /joint_states yet: no motion')
            self.status_now['why'] = 'joint states stale'
            return None
        q = np.array([self.positions.get(n, np.nan) for n in limits.names], dtype=float)
        unknown = ~np.isfinite(q)
        if np.count_nonzero(unknown):
            self.input_warnings(f'/joint_states gives no position for '
                                f'{np.asarray(limits.names)[unknown].tolist()}: they do not move')
        return bounded_command.velocity_box(q, limits, self.settings.joint_limit_margin_rad)

    def set_task(self, values, now):
        """Take a task command (joint velocities, command order); refuse a bad one (said)."""
        values = np.asarray(values, dtype=float).reshape(-1)
        limits = self.command_limits()
        n = self.command_size()
        why = None
        if n == 0 or limits is None:
            why = 'the joints are not known yet (no tile)' if n == 0 else \
                (self.limits_problem or 'no joint limits')
        elif values.size != n:
            why = f'{values.size} values for the {n} joints {list(limits.names)}'
        elif np.count_nonzero(np.isfinite(values)) != n:
            why = f'NaN or infinite values {values.tolist()}'
        elif np.any(np.abs(values) > limits.velocity + 1e-9):
            over = np.abs(values) > limits.velocity + 1e-9
            why = (f'{np.asarray(limits.names)[over].tolist()} at '
                   f'{values[over].tolist()} rad/s, beyond their limits '
                   f'{limits.velocity[over].tolist()}')
        if why is not None:
            self.input_warnings(f'task command refused: {why}: the task stops')
            self.task, self.task_refused = None, why
            self.status_now['task'] = f'refused: {why}'
            return
        if self.task is None:
            self.task_began('task commands on ~/task_commands: they pass within the limits '
                            'while nothing is touched, and are shaped by the reflex while a '
                            'unit is')
        self.task, self.task_rx_s, self.task_refused = values, now, None

    def fresh_task(self, now):
        """Return the task command if it is fresh and the mixer reacts, else None (noted)."""
        if self.task is None:
            return None
        if now - self.task_rx_s > self.settings.task_timeout_s:
            self.input_warnings(f'task command older than {self.settings.task_timeout_s:g} s '
                                '(task_timeout_s): the task stops')
            self.task = None
            self.status_now['task'] = 'timed out'
            return None
        return self.task

    def stop(self, now, why):
        """Ramp to a stop, saying why (stale data, a stopped clock, ...); the command or None."""
        self.halted = why       # until a frame is reacted to again
        self.box = None
        self.settle('stopping', why)
        return self.output(self.zeros(), now, force=self.moving())

    def stopping(self, now):
        """Quiet: the ramp to a stop, while it lasts; then nothing (a task is ignored, said)."""
        if self.fresh_task(now) is not None:
            self.status_now['task'] = 'ignored: the mixer is quiet (exploring, or ~/react false)'
            self.input_warnings('task command ignored: the mixer is quiet (an exploration, or '
                                '~/react false), the arm stays still')
        if self.ramp is None or not self.ramp.moving():
            if self.status_now['state'] != 'quiet':
                self.settle('quiet', 'exploring, or ~/react false')
            return None
        self.box = None
        self.settle('stopping', 'quiet (~/react false or a lease)')
        return self.output(self.zeros(), now, force=True)

    def status(self):
        """Return what bounds the command now: a dict for ~/status."""
        status = dict(self.status_now)
        status['units'] = [self.su_ids[k] for k in self.status_touched
                           if self.su_ids is not None and k < len(self.su_ids)]
        return status

    def tile_jacobian(self):
        """
        Return the active tile's Jacobians (units x 3 x joints), or None if it has none.

        Units in /skin/units order, joints in command order.
        """
        info, jacobian = self.tile_info, self.jacobian
        if jacobian is None or jacobian.shape != (len(info['su_ids']), 3,
                                                  len(info['dof_names'])):
            return None
        if self.mapped_jacobian is None:
            self.mapped_jacobian = self.in_command_order(jacobian)
        return self.mapped_jacobian

    def mapped_tile(self):
        """
        Return the tile with its rows in /skin/units order and its columns in command order.

        Units the tile does not know and joints it does not have get zero weights; made
        again when a tile or the labels come (10 Hz), not on every frame.
        """
        if self.mapped is None:
            self.mapped = self.in_command_order(self.tile)
        return self.mapped

    def in_command_order(self, table):
        """
        Return a tile's table (tile units x ... x tile joints) in our order.

        Rows in /skin/units order, the last axis in command order; units the tile does
        not know and joints it lacks are zeros.
        """
        rows, columns = self.tile_mapping()
        tile_rows, tile_columns = np.flatnonzero(rows >= 0), np.flatnonzero(columns >= 0)
        by_column = np.zeros(table.shape[:-1] + (len(columns),))
        by_column[..., tile_columns] = table[..., columns[tile_columns]]
        mapped = np.zeros((len(self.su_ids),) + by_column.shape[1:])
        # add.at: a unit named twice in hostile labels sums, as eq. 8 would
        np.add.at(mapped, rows[tile_rows], by_column[tile_rows])
        return mapped

    def tile_mapping(self):
        """
        Return (skin row of each tile row, tile column of each command joint), -1: none.

        Computed when the unit list or the tile's labels change, not on every frame.
        """
        if self.mapping is None:
            row_of = {u: i for i, u in enumerate(self.su_ids)}
            names = self.tile_info['dof_names']
            column = {n: i for i, n in enumerate(names)}
            commanded = [self.joint_names.to_map(j) for j in self.joints] or names
            self.mapping = (
                np.array([row_of.get(u, -1) for u in self.tile_info['su_ids']], dtype=int),
                np.array([column.get(j, -1) for j in commanded], dtype=int))
            lacking = [j for j, c in zip(self.joints, self.mapping[1]) if c < 0]
            if lacking:
                # said once a tile's labels, not once a frame
                self.logger.warn(f'joints {lacking} are not in the tile, which has {names}: '
                                 f'they get zero velocity ({self.joint_names.describe()})')
        return self.mapping

    # --- what goes out --------------------------------------------------------------------

    def command_size(self):
        """Return how many joints a command has (command order, else the tile's)."""
        if self.joints:
            return len(self.joints)
        return len(self.tile_info['dof_names']) if self.tile_info else 0

    def zeros(self):
        """Return a zero command."""
        return np.zeros(self.command_size())

    def moving(self):
        """Return True when the last command sent moved the arm."""
        return self.last_command is not None and bool(np.count_nonzero(self.last_command))

    def output(self, target, now, force=False):
        """
        Return the command to publish now on the way to target (the ramp), or None.

        A command that stays at zero goes out at keepalive_period_s only (``force``: at
        once); one of no joint (no joints and no tile yet) never.
        """
        if target.size == 0:
            return None
        if self.ramp is None or len(self.ramp.velocity) != target.size:
            if self.command_limits() is None or self.ramp is None:
                return None     # no limits: nothing has moved, nothing moves
        idle = not (np.count_nonzero(target) or self.ramp.moving())
        if idle and not force and now - self.last_publish_s < self.settings.keepalive_period_s:
            return None
        command, kinds = self.ramp.step(target, self.box)
        self.ramping = not np.array_equal(command, target)
        if kinds:
            self.status_now['limits'] = sorted(set(self.status_now['limits']) | kinds)
        if np.count_nonzero(command) and self.status_now['state'] == 'still':
            self.status_now['state'] = 'stopping'
        self.last_publish_s, self.last_command = now, command
        return command

    # --- quiet and reacting ----------------------------------------------------------------

    @property
    def reacting(self):
        """Return True when the mixer commands the arm: react is on and no quiet lease runs."""
        return self.settings.react and self.quiet_until_s is None

    def fresh_baselines(self, now):
        """Forget what came before a quiet spell: no baseline for a jump or an age."""
        if self.su_ids:
            self.impact = self.impact_detector()
        self.rx_s.pop('accel', None)
        self.prox_rx_s = -math.inf
        self.branch_grace(now)

    def quiet(self, now, wall=None):
        """
        Begin or renew a quiet lease; return (the command to publish or None, renewed).

        The lease lasts quiet_lease_s of sim time and of wall time.
        """
        wall = self.wall_now = time.monotonic() if wall is None else wall
        renewed = self.quiet_until_s is not None
        command = self.output(self.zeros(), now, force=True) if self.reacting else None
        self.quiet_until_s = now + self.settings.quiet_lease_s
        self.quiet_until_wall_s = wall + self.settings.quiet_lease_s
        return command, renewed

    def react_again(self, now):
        """End a quiet lease, if one runs: react from now on."""
        if self.quiet_until_s is not None:
            self.fresh_baselines(now)
        self.quiet_until_s = self.quiet_until_wall_s = None

    def watchdog(self, now, hung_s, wall=None):
        """
        Look at the quiet lease and the reaction loop; return the command to publish or None.

        The lease lapses once it has passed in sim time and in wall time; a loop silent for
        ``hung_s`` while the arm moves stops it.
        """
        wall = self.wall_now = time.monotonic() if wall is None else wall
        if self.quiet_until_s is not None and now > self.quiet_until_s \
                and wall > self.quiet_until_wall_s:
            self.logger.warn(f'quiet lease lapsed: nobody asked for quiet in the last '
                             f'{self.settings.quiet_lease_s:g} s (the explorer gone?): '
                             'reacting again')
            self.quiet_until_s = self.quiet_until_wall_s = None
            self.fresh_baselines(now)
        if not self.reacting:
            return None
        if self.moving() and now - self.loop_alive_s > hung_s \
                and wall - self.loop_alive_wall_s > hung_s:
            # the last resort: the reaction loop itself has stopped going round (in sim
            # time and in wall time: a clock that jumps ahead is no hang)
            self.logger.error(f'the reaction loop has not run for {now - self.loop_alive_s:.2f}'
                              ' s: zero velocity')
            return self.output(self.zeros(), now, force=True)
        return None

    def time_jumped(self, now):
        """Start every age afresh: the clock went back (a bag played again)."""
        self.rx_s = {}
        self.fresh_baselines(now)
        self.tile_rx_s = self.last_publish_s = -math.inf
        self.went_round(now)
        if self.quiet_until_s is not None:
            self.quiet_until_s = now + self.settings.quiet_lease_s    # a lease of the new time
