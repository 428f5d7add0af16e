"""
The exploration procedure (core/exploration.py), without ROS, over a port of the test's.

The port is an ideal arm of two joints (each joint's position the integral of its
commanded velocity) and a skin of three units whose accelerometers read what a known
Jacobian C says the joints' accelerations give, plus gravity and noise: the tile the
procedure hands back has C's Jacobians and w*'s signs. The rules around it: frames that
stop abort the exploration, a touch aborts it, an arm left on one command while a pattern
plays (a starved explorer) plays the pattern again once the explorer keeps up, frames
that lag the joint states are aligned or, beyond the search, played again, commands that
reach the arm late leave it back at the pose, and the garbage collector is held off while
a pattern plays.
"""

import contextlib
import gc
import logging

import numpy as np
import pytest
from skin_reflex.core.bounded_command import CommandCheck
from skin_reflex.core.compare import ideal_lateral
from skin_reflex.core.exploration import Exploration, ExplorationAborted
from skin_reflex.core.joint_names import JointNames
from skin_reflex.wire.joint_limits import JointLimits
from skin_reflex.wire.progress import parse_line, recorded_line, RecordedLine

JOINTS = ['j1', 'j2']
UNITS = [1, 2, 3]
# each unit's Jacobian in its own frame (3 x 2, m/rad)
C = np.array([[[0.2, 0.0], [0.0, 0.1], [-0.3, 0.0]],
              [[0.0, 0.3], [0.1, 0.0], [0.0, 0.25]],
              [[0.15, 0.1], [0.0, 0.0], [0.2, -0.3]]])
# what each unit's accelerometer reads at rest (m/s^2, its frame): gravity's reaction
GRAVITY = np.array([[0.0, 0.0, 9.81], [9.81, 0.0, 0.0], [0.0, -6.94, 6.94]])
DT = 0.001
# the pose_explorer's defaults (ros/parameters/tables.py), those the procedure reads
DEFAULTS = {'amplitude_rad_s': 0.4, 'frequency_hz': 2.0, 'duration_s': 0.5,
            'window': 'rectangular', 'weight_method': 'paper_eq6', 'excitation': 'sequential',
            'pre_s': 0.5, 'post_s': 0.5, 'max_velocity_rad_s': 1.0,
            'max_acceleration_rad_s2': 10.0, 'noise_floor_m_s2': 0.5,
            'return_tolerance_rad': 0.02, 'max_retries': 4, 'move_speed_rad_s': 0.4,
            'move_tolerance_rad': 0.003, 'touch_threshold_ticks': 350.0,
            'skin_rate_hz': 1000.0, 'skin_timeout_s': 0.25, 'max_command_gap_s': 0.03,
            'max_unexplained': 0.25}


class IdealArm:
    """The procedure's port: an arm that does what it is told, and a skin that feels it."""

    def __init__(self, seed=0):
        self.rng = np.random.default_rng(seed)
        self.t, self.q = 0.0, np.array([0.3, -0.5])
        self.velocity = self.previous = np.zeros(2)
        self.recording, self.frames, self.touched = None, 0, None
        self.frames_stop_at = None
        # every frame the skin sent, a second at rest before the first: a record's frames
        # begin record_lags.pop(0) frames before its first joint state (the bridge's
        # backlog when it began), none if the list is empty
        self.sent = [GRAVITY + self.rng.normal(0, 0.05, (3, 3)) for _ in range(1000)]
        self.record_lags = []
        self.collector_while_recording = set()
        self.stalls = []     # (sim time, how long): the explorer hears nothing meanwhile
        self.lines = []
        self.recorded = []

    def su_ids(self):
        return list(UNITS)

    def command(self, velocities):
        self.velocity = np.array(velocities, dtype=float)

    def next_tick(self, timeout_s=2.0):
        if self.recording is not None:
            self.collector_while_recording.add(gc.isenabled())
        if self.stalls and self.t >= self.stalls[0][0]:
            # the explorer starved: the arm goes on with the last command
            for _ in range(int(round(self.stalls.pop(0)[1] / DT))):
                self.step()
        self.step()
        return self.t, dict(zip(JOINTS, self.q.tolist()))

    def step(self):
        self.t += DT
        self.q = self.q + self.velocity * DT
        qdd = (self.velocity - self.previous) / DT
        self.previous = self.velocity
        if self.frames_stop_at is None or self.t < self.frames_stop_at:
            self.sent.append(C @ qdd + GRAVITY + self.rng.normal(0, 0.05, (3, 3)))
            self.frames += 1
        if self.recording is not None:
            self.recording['js'].append((self.t, list(JOINTS), self.q.tolist()))

    def frame_count(self):
        return self.frames

    def begin_record(self):
        lag = self.record_lags.pop(0) if self.record_lags else 0
        self.recording = {'first': len(self.sent) - lag, 'js': []}

    def recorded_frames(self):
        return len(self.sent) - self.recording['first']

    def end_record(self, frames):
        record, self.recording = self.recording, None
        if frames:
            first = record.pop('first')
            record['accel'] = np.stack(self.sent[first:first + frames])
        return record

    def max_proximity(self):
        return self.touched

    def why_still(self):
        return ''

    def speed_limit(self):
        return float('inf')

    def idle(self):
        pass

    def last_stamp_s(self):
        return self.t

    def progress(self, text):
        # the lines of the patterns as they begin; those of the records taken apart
        (self.recorded if isinstance(parse_line(text), RecordedLine) else self.lines).append(
            text)


