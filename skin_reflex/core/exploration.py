"""
The exploration of a pose, free of ROS: the pattern played, the skin recorded, a tile out.

Each joint in turn (``sequential``, the paper's) plays the pattern (``core.pattern``)
while the skin's accelerometer frames and the joint states are recorded from ``pre_s``
before to ``post_s`` after it; eq. 6 (``paper_eq6``) or the regression turns the record
into the tile's column of lateral weights, and the regression into the column of the
units' Jacobians, which every tile keeps (``joint_column``); the frames at rest before
each pattern give the tile's ``gravity`` (``rest_gravity``). With ``simultaneous``
excitation every joint plays a pattern of its own at once, and one record gives every
column.

``Exploration`` runs this over a *port* to the arm and the skin that the node gives it
(``nodes/pose_explorer.py``): each step the procedure gives its command
(``port.command``) and asks for the next joint state (``port.next_tick``, which also takes
the skin frames that came), and the port records while a record runs. The procedure
keeps the rules:

- no skin frame for ``skin_timeout_s`` of sim time while a pattern plays: the arm stops;
  frames that come back within ``SKIN_RESUME_S`` of wall time replay the pattern, else
  the exploration aborts;
- a unit touched (proximity above ``touch_threshold_ticks``), a unit dead in over
  ``1 - MIN_FRAME_SHARE`` of a record's frames, fewer than ``MIN_FRAME_SHARE`` of a
  record's frames in the end: abort;
- the arm left on one command for over ``max_command_gap_s`` of sim time while a pattern
  plays (the explorer fell behind it: a busy machine): the arm stops and the pattern is
  played again once the explorer has kept up with the arm for ``ON_TIME_S`` (a busy
  spell outlasts a try or two). The arm keeps the old velocity meanwhile, or stops on
  its command timeout, and the jump back onto the pattern is an acceleration that eq. 6
  can take for the pattern's own: every sign of the joint's column flipped, and a touch
  moved the unit towards the hand;
- a record that its joint motion does not explain (the regression leaves over
  ``max_unexplained`` of what the motion should explain: frames that lagged the joint
  states beyond the regression's search, ``core.regression``) is played again,
  whichever the weight method: the eq. 6 weights of such a record may miss the pattern;
- a joint that does not come back to the pose within ``return_tolerance_rad`` is played
  again; each of these is played up to ``max_retries`` times more. A pattern's joint is
  held to the pattern's position as well as given its velocity (``tracking``), so that
  commands the arm ran for longer than a tick (the explorer or the mixer late) do not add
  up to a pose it does not come back to.

Where the arm stops while it moves (a pattern stopped half-way, a move aborted), it is
ramped to rest at the move's limits (``stop_from``, ``ramp_down``), never stepped.

It hands back the tile (``explore_pose``). ``settings`` holds the explorer's parameters
by their names, read when an exploration begins.
"""

import contextlib
import gc
import time

import numpy as np
from skin_reflex.core.bounded_command import MIN_PERIOD_S, Ramp, within_reach
from skin_reflex.core.names import EXCITATIONS, METHOD_REGRESSION, SIMULTANEOUS, WEIGHT_METHODS
from skin_reflex.core.pattern import ExplorationPattern, SIMULTANEOUS_EDGE_S, simultaneous_patterns
from skin_reflex.core.regression import MAX_LAG_S, regress_jacobians, regress_simultaneous
from skin_reflex.core.smmap import Tile
from skin_reflex.core.weights import lateral_weights
from skin_reflex.wire.progress import all_dofs_line, dof_line, moving_line, recorded_line