def explore(arm, **changes):
    settings = dict(DEFAULTS, **changes)
    exploration = Exploration(arm, settings, JointNames(), logging.getLogger('test'))
    return exploration.explore_pose(JOINTS, 'pose')


@pytest.mark.parametrize('method', ['paper_eq6', 'regression'])
def test_an_exploration_gives_the_jacobians_and_the_signs_of_the_weights(method):
    arm = IdealArm()
    tile, records = explore(arm, weight_method=method)
    assert tile.dof_names == tuple(JOINTS) and tile.su_ids == tuple(UNITS)
    assert tile.method == method and list(records) == JOINTS
    np.testing.assert_allclose(tile.pose, [0.3, -0.5], atol=0.003)
    # the regression's Jacobians, whatever the weights' method
    np.testing.assert_allclose(tile.jacobian, C, atol=0.02)
    ideal = np.array([ideal_lateral(c) for c in C])
    strong = np.abs(ideal) >= 0.1
    assert np.all(np.sign(tile.lateral[strong]) == np.sign(ideal[strong])), tile.lateral
    assert arm.lines == ['pose: dof 1/2 j1', 'pose: dof 2/2 j2']
    # each record said once taken, by its first frame: what a recording finds it by
    assert arm.recorded == [recorded_line(line, records[joint]['accel'])
                            for line, joint in zip(arm.lines, JOINTS)]
    # the rest before each pattern: what the units read of gravity
    np.testing.assert_allclose(tile.gravity, GRAVITY, atol=0.01)
    # a pattern's sim time, the moves back to the pose left out: 2 x 1.5 s, and a little
    assert 3.0 <= tile.duration_s < 3.2


def test_simultaneous_excitation_gives_every_column_from_one_record():
    arm = IdealArm()
    tile, records = explore(arm, weight_method='regression', excitation='simultaneous')
    assert records == {} and arm.lines == ['pose: all 2 dofs at once']
    np.testing.assert_allclose(tile.jacobian, C, atol=0.03)
    # from the 0.1 s at rest before the patterns: noise of 0.05 m/s^2 / sqrt(90)
    np.testing.assert_allclose(tile.gravity, GRAVITY, atol=0.03)


def test_an_arm_left_on_one_command_while_a_pattern_plays_plays_it_again():
    """
    A starved explorer: the arm held the command 80 ms near the end of j1's pattern.

    The jump back onto the pattern is what eq. 6 read as the pattern's own motion (CI:
    a joint's column of signs flipped, and a touch moved the unit towards the hand).
    """
    arm = IdealArm()
    arm.stalls = [(0.5 + 0.42, 0.08)]   # j1's record begins at once, its pattern 0.5 s in
    tile, _ = explore(arm)
    ideal = np.array([ideal_lateral(c) for c in C])
    strong = np.abs(ideal) >= 0.1
    # (kept, j1's column came out with every sign flipped)
    assert np.all(np.sign(tile.lateral[strong]) == np.sign(ideal[strong])), tile.lateral
    assert arm.lines == ['pose: dof 1/2 j1', 'pose: dof 1/2 j1 (retry 1)', 'pose: dof 2/2 j2']
    # a hold within max_command_gap_s is no gap; nor is one before the pattern plays
    arm = IdealArm()
    arm.stalls = [(0.2, 0.2), (0.5 + 0.3, 0.02)]
    explore(arm)
    assert arm.lines == ['pose: dof 1/2 j1', 'pose: dof 2/2 j2']


def test_after_falling_behind_the_pattern_is_played_again_once_the_explorer_keeps_up():
    """
    A busy spell: after j1's pattern fell behind, 40 ms holds every 100 ms for 8 s.

    Played again at once, every try fell behind as well, and the exploration aborted
    after five (CI: two systems exploring at once on a slow host); held at the pose until
    the holds are over, the second try is the last.
    """
    arm = IdealArm()
    arm.stalls = [(0.5 + 0.42, 0.08)] + [(1.0 + 0.1 * k, 0.04) for k in range(80)]
    tile, _ = explore(arm)
    assert arm.lines == ['pose: dof 1/2 j1', 'pose: dof 1/2 j1 (retry 1)', 'pose: dof 2/2 j2']
    ideal = np.array([ideal_lateral(c) for c in C])
    strong = np.abs(ideal) >= 0.1
    assert np.all(np.sign(tile.lateral[strong]) == np.sign(ideal[strong])), tile.lateral


def test_the_garbage_collector_is_held_off_while_a_pattern_plays():
    """A full collection held the explorer 110 ms, the arm on one command (a replay)."""
    arm = IdealArm()
    assert gc.isenabled()
    explore(arm)
    assert arm.collector_while_recording == {False}
    assert gc.isenabled()


class LateArm(IdealArm):
    """An arm the explorer hears late now and then: a busy machine, within the gap."""

    def __init__(self, seed, share=0.05, hold_s=0.025):
        super().__init__(seed)
        self.share, self.hold_ticks = share, int(round(hold_s / DT))

    def next_tick(self, timeout_s=2.0):
        if self.rng.random() < self.share:
            for _ in range(int(self.rng.integers(1, self.hold_ticks + 1))):
                self.step()     # on the last command meanwhile
        return super().next_tick(timeout_s)


@pytest.mark.parametrize('excitation, method', [('sequential', 'paper_eq6'),
                                                ('simultaneous', 'regression')])
def test_commands_that_reach_the_arm_late_leave_the_joints_back_at_the_pose(
        excitation, method):
    """
    One tick in twenty the arm runs up to 25 ms on a command, under max_command_gap_s.

    CI: after an exploration of every joint at once on a busy machine, a joint ended
    0.021-0.032 rad from the pose in each of five tries (return_tolerance_rad 0.02), and
    the exploration aborted; by velocity alone, what each late command leaves adds up.
    Held to the pattern's position too, each joint comes back within a quarter of that,
    at the first try.
    """
    for seed in range(6):
        arm = LateArm(seed)
        explore(arm, excitation=excitation, weight_method=method, return_tolerance_rad=0.005,
                max_retries=0)


def test_frames_that_stop_for_good_abort_the_exploration():
    arm = IdealArm()
    arm.frames_stop_at = 0.8          # mid-pattern of the first joint
    with pytest.raises(ExplorationAborted, match='skin frames stopped: none for'):
        explore(arm)


def test_a_touched_unit_aborts_the_exploration():
    arm = IdealArm()
    arm.touched = np.array([30.0, 400.0, 30.0])
    with pytest.raises(ExplorationAborted, match=r'units \[2\] were touched'):
        explore(arm)


@pytest.mark.parametrize('method', ['paper_eq6', 'regression'])
def test_frames_that_lag_the_joint_states_are_aligned_or_the_pattern_played_again(method):
    """
    The skin bridge's backlog: a record's frames begin before its first joint state.

    CI: frames over 100 ms late (the regression's search went that far) gave a tile
    103 % off the URDF's Jacobians. Up to MAX_LAG_S they are aligned; beyond it the
    motion explains nothing of them, and the pattern is played again.
    """
    ideal = np.array([ideal_lateral(c) for c in C])
    strong = np.abs(ideal) >= 0.1
    arm = IdealArm()
    arm.record_lags = [250, 380]
    tile, _ = explore(arm, weight_method=method)
    assert arm.lines == ['pose: dof 1/2 j1', 'pose: dof 2/2 j2']
    np.testing.assert_allclose(tile.jacobian, C, atol=0.02)
    assert np.all(np.sign(tile.lateral[strong]) == np.sign(ideal[strong])), tile.lateral
    arm = IdealArm()
    arm.record_lags = [600, 0, 450]
    tile, _ = explore(arm, weight_method=method)
    assert arm.lines == ['pose: dof 1/2 j1', 'pose: dof 1/2 j1 (retry 1)', 'pose: dof 2/2 j2',
                         'pose: dof 2/2 j2 (retry 1)']
    np.testing.assert_allclose(tile.jacobian, C, atol=0.02)
    assert np.all(np.sign(tile.lateral[strong]) == np.sign(ideal[strong])), tile.lateral