# a record needs this share of its frames; a unit missing from more of them is dead
MIN_FRAME_SHARE = 0.98
# how long (wall time) skin frames that stopped mid-pattern are waited for before the
# exploration aborts: a bridge starved of the CPU for a moment catches up well within it
SKIN_RESUME_S = 2.0
# how long (wall time) the last frames of a record are waited for
LAST_FRAMES_S = 10.0
# a record whose frames lagged its joint states this much says so (a busy machine)
LAG_SAID_S = 0.01
# a record that the regression's fit leaves more of its variance unexplained than this
# says so (``max_unexplained`` plays it again: bench/bench_lag.py, doc/benchmarks.md)
UNEXPLAINED_SAID = 0.05
HOLD_S = 0.2              # at the pose after each move, before the next pattern
# after the explorer fell behind the arm, the pattern is played again once it has kept
# up for this long (sim time), or after this long of wall time whatever it did
ON_TIME_S = 0.5
ON_TIME_WAIT_S = 10.0
MOVE_GAIN = 3.0           # the moves' P-controller, rad/s per rad
MOVE_TIMEOUT_S = 60.0     # sim time a move may take
# a move whose joints have not moved this far in this long (sim time) while commanded has
# stalled: the reflex mixer holds its task (no tile, stale data), or the arm does not answer
STALL_RAD, STALL_S = 1e-3, 1.0
REST_SHARE = 0.9          # of the frames before a pattern, those averaged for gravity
# a pattern's joint is held to the pattern's position as well as given its velocity (a
# P-controller, rad/s per rad, at most TRACK_MAX_RAD_S): a command that reaches the arm
# late runs on it for longer than its tick (a busy machine, the explorer and then the
# mixer), and what each leaves behind adds up; tracked, the joint comes back to the pose
TRACK_GAIN = 5.0
TRACK_MAX_RAD_S = 0.05


class ExplorationAborted(RuntimeError):
    """An exploration that had to stop; the message says why."""


class PatternInterrupted(ExplorationAborted):
    """A joint's pattern stopped half-way for a reason that has passed: play it again."""


class FellBehind(PatternInterrupted):
    """The explorer fell behind the arm while a pattern played: play it once it keeps up."""


def tracking(behind_rad):
    """Return the velocity added to a pattern's for a joint behind_rad short of it."""
    return min(max(TRACK_GAIN * float(behind_rad), -TRACK_MAX_RAD_S), TRACK_MAX_RAD_S)


def pattern_of(settings):
    """Return the pattern of the explorer's parameters, checked against its limits."""
    return ExplorationPattern(settings['amplitude_rad_s'], settings['frequency_hz'],
                              settings['duration_s'], settings['window']).check_limits(
        settings['max_velocity_rad_s'], settings['max_acceleration_rad_s2'])


def check_excitation(excitation, method):
    """Raise ValueError for an excitation the explorer cannot explore with."""
    if excitation not in EXCITATIONS:
        raise ValueError(f'excitation {excitation!r} is not one of {list(EXCITATIONS)}')
    if excitation == SIMULTANEOUS and method != METHOD_REGRESSION:
        raise ValueError(f'excitation simultaneous needs weight_method {METHOD_REGRESSION} '
                         f'(eq. 6 takes one joint at a time), not {method!r}')


def check_weight_method(method):
    """Raise ValueError unless method is one the explorer knows."""
    if method not in WEIGHT_METHODS:
        raise ValueError(f'weight_method {method!r} is not one of {list(WEIGHT_METHODS)}')


def record_motion(record, joints, accel, rate_hz):
    """
    Return (times, joint positions, accel) of a record on the skin frames' time base.

    The frames carry no stamps: they are taken to follow each other at ``rate_hz`` from
    the record's first joint state on. The joint states (stamped; under load some are
    skipped, the explorer taking the newest) are interpolated onto those times.
    """
    t_js = np.array([t for t, _, _ in record['js']])
    names = record['js'][0][1]
    columns = [names.index(j) for j in joints]
    q_js = np.array([[positions[c] for c in columns] for _, _, positions in record['js']])
    t = t_js[0] + np.arange(len(accel)) / rate_hz
    q = np.column_stack([np.interp(t, t_js, q_js[:, k]) for k in range(len(joints))])
    return t, q, accel


def fill_gaps(accel, su_ids, joint, max_gap_fraction=1.0 - MIN_FRAME_SHARE):
    """
    Return a record with its few NaN samples (a late frame) held from the one before.

    A unit missing from more than ``max_gap_fraction`` of the frames died: abort.
    """
    valid = np.isfinite(accel).all(axis=2)
    missing = 1.0 - valid.mean(axis=0)
    dead = [u for u, m in zip(su_ids, missing) if m > max_gap_fraction]
    if dead:
        raise ExplorationAborted(f'skin units {dead} died while exploring {joint} '
                                 f'(missing in {100 * missing.max():.0f} % of the frames)')
    filled = accel.copy()
    for n in range(len(filled)):
        gap = ~valid[n]
        if gap.any():
            filled[n, gap] = filled[n - 1, gap] if n else np.nanmean(accel[:, gap], axis=0)
    return filled