def test_a_record_lagging_beyond_the_search_every_time_aborts_the_exploration():
    arm = IdealArm()
    arm.record_lags = [700] * 5
    with pytest.raises(ExplorationAborted, match=r'j1: the joint motion does not explain '
                                                 r'the skin frames .* \(5 tries\)'):
        explore(arm, weight_method='regression')
    # max_unexplained 1 keeps every record, as it was before the check
    arm = IdealArm()
    arm.record_lags = [700] * 5
    explore(arm, weight_method='regression', max_unexplained=1.0)
    assert arm.lines == ['pose: dof 1/2 j1', 'pose: dof 2/2 j2']


class RecordingArm(IdealArm):
    """The ideal arm, keeping every command with its sim time; touched from touch_at_s."""

    def __init__(self, touch_at_s=None):
        super().__init__()
        self.commands, self.touch_at_s = [], touch_at_s

    def command(self, velocities):
        super().command(velocities)
        self.commands.append((self.t, self.velocity.copy()))

    def max_proximity(self):
        touched = self.touch_at_s is not None and self.t >= self.touch_at_s
        return np.array([0.0, 900.0, 0.0]) if touched else None


def move(arm, pose):
    exploration = Exploration(arm, DEFAULTS, JointNames(), logging.getLogger('test'))
    exploration.move_to(JOINTS, dict(zip(JOINTS, pose)))


def steps(arm):
    velocities = np.array([v for _, v in arm.commands])
    return np.abs(np.diff(np.vstack([np.zeros(2), velocities]), axis=0))


def refused(arm, jerk=np.inf, upto=None):
    """Return what a real arm's check (CommandCheck) finds in the commands (upto), by sim time."""
    inf = np.full(2, np.inf)
    check = CommandCheck(JointLimits(tuple(JOINTS), -inf, inf, inf,
                                     np.full(2, DEFAULTS['max_acceleration_rad_s2']),
                                     np.full(2, jerk)))
    broken = set()
    for t, velocity in arm.commands[:upto]:
        broken |= check.check(velocity, t, np.zeros(2))
    return broken


class KnockedArm(RecordingArm):
    """The ideal arm, j1 knocked knock_rad off its way at knock_at_s (once)."""

    def __init__(self, knock_at_s, knock_rad):
        super().__init__()
        self.knock_at_s, self.knock_rad = knock_at_s, knock_rad

    def step(self):
        super().step()
        if self.knock_at_s is not None and self.t >= self.knock_at_s:
            self.q[0] += self.knock_rad
            self.knock_at_s = None


def test_a_joint_knocked_off_its_pattern_is_tracked_back_and_stopped_in_a_ramp():
    """
    j1 knocked 30 mrad off 0.2 s before its record ends (its pattern ended 0.3 s before).

    Tracked back at most TRACK_MAX_RAD_S, it is still on its way when the record ends,
    and the stop after it is a ramp within the arm's acceleration: a step from there to
    zero was one the arm refuses (kuka_sim: "a command broke the acceleration limits").
    Knocked back near the pattern's peak, it is tracked no faster than the pattern goes,
    whose peak passed the limits.
    """
    arm = KnockedArm(1.3, 0.03)
    explore(arm)
    assert refused(arm) == set()
    assert arm.lines == ['pose: dof 1/2 j1', 'pose: dof 1/2 j1 (retry 1)', 'pose: dof 2/2 j2']
    # knocked back as the pattern nears its peak: tracked, never faster than the pattern
    arm = KnockedArm(0.6, -0.03)
    explore(arm)
    assert refused(arm) == set()
    assert max(np.max(np.abs(v)) for t, v in arm.commands if t < 1.5) <= 0.4


class TouchedArm(RecordingArm):
    """Unit 2 touched from touch_at_s, as the explorer reads the skin while a pattern plays."""

    def max_proximity(self):
        touched = self.touch_at_s is not None and self.t >= self.touch_at_s
        return np.array([30.0, 900.0 if touched else 30.0, 30.0])


@pytest.mark.parametrize('why, stop_s', [('touched', 0.72), ('fell behind', 0.72),
                                         ('frames stopped', 0.8)])
def test_a_pattern_stopped_half_way_ramps_the_arm_to_a_stop(why, stop_s):
    # mid-pattern of j1 (its pattern plays 0.5 to 1.0 s of its record): the arm is at
    # speed, and is brought to rest at the acceleration limit, not by a step to zero
    arm = TouchedArm(touch_at_s=stop_s if why == 'touched' else None)
    if why == 'fell behind':
        arm.stalls = [(stop_s, 0.08)]
    if why == 'frames stopped':
        arm.frames_stop_at = stop_s - DEFAULTS['skin_timeout_s']
    with contextlib.suppress(ExplorationAborted):
        explore(arm)
    t = np.array([t for t, _ in arm.commands])
    stop = np.flatnonzero(t >= stop_s)[0]
    assert np.abs(arm.commands[stop][1]).max() > 0.1     # at speed when it came
    assert steps(arm)[:stop + 200].max() <= DEFAULTS['max_acceleration_rad_s2'] * DT + 1e-9


@pytest.mark.parametrize('why, stop_s', [('touched', 0.62), ('touched', 0.72),
                                         ('frames stopped', 0.8)])
def test_a_pattern_stopped_half_way_on_a_jerk_limited_arm_keeps_its_jerk(why, stop_s):
    # a Hann pattern (its jerk within the arm's) stopped while j1 accelerates or slows:
    # the stop goes on from the pattern's acceleration, which comes down at the jerk
    # limit, not in a step from the pattern's acceleration to the ramp's
    jerk = 400.0
    arm = TouchedArm(touch_at_s=stop_s if why == 'touched' else None)
    if why == 'frames stopped':
        arm.frames_stop_at = stop_s - DEFAULTS['skin_timeout_s']
    settings = dict(DEFAULTS, window='hann')
    exploration = Exploration(arm, settings, JointNames(), logging.getLogger('test'))
    exploration.arm_limits = {j: (DEFAULTS['max_acceleration_rad_s2'], jerk) for j in JOINTS}
    with contextlib.suppress(ExplorationAborted):
        exploration.explore_pose(JOINTS, 'pose')
    t = np.array([t for t, _ in arm.commands])
    stop = np.flatnonzero(t >= stop_s)[0]
    assert np.abs(arm.commands[stop][1]).max() > 0.1     # at speed when it came
    # the pattern, its stop, and the arm at rest after it (frames stopped: the arm is
    # then held still, a command a tick, for as long as it waits for them)
    upto = min(stop + 300, len(arm.commands))
    assert not refused(arm, jerk=jerk, upto=upto)
    assert not np.any(arm.commands[upto - 1][1])


def test_a_pattern_after_a_short_stall_catches_up_within_what_the_arm_accepts():
    # 20 ms (within max_command_gap_s) on one command while j1's pattern plays near its
    # peak speed: the pattern by the clock is 0.1 rad/s on, a step the arm refuses; the
    # command catches up at the acceleration limit, a period's worth a command
    arm = RecordingArm()
    arm.stalls = [(0.5 + 0.3, 0.02)]
    tile, _ = explore(arm)
    assert not arm.stalls and arm.lines == ['pose: dof 1/2 j1', 'pose: dof 2/2 j2']
    assert steps(arm).max() <= DEFAULTS['max_acceleration_rad_s2'] * DT + 1e-9
    assert not refused(arm)
    ideal = np.array([ideal_lateral(c) for c in C])
    strong = np.abs(ideal) >= 0.1
    assert np.all(np.sign(tile.lateral[strong]) == np.sign(ideal[strong])), tile.lateral