def rest_gravity(records, rest_frames):
    """
    Return each unit's mean acceleration (units x 3, m/s^2) over the rest of its records.

    ``records`` are the frames (frames x units x 3, gaps filled) of a pose's records,
    each of which begins with ``rest_frames`` frames of the arm at rest at the pose:
    what the accelerometers read there is the reaction to gravity alone.
    """
    # the last tenth left out: the pattern's first motion in frames a little early
    frames = int(REST_SHARE * rest_frames)
    rest = [accel[:frames] for accel in records if frames > 0]
    if not rest:
        raise ValueError('no frames at rest before the excitation')
    return np.concatenate(rest).mean(axis=0)


def joint_column(record, joints, d, accel, method, rate_hz, frequency_hz, noise_floor_m_s2):
    """
    Return (lateral weights, Jacobians or None, the regression or None) of joint d's record.

    The tile's columns. The Jacobian column by the regression, whichever the method: the
    tile keeps it beside the lateral weights, so that a map of the paper's weights serves
    normal_dls too. ``accel`` is the record's frames (gaps filled); the regression needs
    the record's joint states (``record['js']``; a record of None: eq. 6 alone, on the
    frames).
    """
    result = None
    if record is not None:
        result = regress_jacobians(*record_motion(record, joints, accel, rate_hz))
    if method == METHOD_REGRESSION:
        if result is None:
            raise ValueError('the regression needs the joint motion')
        lateral = result.lateral[:, d]
    else:
        lateral = lateral_weights(accel, rate_hz, frequency_hz,
                                  noise_floor_m_s2=noise_floor_m_s2).weights
    return lateral, None if result is None else result.jacobian[:, :, d], result