def test_a_move_starts_and_stops_at_the_acceleration_limit():
    arm = RecordingArm()
    move(arm, [1.0, -1.2])
    np.testing.assert_allclose(arm.q, [1.0, -1.2], atol=DEFAULTS['move_tolerance_rad'])
    limit = DEFAULTS['max_acceleration_rad_s2'] * DT
    assert steps(arm).max() <= limit + 1e-9
    peak = max(np.abs(v).max() for _, v in arm.commands)
    assert peak == pytest.approx(DEFAULTS['move_speed_rad_s'])
    assert not np.any(arm.commands[-1][1])      # it ends at rest


def test_a_move_after_a_stall_changes_its_command_no_more_than_the_arm_accepts():
    # the explorer starved for 40 ms while the arm sped up: the arm holds the last command
    # meanwhile, and the next one may change it by one period's acceleration, no more
    arm = RecordingArm()
    arm.stalls = [(0.02, 0.04), (0.3, 0.05)]
    move(arm, [1.0, -1.2])
    np.testing.assert_allclose(arm.q, [1.0, -1.2], atol=DEFAULTS['move_tolerance_rad'])
    assert not arm.stalls                        # both stalls came
    assert steps(arm).max() <= DEFAULTS['max_acceleration_rad_s2'] * DT + 1e-9
    assert not refused(arm)


def test_every_joint_at_once_keeps_each_joints_own_acceleration_limit():
    arm = RecordingArm()
    settings = dict(DEFAULTS, weight_method='regression', excitation='simultaneous')
    exploration = Exploration(arm, settings, JointNames(), logging.getLogger('test'))
    exploration.arm_limits = {'j1': (2.0, None)}
    exploration.explore_pose(JOINTS, 'pose')
    acceleration = np.abs(np.diff(np.vstack([np.zeros(2)] + [v for _, v in arm.commands]),
                                  axis=0)) / DT
    # j1's pattern is made for its limit (98 % of it at its peak) and played as it is, not
    # one made for 10 rad/s^2 cut down at the limit (which leaves the joint short of its
    # pose: the pattern is played again)
    assert acceleration[:, 0].max() <= 0.99 * 2.0
    assert 2.0 < acceleration[:, 1].max() <= DEFAULTS['max_acceleration_rad_s2'] + 1e-9


def test_a_move_keeps_the_arms_own_acceleration_and_jerk_limits():
    arm = RecordingArm()
    exploration = Exploration(arm, DEFAULTS, JointNames(), logging.getLogger('test'))
    exploration.arm_limits = {'j1': (2.0, 100.0), 'j2': (None, None)}
    exploration.move_to(JOINTS, {'j1': 0.8, 'j2': -0.9})
    np.testing.assert_allclose(arm.q, [0.8, -0.9], atol=DEFAULTS['move_tolerance_rad'])
    acceleration = np.diff(np.vstack([np.zeros(2)] + [v for _, v in arm.commands]),
                           axis=0) / DT
    assert np.abs(acceleration[:, 0]).max() <= 2.0 + 1e-9
    assert np.abs(acceleration[:, 1]).max() <= DEFAULTS['max_acceleration_rad_s2'] + 1e-9
    assert np.abs(np.diff(acceleration[:, 0])).max() / DT <= 100.0 * 1.05
    assert not np.any(arm.commands[-1][1])


def test_a_touch_on_the_way_stops_the_arm_ramped_and_says_which_unit():
    arm = RecordingArm(touch_at_s=0.5)
    with pytest.raises(ExplorationAborted, match=r'units \[2\] were touched on the way'):
        move(arm, [1.0, -1.2])
    limit = DEFAULTS['max_acceleration_rad_s2'] * DT
    assert steps(arm).max() <= limit + 1e-9
    assert not np.any(arm.commands[-1][1])
    assert abs(arm.q[0] - 1.0) > 0.3             # it stopped on the way, not at the pose


class HeldArm(RecordingArm):
    """An arm whose commands go to a reflex mixer that holds them (no tile there)."""

    def command(self, velocities):
        super().command(velocities)
        self.velocity = np.zeros(2)

    def why_still(self):
        return ' (stopping: no tile)'


def test_a_move_the_arm_does_not_follow_stops_and_says_why():
    arm = HeldArm()
    with pytest.raises(ExplorationAborted, match=r'did not move for 1 s while commanded '
                                                 r'\(stopping: no tile\)'):
        move(arm, [1.0, -1.2])
    assert arm.t < 2.0          # not the whole move's timeout