@contextlib.contextmanager
def collection_held_off():
    """Hold the cyclic garbage collector off (the whole process) for a with block."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def check_explained(result, what, max_unexplained):
    """Raise PatternInterrupted for a record its motion does not explain (a lag too long)."""
    if result.unexplained > max_unexplained:
        raise PatternInterrupted(
            f'{what}: the joint motion does not explain the skin frames (the fit leaves '
            f'{result.unexplained:.0%} of what it should explain, over max_unexplained '
            f'{max_unexplained:.0%}): frames that lagged the joint states by over '
            f'{1000 * MAX_LAG_S:.0f} ms (a busy machine?): the pattern is played again')


class Exploration:
    """Explores poses over a port to the arm and the skin; hands back each pose's tile."""

    def __init__(self, port, settings, joint_names, logger):
        """
        Explore over ``port``, with the explorer's ``settings`` (by parameter name).

        ``port`` has next_tick(timeout_s), command(velocities), frame_count(), su_ids(),
        begin_record(), recorded_frames(), end_record(frames), max_proximity(), idle(),
        last_stamp_s() and progress(text) (``nodes.pose_explorer_port``); ``joint_names``:
        the map's name of each robot joint (``core.joint_names``).
        """
        self.port, self.settings, self.joint_names = port, settings, joint_names
        self.logger = logger
        # the arm's own limits, {robot joint: (max acceleration or None, max jerk or None)}
        # of its joint_limits.yaml: the paper's pattern is checked against them first
        self.arm_limits = {}
        self.moves_s = 0.0         # sim time of the moves to the pose and the waits
        self.explored_pose = None

    def explore_pose(self, joints, label):
        """Explore the current pose; return (its Tile, the records of its joints)."""
        settings = self.settings
        su_ids = self.port.su_ids()
        if not su_ids:
            raise ExplorationAborted('no /skin/units: is the skin bridge running?')
        pattern = pattern_of(settings)
        method, excitation = settings['weight_method'], settings['excitation']
        try:
            check_weight_method(method)     # live: set since the start
            check_excitation(excitation, method)
            if excitation != SIMULTANEOUS:
                pattern.check_arm({j: self.arm_limits[j] for j in joints
                                   if j in self.arm_limits})
        except ValueError as err:
            raise ExplorationAborted(str(err)) from None
        # sim time from the arm's joint states: what a stray /clock says counts for nothing
        (started, q0), self.moves_s = self.port.next_tick(), 0.0
        pose = {j: q0[j] for j in joints}
        self.explored_pose = pose
        if excitation == SIMULTANEOUS:
            lateral, jacobian, gravity, records = self.explore_at_once(joints, pose, su_ids,
                                                                       label)
        else:
            lateral, jacobian, gravity, records = self.explore_in_turn(
                joints, pose, su_ids, label, pattern, method)
        # what the pose took, the moves back to it after each pattern excluded (issue #10)
        duration = max(self.port.last_stamp_s() - started - self.moves_s, 0.0)
        # the map's names: a map explored on one robot serves another (joint_name_map)
        tile = Tile(su_ids, [self.joint_names.to_map(j) for j in joints],
                    [pose[j] for j in joints], lateral, duration,
                    method=method, jacobian=jacobian, gravity=gravity)
        return tile, records

    def explore_at_once(self, joints, pose, su_ids, label):
        """Every joint at once, each at its own frequency: one record, every column."""
        settings = self.settings
        # within the explorer's acceleration and each joint's own (joint_limits_file)
        patterns = simultaneous_patterns(len(joints), settings['amplitude_rad_s'],
                                         self.move_ramp(joints).acceleration_limit)
        rate = settings['skin_rate_hz']

        def regress(record):
            accel = fill_gaps(self.union_record(record, su_ids), su_ids, 'every joint')
            result = regress_simultaneous(*record_motion(record, joints, accel, rate))
            check_explained(result, 'every joint', settings['max_unexplained'])
            return accel, result
        accel, result = self.play_until_back(
            joints, pose, dict(enumerate(patterns)), SIMULTANEOUS_EDGE_S, SIMULTANEOUS_EDGE_S,
            lambda attempt: all_dofs_line(label, len(joints), attempt), regress)
        self.say_lag(result, 'every joint')
        self.move_to(joints, pose)
        gravity = rest_gravity([accel], int(SIMULTANEOUS_EDGE_S * rate))
        return result.lateral, result.jacobian, gravity, {}

    def explore_in_turn(self, joints, pose, su_ids, label, pattern, method):
        """Each joint in turn, the paper's: a record and a column of the tile each."""
        settings = self.settings
        lateral = np.zeros((len(su_ids), len(joints)))
        jacobian = np.zeros((len(su_ids), 3, len(joints)))
        records, rest = {}, []
        for d, joint in enumerate(joints):
            def column(record, d=d, joint=joint):
                accel = fill_gaps(self.union_record(record, su_ids), su_ids, joint)
                weights, jacobians, result = joint_column(
                    record, joints, d, accel, method, settings['skin_rate_hz'],
                    pattern.frequency_hz, settings['noise_floor_m_s2'])
                check_explained(result, joint, settings['max_unexplained'])
                return record, accel, weights, jacobians, result
            record, accel, lateral[:, d], jacobian[:, :, d], result = self.play_until_back(
                joints, pose, {d: pattern}, settings['pre_s'], settings['post_s'],
                lambda attempt: dof_line(label, d, len(joints), joint, attempt), column)
            self.say_lag(result, joint)
            records[joint] = record
            rest.append(accel)
            self.move_to(joints, pose)
        gravity = rest_gravity(rest, int(settings['pre_s'] * settings['skin_rate_hz']))
        return lateral, jacobian, gravity, records

    def play_until_back(self, joints, pose, patterns, pre_s, post_s, line_of, evaluate):
        """
        Play patterns {joint index: pattern} once line_of(attempt) is out; return evaluate's.

        ``evaluate(record)`` turns the record into what the caller keeps, or raises
        PatternInterrupted for a record that cannot be used. A pattern the skin
        interrupted, one after which a joint did not come back to the pose, and one that
        evaluate refused are played again (max_retries times), then the exploration
        aborts.
        """
        retries, tolerance = self.settings['max_retries'], self.settings['return_tolerance_rad']
        for attempt in range(retries + 1):
            self.port.progress(line_of(attempt))
            try:
                # Python's cyclic collector scans every object of the process in one go,
                # long enough to leave the arm on one command (doc/benchmarks.md). Held off
                # while a pattern plays, it runs after, the arm still
                with collection_held_off():
                    record = self.play(joints, patterns, pre_s, post_s)
                # which frames it took: a recording of the session finds the same ones
                self.port.progress(recorded_line(line_of(attempt), record['accel']))
                back = {joints[d]: abs(record['q_end'][joints[d]] - pose[joints[d]])
                        for d in patterns}
                worst = max(back, key=back.get)
                if back[worst] > tolerance:
                    raise PatternInterrupted(
                        f'{worst} did not come back to the pose within {tolerance:g} rad '
                        f'(ended {back[worst]:.4f} rad from it)')
                return evaluate(record)
            except PatternInterrupted as err:
                failure = str(err)
                self.logger.warning(failure)
                self.move_to(joints, pose)
                if isinstance(err, FellBehind) and attempt < retries:
                    self.wait_until_on_time(joints)
        raise ExplorationAborted(f'{failure} ({retries + 1} tries)')

    def wait_until_on_time(self, joints):
        """
        Hold the arm still until the explorer keeps up with it again (a busy moment passed).

        On time: ``ON_TIME_S`` of sim time in which the arm never ran longer than
        ``max_command_gap_s`` on one command, as a pattern needs; waited for at most
        ``ON_TIME_WAIT_S`` of wall time, then the pattern is played anyway.
        """
        gap = self.settings['max_command_gap_s']
        started = time.monotonic()
        first = last = calm_since = self.port.next_tick()[0]
        while time.monotonic() - started < ON_TIME_WAIT_S:
            self.stop_arm(joints)
            t, _ = self.port.next_tick()
            if t - last > gap:
                calm_since = t
            last = t
            if t - calm_since >= ON_TIME_S:
                break
        self.moves_s += last - first     # no part of the pose's exploration, as the moves
        waited = time.monotonic() - started
        if waited > 2.0 * ON_TIME_S:
            self.logger.info(f'waited {waited:.1f} s for the explorer to keep up with the arm '
                             'before playing the pattern again')

    def union_record(self, record, su_ids):
        """Return a record's frames (frames x units x 3); abort if the units changed."""
        if record['accel'].shape[1] != len(su_ids):
            raise ExplorationAborted(
                f'the skin units changed while exploring ({len(su_ids)}, then '
                f'{record["accel"].shape[1]}): a skin branch came or went; explore again')
        return record['accel']

    def say_lag(self, result, what):
        if result.lag_s >= LAG_SAID_S or result.unexplained > UNEXPLAINED_SAID:
            self.logger.info(f'{what}: the skin frames were {1000 * result.lag_s:.0f} ms '
                             'behind the joint states (aligned; the fit leaves '
                             f'{result.unexplained:.1%} unexplained)')

    def play(self, joints, patterns, pre_s, post_s):
        """
        Play {joint index: pattern} with recording around it; return the record.

        Each pattern starts ``pre_s`` after the record does; the record ends ``post_s``
        after the longest: {'accel': frames x units x 3, 'js': [(stamp, names,
        positions)], 'command': [(t, velocities...)], 'q_end': {joint: position}}.
        """
        port, settings = self.port, self.settings
        peaks = {d: pattern.peak_velocity() for d, pattern in patterns.items()}
        port.begin_record()   # older frames are not part of the record
        commands = []
        t0, q0 = port.next_tick()
        t, q = t0, q0
        playing = (pre_s, pre_s + max(p.duration_s for p in patterns.values()))
        total = playing[1] + post_s
        velocity = previous = np.zeros(len(joints))
        reach = self.move_ramp(joints).acceleration_limit
        moving = ', '.join(joints[d] for d in patterns)
        last_frame_t, frames = t0, port.frame_count()
        while t - t0 < total:
            target = np.zeros(len(joints))
            for d, pattern in patterns.items():
                pattern_t, joint = t - t0 - pre_s, joints[d]
                tracked = float(pattern.velocity(pattern_t)) + tracking(
                    pattern.position(pattern_t) - (q[joint] - q0[joint]))
                # (never faster than the pattern itself, which passed the limits)
                target[d] = min(max(tracked, -peaks[d]), peaks[d])
            # the pattern by the clock, as far as the arm accepts after a stall
            previous, velocity = velocity, within_reach(velocity, target, reach)
            port.command(velocity)
            commands.append((t, *velocity[list(patterns)].tolist()))
            commanded_t = t
            t, q = port.next_tick()
            # the arm ran on that command until this one: too long while a pattern plays?
            if t - commanded_t > settings['max_command_gap_s'] and \
                    commanded_t - t0 < playing[1] and t - t0 > playing[0]:
                self.stop_from(joints, velocity)     # the arm held it: no acceleration left
                port.end_record(0)
                raise FellBehind(
                    f'the arm ran {1000 * (t - commanded_t):.0f} ms of sim time on one command '
                    f'while {moving} moved (max_command_gap_s '
                    f'{settings["max_command_gap_s"]:g}: the explorer fell behind the arm, a '
                    'busy machine?): the pattern is played again')
            if port.frame_count() > frames:
                last_frame_t, frames = t, port.frame_count()
            elif t - last_frame_t > settings['skin_timeout_s']:
                self.stop_from(joints, velocity, previous)
                port.end_record(0)
                stopped = (f'skin frames stopped: none for {t - last_frame_t:.2f} s of sim '
                           f'time while {moving} moved')
                if not self.frames_resume(joints, frames):
                    raise ExplorationAborted(f'{stopped}, nor in {SKIN_RESUME_S:g} s after')
                raise PatternInterrupted(f'{stopped}; they came back: the pattern is '
                                         'played again')
            units = self.touched_units()
            if units:
                self.stop_from(joints, velocity, previous)
                port.end_record(0)
                raise ExplorationAborted(f'units {units} were touched while exploring')
        # the pattern's velocity ends at zero, a joint's tracking not always: ramped
        self.stop_from(joints, velocity, previous)
        expected = int(round(total * settings['skin_rate_hz']))
        deadline = time.monotonic() + LAST_FRAMES_S
        while port.recorded_frames() < expected and time.monotonic() < deadline:
            port.idle()       # frames still on their way
        got = min(port.recorded_frames(), expected)
        record = port.end_record(got)
        if got < MIN_FRAME_SHARE * expected:
            raise ExplorationAborted(f'skin frames stopped: only {got} of {expected} in '
                                     f'{total:g} s (a skin_topic_decimation above 1 on '
                                     'the bridge?)')
        record['command'], record['q_end'] = commands, q
        return record

    def frames_resume(self, joints, frames):
        """Hold the arm still; return True if skin frames come within SKIN_RESUME_S."""
        deadline = time.monotonic() + SKIN_RESUME_S
        while time.monotonic() < deadline:
            self.stop_arm(joints)      # a command a tick: a sim in lockstep goes on
            self.port.next_tick()
            if self.port.frame_count() > frames:
                return True
        return False

    def stop_arm(self, joints):
        self.port.command(np.zeros(len(joints)))

    def move_to(self, joints, pose, timeout_s=MOVE_TIMEOUT_S):
        """
        Drive the joints to a pose ({name: position}) with a clamped P-controller.

        Its velocity changes by at most ``max_acceleration_rad_s2`` a second (or the
        arm's own limit, if lower) and within the arm's jerk limits, starting and stopping
        alike: the mixer's ramp (``core.bounded_command.Ramp``), which counts every
        command as the arm's period, so that a command sent after a stall is one the arm
        still accepts. A unit touched on the way (``touch_threshold_ticks``) stops
        the arm, ramped, and aborts the move saying which. The sim time it took, the hold
        at the pose included, adds to ``moves_s``.
        """
        settings = self.settings
        # (a move sent as the reflex mixer's task: no faster than the mixer passes a task)
        speed = min(settings['move_speed_rad_s'], self.port.speed_limit())
        tolerance = settings['move_tolerance_rad']
        ramp = self.move_ramp(joints)
        t0, q = self.port.next_tick()
        t = t0
        progress = (t0, np.array([q[j] for j in joints]))    # where and when it last moved
        while True:
            error = np.array([pose.get(j, q[j]) - q[j] for j in joints])
            there = np.max(np.abs(error)) < tolerance
            if there and not ramp.moving():
                break
            now_q = np.array([q[j] for j in joints])
            if np.max(np.abs(now_q - progress[1])) > STALL_RAD or not ramp.moving():
                progress = (t, now_q)
            elif t - progress[0] > STALL_S:
                self.ramp_down(ramp)
                raise ExplorationAborted(f'the arm did not move for {STALL_S:g} s while '
                                         f'commanded{self.port.why_still()}')
            units = self.touched_units()
            if units:
                self.ramp_down(ramp)
                raise ExplorationAborted(f'units {units} were touched on the way to the '
                                         'pose: the arm stopped there')
            goal = np.zeros(len(joints)) if there else np.clip(MOVE_GAIN * error, -speed, speed)
            self.port.command(ramp.step(goal)[0])
            t, q = self.port.next_tick()
            if t - t0 > timeout_s:
                self.ramp_down(ramp)
                raise ExplorationAborted(f'did not reach the pose in {timeout_s:g} s '
                                         f'(error {np.max(np.abs(error)):.3f} rad)')
        self.moves_s += self.hold(joints, HOLD_S) - t0

    def touched_units(self):
        """Return the units touched now (proximity above touch_threshold_ticks)."""
        touched = self.port.max_proximity()
        threshold = self.settings['touch_threshold_ticks']
        if touched is None or not np.nanmax(touched, initial=0.0) > threshold:
            return []
        return [u for u, p in zip(self.port.su_ids(), touched) if p > threshold]

    def move_ramp(self, joints):
        """Return the Ramp of a move: the explorer's acceleration, the arm's own limits."""
        acceleration = np.full(len(joints), float(self.settings['max_acceleration_rad_s2']))
        jerk = np.full(len(joints), np.inf)
        for k, joint in enumerate(joints):
            max_acceleration, max_jerk = self.arm_limits.get(joint, (None, None))
            if max_acceleration is not None:
                acceleration[k] = min(acceleration[k], max_acceleration)
            if max_jerk is not None:
                jerk[k] = max_jerk
        return Ramp(acceleration, jerk)

    def stop_from(self, joints, velocity, previous=None):
        """
        Stop the arm from the last command (velocity) at the move's limits, ramped.

        ``previous``: the command before it, a period earlier. The ramp goes on from the
        acceleration between the two, so that a jerk-limited arm's acceleration changes
        by no more than its jerk allows; None: the arm has held the last command (no
        acceleration left).
        """
        ramp = self.move_ramp(joints)
        ramp.velocity = np.array(velocity, dtype=float)
        if previous is not None:
            ramp.acceleration = (ramp.velocity - np.asarray(previous, dtype=float)) / MIN_PERIOD_S
        self.ramp_down(ramp)

    def ramp_down(self, ramp):
        """Bring the arm to a stop at the acceleration limit, a command a tick."""
        while ramp.moving():
            self.port.command(ramp.step(np.zeros_like(ramp.velocity))[0])
            self.port.next_tick()
        self.port.command(ramp.velocity)

    def hold(self, joints, duration_s):
        """Hold the joints still for duration_s of sim time; return the sim time then."""
        t0, _ = self.port.next_tick()
        t = t0
        while t - t0 < duration_s:
            self.stop_arm(joints)
            t, _ = self.port.next_tick()
        return t

    def explore_key_poses(self, joints, poses, set_activity=lambda text: None):
        """Move to each pose ({joint: position}, map or robot names) and explore it."""
        for n, pose in enumerate(poses, start=1):
            set_activity(f'exploring (pose {n}/{len(poses)})')
            pose = {self.joint_names.to_robot(j): v for j, v in pose.items()}
            unknown = sorted(set(pose) - set(joints))
            if unknown:
                raise ExplorationAborted(
                    f'pose {n} names unknown joints {unknown} (the robot has {list(joints)}): '
                    "the key poses are another robot's; set key_poses_file to poses of "
                    'this one (python -m skin_reflex params --robot ROBOT.urdf writes them)')
            self.port.progress(moving_line(n, len(poses)))
            self.move_to(joints, pose)
            yield n, self.explore_pose(joints, f'pose {n}/{len(poses)}')
