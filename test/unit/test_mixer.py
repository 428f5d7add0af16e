"""
The reflex mixer's procedure (core/mixer.py), without ROS: frames, tile and psi in, commands out.

The same rules the reflex_mixer node is tested for over DDS (test/node), here with the
clock in the test's hand: eqs. 7 and 8, the clamp, the safety rules (no tile, a tile too
far or too old, stale frames, a clock that stopped) and the quiet lease.
"""

import time

import numpy as np
import pytest
from skin_reflex.core.joint_names import JointNames
from skin_reflex.core.mixer import (check_psi, check_tile, CLOCK_STOP_WALL_S, Mixer, MODALITIES,
                                    SKIN_GONE_S)
from skin_reflex.wire.joint_limits import JointLimits
from skin_reflex.wire.tile_message import tile_identity

UNITS = [1, 2, 3]
JOINTS = ['j1', 'j2']
TILE = np.array([[0.5, -0.25], [-1.0, 0.75], [0.0, 0.1]])
INFO = {'index': 0, 'distance': 0.0, 'su_ids': UNITS, 'dof_names': JOINTS,
        **tile_identity(TILE)}
JACOBIAN = np.array([[[0.25, -0.125], [0.0, 0.5], [-0.5, 0.25]]] * 3)


class Settings(dict):
    """The mixer's parameters by name, as the node's Settings gives them."""

    __getattr__ = dict.__getitem__

    def __setattr__(self, name, value):
        self[name] = value


# the reflex_mixer's defaults (ros/parameters/tables.py), those the procedure reads
DEFAULTS = {'max_velocity_rad_s': 0.5, 'proximity_threshold_ticks': 350.0,
            'proximity_mode': 'switch', 'reaction': 'lateral_eq8', 'stale_timeout_s': 0.02,
            'tile_timeout_s': 0.5, 'max_tile_distance_rad': 0.6, 'keepalive_period_s': 0.05,
            'skin_rate_hz': 1000.0, 'clock_rate_hz': 100.0, 'react': True,
            'quiet_lease_s': 1.0, 'chill_threshold_k': 1.0, 'impact_threshold_m_s2': 40.0,
            'chill_max_s': 3.0, 'impact_max_s': 2.0, 'joint_limit_margin_rad': 0.1,
            'task_timeout_s': 0.1, 'joint_state_timeout_s': 0.1}
# joints far from their bounds, an acceleration that makes every ramp one step: eqs. 7-8
# and the safety rules alone (test_bounded_command.py and the tests below of the ramp
# have the limits)
STEP_ACCELERATION = 1e9


def wide_limits(joints, acceleration=STEP_ACCELERATION, velocity=0.5):
    """Return JointLimits of joints: bounds +-10 rad, a velocity, an acceleration."""
    n = len(joints)
    return JointLimits(tuple(joints), np.full(n, -10.0), np.full(n, 10.0),
                       np.full(n, velocity), np.full(n, float(acceleration)),
                       np.full(n, np.inf))


class Lines:
    """A logger that keeps its lines."""

    def __init__(self):
        self.lines = []

    def warn(self, text):
        self.lines.append(text)

    info = error = warning = warn


def make_mixer(**changes):
    """Return (mixer, logger) with the node's defaults, a tile of TILE, sim time 10 s."""
    settings = Settings(DEFAULTS, stale_timeout_s=0.5, **changes)
    logger = Lines()
    mixer = Mixer(settings, MODALITIES, {m: [0.4] for m in MODALITIES}, JOINTS, JointNames(),
                  logger)
    mixer.limits_for = wide_limits
    mixer.set_units(UNITS, [''], 10.0)
    mixer.set_tile_info(dict(INFO), 10.0)
    mixer.set_tile(TILE, 10.0)
    return mixer, logger


@pytest.fixture(autouse=True)
def booted_a_moment_ago(monkeypatch):
    """
    Run each test on the monotonic clock of a machine booted 30 s ago, as CI's may be.

    The tests give wall times of about 100 s. A call that took the machine's clock instead
    (its default) among them would read as 70 s before them on such a machine, and in the
    future on one up for a day: an age that one of them shows and the other hides.
    """
    offset = time.monotonic() - 30.0
    real = time.monotonic
    monkeypatch.setattr(time, 'monotonic', lambda: real() - offset)


def with_jacobian(info, jacobian, table=TILE):
    """Return a tile info of a table and its Jacobians."""
    return dict(info, jacobian=True, **tile_identity(table, jacobian))


def frame(mixer, prox, now, wall=None):
    """
    Return the command of a proximity frame at now (the only branch heard then).

    Its joint state comes at the frame's wall time: one wall clock a frame, the test's or
    the machine's, never the two mixed.
    """
    mixer.heard('', now)
    mixer.set_joint_state(JOINTS, [0.0] * len(JOINTS), now, wall=wall)
    return mixer.react(np.array(prox, dtype=float), now, wall=wall)


def test_a_touched_unit_gives_psi_times_its_tile_row_and_two_sum():
    mixer, _ = make_mixer()
    np.testing.assert_allclose(frame(mixer, [400, 0, 0], 10.0), 0.4 * TILE[0])   # eqs. 7, 8
    np.testing.assert_allclose(frame(mixer, [400, 0, 1000], 10.001),
                               0.4 * (TILE[0] + TILE[2]))


def test_a_command_is_scaled_as_a_whole_into_the_velocity_limit():
    mixer, _ = make_mixer()
    mixer.set_psi('proximity', [0.4, 1.0, 0.4])
    # TILE[1] + 0.4 TILE[2] = [-1.0, 0.79]: into 0.5 rad/s, its direction kept
    np.testing.assert_allclose(frame(mixer, [0, 400, 400], 10.0), [-0.5, 0.395])


def test_inhibit_and_invert_keep_the_gain_for_activate():
    mixer, _ = make_mixer()
    mixer.set_psi('proximity', mixer.psi_for('proximity', 'invert'))
    np.testing.assert_allclose(frame(mixer, [400, 0, 0], 10.0), -0.4 * TILE[0])
    mixer.set_psi('proximity', mixer.psi_for('proximity', 'inhibit'))
    assert not np.any(frame(mixer, [400, 0, 0], 10.1))
    mixer.set_psi('proximity', mixer.psi_for('proximity', 'activate'))
    np.testing.assert_allclose(frame(mixer, [400, 0, 0], 10.2), 0.4 * TILE[0])


def test_no_tile_a_far_tile_and_an_old_tile_give_no_motion_and_say_why():
    mixer, logger = make_mixer()
    mixer.set_tile_info(dict(INFO, distance=0.7), 10.0)
    assert not np.any(frame(mixer, [400, 0, 0], 10.0))
    assert 'the nearest tile is 0.70 rad away (limit 0.60): no motion' in logger.lines
    mixer.set_tile_info(dict(INFO), 10.0)
    assert not np.any(frame(mixer, [400, 0, 0], 11.0))          # 1 s old, timeout 0.5 s
    assert any('the active tile is 1.00 s old' in line for line in logger.lines)
    mixer.set_tile(None, 11.0)           # a refused table completes no tile
    assert not np.any(frame(mixer, [400, 0, 0], 11.0))
    empty, logger = make_mixer()
    empty.tile = None
    assert not np.any(frame(empty, [400, 0, 0], 10.0))
    assert 'no tile: no motion' in logger.lines


def test_stale_frames_stop_the_arm_and_the_keepalive_repeats_zero():
    mixer, _ = make_mixer()
    assert np.any(frame(mixer, [400, 0, 0], 10.0))
    assert not np.any(mixer.no_frame(10.6))         # the frames stopped: zero at once
    assert mixer.no_frame(10.61) is None            # then at the keep-alive pace only
    assert not np.any(mixer.no_frame(10.7))


def test_a_skin_that_sends_no_frame_after_a_quiet_spell_is_said_gone():
    """
    Reacting again, then no frame at all: zero, and said once the skin is SKIN_GONE_S gone.

    A skin bridge stopped just as the quiet spell ended (test_explore_react, on a busy
    host) left the mixer silent: the age of no frame was infinite, and never said.
    """
    mixer, logger = make_mixer()
    assert np.any(frame(mixer, [400, 0, 0], 10.0))
    mixer.quiet(10.0)
    mixer.react_again(11.0)
    assert not np.any(mixer.no_frame(11.1))
    assert not any('zero velocity' in line for line in logger.lines)
    assert not np.any(mixer.no_frame(11.0 + SKIN_GONE_S + 0.01))
    assert any(line.startswith('skin data 0.51') and line.endswith('zero velocity')
               for line in logger.lines), logger.lines


def test_a_clock_that_stops_while_frames_come_gives_zero_within_its_margin():
    mixer, logger = make_mixer()
    mixer.sim_time = True
    limit = mixer.clock_stop_frames                   # 5 x 1000 / 100
    assert limit == 50
    # the frame of the tick, then limit more, then the one that is too many, 2 ms of wall
    # time apart: over CLOCK_STOP_WALL_S by then
    commands = [frame(mixer, [400, 0, 0], 10.0, wall=100.0 + 0.002 * k)
                for k in range(limit + 2)]
    assert 0.002 * (limit + 1) > CLOCK_STOP_WALL_S
    assert all(np.any(c) for c in commands[:limit] if c is not None)
    assert not np.any(commands[-1])
    assert any('/clock stopped?' in line for line in logger.lines)
    assert np.any(frame(mixer, [400, 0, 0], 10.01))    # the clock moves on: so does the arm
    # on wall time the clock never stops
    mixer.sim_time = False
    assert all(np.any(frame(mixer, [400, 0, 0], 10.02, wall=200.0 + 0.002 * k))
               for k in range(2 * limit))


def test_on_sim_time_a_clock_at_zero_moves_nothing_until_the_clock_runs():
    """
    On sim time the clock reads zero until the first /clock comes: no age can be told.

    A mixer whose /clock reader had not matched yet reacted at a time of zero, where every
    frame and tile it had was 0 s old and would stay so: a touch that ended as the skin
    went silent would have left the arm moving. Then the first /clock made the tile it
    had 100 s old, and a zero fell between two reactions (test_reflex_mixer_node, CI).
    """
    mixer, logger = make_mixer()
    mixer.sim_time = True
    mixer.set_tile_info(dict(INFO), 0.0)
    mixer.set_tile(TILE, 0.0)
    assert not np.any(frame(mixer, [400, 0, 0], 0.0))
    assert any('no /clock yet' in line for line in logger.lines), logger.lines
    assert mixer.status()['state'] == 'stopping'
    mixer.set_tile(TILE, 0.005)         # the tile again, at the clock's first time
    np.testing.assert_allclose(frame(mixer, [400, 0, 0], 0.01), 0.4 * TILE[0])
    # on wall time a time of zero is only a time
    mixer.sim_time = False
    assert np.any(frame(mixer, [400, 0, 0], 0.0))


def test_a_burst_of_frames_between_two_ticks_is_no_stopped_clock():
    """
    A bridge starved of the CPU sends the frames waiting in its socket at once.

    Beside a busy loop the mixer counted more than 50 frames between two ticks, said "the
    clock has not moved" and did not react to a touch (test_reflex_everywhere).
    """
    mixer, logger = make_mixer()
    mixer.sim_time = True
    burst = 4 * mixer.clock_stop_frames
    commands = [frame(mixer, [400, 0, 0], 10.0, wall=100.0 + 0.0001 * k) for k in range(burst)]
    assert all(np.any(c) for c in commands if c is not None)
    assert not any('/clock stopped?' in line for line in logger.lines)
    # still no tick once the wall time has passed too: the clock has stopped
    assert not np.any(frame(mixer, [400, 0, 0], 10.0, wall=100.0 + CLOCK_STOP_WALL_S + 0.01))
    assert any('/clock stopped?' in line for line in logger.lines)


def test_a_quiet_lease_lapses_only_when_sim_time_and_wall_time_have_both_passed():
    mixer, logger = make_mixer()
    command, renewed = mixer.quiet(10.0, wall=100.0)
    assert not np.any(command) and not renewed and not mixer.reacting
    mixer.watchdog(50.0, 0.5, wall=100.5)            # the clock jumped 40 s ahead
    assert not mixer.reacting
    mixer.watchdog(10.5, 0.5, wall=102.0)            # wall time passed, sim time not
    assert not mixer.reacting
    mixer.watchdog(11.5, 0.5, wall=102.0)
    assert mixer.reacting and any('quiet lease lapsed' in line for line in logger.lines)


def test_a_clock_that_jumps_ahead_is_no_hung_reaction_loop_but_a_silent_loop_is():
    """
    The watchdog stops the arm when the reaction loop stops going round.

    A /clock that jumped 100 s ahead made it say "the reaction loop has not run for
    100.25 s" and send a zero between two reactions (CI); a hang is silence in sim time
    and in wall time both.
    """
    mixer, logger = make_mixer()
    assert np.any(frame(mixer, [400, 0, 0], 10.0))
    mixer.went_round(10.0, wall=100.0)
    assert mixer.watchdog(110.25, 0.5, wall=100.1) is None      # the clock jumped ahead
    assert mixer.watchdog(10.2, 0.5, wall=101.0) is None         # wall time passed, sim not
    command = mixer.watchdog(110.25, 0.5, wall=101.0)            # both: the loop is silent
    assert command is not None and not np.any(command)
    assert any('the reaction loop has not run' in line for line in logger.lines)


def test_a_unit_the_tile_does_not_know_and_a_joint_it_lacks_get_no_weight():
    mixer, logger = make_mixer()
    mixer.joints = ['j2', 'j3', 'j1']
    mixer.set_units([3, 9, 1], [''], 10.0)
    np.testing.assert_allclose(frame(mixer, [0, 400, 400], 10.0),
                               0.4 * np.array([TILE[0, 1], 0.0, TILE[0, 0]]))
    assert any("joints ['j3'] are not in the tile" in line for line in logger.lines)


def test_psi_and_tiles_that_cannot_be_used_are_refused_with_the_reason():
    assert check_psi('psi.proximity', [0.4, 0.4], 3) == \
        'psi.proximity needs 1 or 3 finite values, got [0.4, 0.4]'
    assert 'must lie in -10..10' in check_psi('psi.proximity', [11.0], None)
    assert check_psi('psi.proximity', [0.4], 3) is None
    for bad, reason in ((np.where(TILE > 0.6, np.nan, TILE), 'NaN or infinite'),
                        (TILE * 3.0, 'beyond the 1 that eq. 6 allows')):
        with pytest.raises(ValueError, match=reason):
            check_tile(bad)


def test_normal_dls_moves_a_unit_along_its_normal_on_the_tiles_jacobians():
    from skin_reflex.core import reaction
    mixer, logger = make_mixer(reaction='normal_dls')
    np.testing.assert_allclose(frame(mixer, [400, 0, 0], 10.0), 0.4 * TILE[0])   # no Jacobians
    assert any('has no Jacobians' in line for line in logger.lines)
    mixer.set_tile_info(with_jacobian(INFO, JACOBIAN), 10.0)
    mixer.set_jacobian(JACOBIAN, 10.0)
    expected = reaction.clamp_velocities(reaction.normal_velocities(JACOBIAN[0], 0.4), 0.5)
    np.testing.assert_allclose(frame(mixer, [400, 0, 0], 10.0), expected)


def test_a_table_before_its_info_commands_nothing_of_its_own_the_last_tile_serves():
    """
    A tile is its table, info and Jacobians, on three topics: only a complete one commands.

    A switch of tile_source from the skin model to a far explored tile sent the far
    tile's table before its info: the old info (the skin model's, distance 0) passed the
    distance guard, and the far table's command pushed the arm into the hand.
    """
    mixer, _ = make_mixer()
    far = -TILE                        # another tile, far away
    mixer.set_tile(far, 10.05)         # its table came first
    np.testing.assert_allclose(frame(mixer, [400, 0, 0], 10.06), 0.4 * TILE[0])
    mixer.set_tile_info(dict(INFO, distance=2.9, **tile_identity(far)), 10.07)
    assert not np.any(frame(mixer, [400, 0, 0], 10.08))     # the far tile, complete
    mixer.set_tile_info(dict(INFO), 10.1)     # the near tile's info before its table
    assert not np.any(frame(mixer, [400, 0, 0], 10.11))
    mixer.set_tile(TILE, 10.12)
    np.testing.assert_allclose(frame(mixer, [400, 0, 0], 10.13), 0.4 * TILE[0])
    # pieces that never make one tile: the last complete one until tile_timeout_s
    mixer.set_tile(far, 10.2)
    np.testing.assert_allclose(frame(mixer, [400, 0, 0], 10.6), 0.4 * TILE[0])
    assert not np.any(frame(mixer, [400, 0, 0], 10.63))


def test_normal_dls_moves_only_on_the_jacobians_of_the_tile_in_force():
    from skin_reflex.core import reaction
    mixer, logger = make_mixer(reaction='normal_dls')
    mixer.set_tile_info(with_jacobian(INFO, JACOBIAN), 10.0)
    mixer.set_jacobian(JACOBIAN, 10.0)
    dls = reaction.clamp_velocities(reaction.normal_velocities(JACOBIAN[0], 0.4), 0.5)
    np.testing.assert_allclose(frame(mixer, [400, 0, 0], 10.0), dls)
    # the next tile: its table and info, its Jacobians still to come: the last one serves
    mixer.set_tile(TILE * 0.5, 10.1)
    mixer.set_tile_info(with_jacobian(INFO, -JACOBIAN, TILE * 0.5), 10.1)
    np.testing.assert_allclose(frame(mixer, [400, 0, 0], 10.11), dls)
    mixer.set_jacobian(-JACOBIAN, 10.12)
    np.testing.assert_allclose(frame(mixer, [400, 0, 0], 10.12), -dls)
    assert not any('has no Jacobians' in line for line in logger.lines)
    # a tile without Jacobians: eq. 8, and said
    mixer.set_tile_info(dict(INFO, index=1), 10.2)
    mixer.set_tile(TILE, 10.2)
    np.testing.assert_allclose(frame(mixer, [400, 0, 0], 10.2), 0.4 * TILE[0])
    assert any('has no Jacobians' in line for line in logger.lines)


def test_a_chill_that_rests_ends_with_a_warning_naming_the_unit_and_the_modality():
    mixer, logger = make_mixer(chill_max_s=1.0)
    for k in range(40):          # unit 2 one degree and a half colder, then resting
        mixer.update_chill(np.array([25.0, 23.5 if k else 25.0, 25.0]), 10.0 + 0.1 * k)
        command = frame(mixer, [0, 0, 0], 10.0 + 0.1 * k)
        if k == 2:
            np.testing.assert_allclose(command, 0.4 * TILE[1])
    assert not np.count_nonzero(mixer.unit_reaction)
    ended = [line for line in logger.lines if 'reaction of units' in line]
    assert ended == ['temperature reaction of units [2] ended after 1 s without a further '
                     'change (the temperature it rests at is its normal now): no temperature '
                     'reaction from them'], logger.lines


def test_a_chill_or_an_impact_whose_frames_stop_coming_is_forgotten():
    mixer, _ = make_mixer()
    mixer.update_chill(np.array([25.0, 25.0, 25.0]), 10.0)
    mixer.update_chill(np.array([25.0, 20.0, 25.0]), 10.1)
    mixer.update_impact([np.zeros((3, 3))], 10.1)
    mixer.update_impact([np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 99.0]])],
                        10.101)
    np.testing.assert_allclose(frame(mixer, [0, 0, 0], 10.101), 0.4 * (TILE[1] + TILE[2]))
    # no accelerometer frame for over stale_timeout_s: the impact is forgotten
    mixer.set_tile(TILE, 10.7)
    np.testing.assert_allclose(frame(mixer, [0, 0, 0], 10.7), 0.4 * TILE[1])
    mixer.set_tile(TILE, 13.0)
    # no temperature frame for over chill_max_s: the chill too
    assert not np.count_nonzero(frame(mixer, [0, 0, 0], 13.2))


def test_a_hand_that_stays_a_minute_is_evaded_for_the_minute():
    mixer, _ = make_mixer()
    for k in range(6000):        # proximity has no time bound: it measures the hand
        now = 10.0 + 0.01 * k
        if k % 10 == 0:
            mixer.set_tile(TILE, now)
        np.testing.assert_allclose(frame(mixer, [400, 0, 0], now), 0.4 * TILE[0])


# --- the command a real arm accepts (issue #37) ---------------------------------------------

def limited_mixer(**changes):
    """Return (mixer, logger) whose joints accelerate at 2 rad/s^2 with bounds +-10 rad."""
    mixer, logger = make_mixer(**changes)
    mixer.limits_for = lambda joints: wide_limits(joints, acceleration=2.0)
    return mixer, logger


def run(mixer, prox, start_s, steps, wall0=100.0, positions=(0.0, 0.0), task=None):
    """Return the commands of frames every 1 ms from start_s (wall time from wall0)."""
    commands = []
    for k in range(steps):
        now, wall = start_s + 0.001 * k, wall0 + 0.001 * k
        mixer.heard('', now)
        mixer.set_joint_state(JOINTS, list(positions), now, wall=wall)
        if task is not None:
            mixer.set_task(task, now)
        commands.append(mixer.react(np.array(prox, dtype=float), now, wall=wall))
    return commands


def steps_of(commands, start=(0.0, 0.0)):
    """Return the largest change of any joint between consecutive commands sent."""
    sent = [np.array(start)] + [c for c in commands if c is not None]
    return np.abs(np.diff(np.array(sent), axis=0)).max()


def test_a_touch_ramps_up_and_its_end_ramps_down_within_the_acceleration():
    mixer, _ = limited_mixer()
    up = run(mixer, [400, 0, 0], 10.0, 300)
    np.testing.assert_allclose(up[-1], 0.4 * TILE[0])       # eqs. 7-8 once ramped
    assert steps_of(up) <= 2.0 * 0.001 + 1e-12
    # the touch's direction all the way: every command a share of the target
    for c in up:
        assert c[1] == pytest.approx(c[0] * TILE[0, 1] / TILE[0, 0])
    down = run(mixer, [0, 0, 0], 10.3, 300, wall0=100.3)
    assert steps_of(down, up[-1]) <= 2.0 * 0.001 + 1e-12
    assert not np.any(down[-1])


def test_stale_skin_data_and_quiet_ramp_to_a_stop_at_the_loops_pace():
    mixer, _ = limited_mixer()
    moving = run(mixer, [400, 0, 0], 10.0, 300)[-1]
    # the frames stop: the loop's ticks after its wait ramp the arm down, 1 ms apart
    commands = [mixer.no_frame(10.9 + 0.001 * k, wall=100.3 + 0.001 * k) for k in range(300)]
    sent = [c for c in commands if c is not None]
    assert steps_of(sent, moving) <= 2.0 * 0.001 + 1e-12
    assert np.any(sent[0]) and not np.any(sent[-1])
    # quiet while moving: the same ramp
    mixer, _ = limited_mixer()
    moving = run(mixer, [400, 0, 0], 10.0, 300)[-1]
    first, _ = mixer.quiet(10.3, wall=100.3)
    rest = [mixer.tick(10.3 + 0.001 * k, wall=100.301 + 0.001 * k) for k in range(300)]
    sent = [first] + [c for c in rest if c is not None]
    assert steps_of(sent, moving) <= 2.0 * 0.001 + 1e-12 and not np.any(sent[-1])


def test_a_joint_at_its_bound_does_not_move_on_toward_it():
    mixer, _ = limited_mixer()
    # j1 0.05 rad below its upper bound: TILE[0] moves it up, so it stays, j2 evades
    commands = run(mixer, [400, 0, 0], 10.0, 300, positions=(9.95, 0.0))
    assert max(c[0] for c in commands) <= 1e-12
    assert commands[-1][1] == pytest.approx(0.4 * TILE[0, 1])
    assert mixer.status()['joints'] == ['j1'] and 'bound' in mixer.status()['limits']


def test_without_fresh_joint_states_nothing_moves():
    mixer, logger = limited_mixer()
    mixer.heard('', 10.0)
    assert not np.any(mixer.react(np.array([400.0, 0, 0]), 10.0))
    assert any('no /joint_states' in line for line in logger.lines)
    assert mixer.status()['why'] == 'joint states stale'


def test_a_task_passes_untouched_evades_touched_and_times_out():
    mixer, logger = limited_mixer()
    task = [0.2, 0.1]
    passed = run(mixer, [0, 0, 0], 10.0, 200, task=task)
    np.testing.assert_allclose(passed[-1], task, atol=1e-9)
    assert mixer.status()['state'] == 'task' and mixer.status()['task'] == 'passed'
    touched = run(mixer, [400, 0, 0], 10.2, 300, wall0=100.2, task=task)
    # eq. 8 plus the task without its part that moves unit 1 in (along its weights)
    w = TILE[0]
    along = np.dot(w, task) / np.dot(w, w)
    expected = 0.4 * w + (np.array(task) - min(along, 0.0) * w)
    np.testing.assert_allclose(touched[-1], expected, atol=1e-9)
    assert steps_of(touched, passed[-1]) <= 2.0 * 0.001 + 1e-12
    # the task goes silent: zero after task_timeout_s, ramped
    silent = run(mixer, [0, 0, 0], 10.5, 400, wall0=100.5)
    assert not np.any(silent[-1]) and mixer.status()['task'] == 'timed out'
    assert any('task_timeout_s' in line for line in logger.lines)


def test_a_bad_task_is_refused_in_one_line_and_moves_nothing():
    mixer, logger = limited_mixer()
    for bad, says in (([0.1], '1 values for the 2 joints'), ([np.nan, 0.0], 'NaN'),
                      ([3.0, 0.0], 'beyond their limits')):
        commands = run(mixer, [0, 0, 0], 10.0, 5, task=bad)
        assert not any(np.any(c) for c in commands if c is not None)
        assert any(says in line and line.startswith('task command refused')
                   for line in logger.lines), (says, logger.lines)
        assert mixer.status()['task'].startswith('refused')


def test_a_task_with_no_tile_never_moves_the_arm():
    mixer, logger = limited_mixer()
    mixer.set_tile_info(None, 10.0)
    mixer.set_tile(None, 10.0)
    mixer.tile = mixer.tile_info = None
    commands = run(mixer, [0, 0, 0], 10.0, 50, task=[0.2, 0.1])
    assert not any(np.any(c) for c in commands if c is not None)
    assert mixer.status()['state'] == 'stopping'


def test_a_task_stops_in_a_ramp_while_a_unit_is_dead_and_the_reflex_goes_on():
    mixer, logger = limited_mixer(tile_timeout_s=5.0)
    task = [0.2, 0.1]
    passed = run(mixer, [0, 0, 0], 10.0, 200, task=task)
    np.testing.assert_allclose(passed[-1], task, atol=1e-9)
    # unit 3 dead (its row NaN, as the bridge gives it): the task ramps to a stop
    blind = run(mixer, [0, 0, np.nan], 10.2, 300, wall0=100.2, task=task)
    assert steps_of(blind, passed[-1]) <= 2.0 * 0.001 + 1e-12
    assert not np.any(blind[-1])
    status = mixer.status()
    assert status['state'] == 'stopping' and status['task'].startswith('stopped: units [3]')
    assert any(line.startswith('task stopped: units [3] send no proximity')
               for line in logger.lines), logger.lines
    # a touch of unit 1 meanwhile: its reflex alone (eq. 8), not shaped by the task
    touched = [c for c in run(mixer, [400, 0, np.nan], 10.5, 300, wall0=100.5, task=task)
               if c is not None]
    np.testing.assert_allclose(touched[-1], 0.4 * TILE[0], atol=1e-9)
    assert mixer.status()['task'].startswith('stopped: units [3]')
    # unit 3 back: the task again, ramped
    back = run(mixer, [0, 0, 0], 10.8, 400, wall0=100.8, task=task)
    np.testing.assert_allclose(back[-1], task, atol=1e-9)
    assert steps_of(back, touched[-1]) <= 2.0 * 0.001 + 1e-12
    assert mixer.status()['task'] == 'passed'


def test_a_task_while_the_mixer_is_quiet_is_ignored_and_said():
    mixer, logger = limited_mixer()
    mixer.quiet(10.0, wall=100.0)
    for k in range(20):
        mixer.set_joint_state(JOINTS, [0.0, 0.0], 10.0 + 0.001 * k, wall=100.0 + 0.001 * k)
        mixer.set_task([0.2, 0.1], 10.0 + 0.001 * k)
        assert mixer.tick(10.0 + 0.001 * k, wall=100.0 + 0.001 * k) is None
    assert mixer.status()['state'] == 'quiet'
    assert mixer.status()['task'].startswith('ignored: the mixer is quiet')
    assert any(line.startswith('task command ignored') for line in logger.lines)


def test_a_stop_goes_on_between_frames_and_no_tick_brings_the_reaction_back():
    """
    A branch gone silent stops the arm while the other's frames come, ramped.

    The ramp goes on between the frames (the loop's ticks at 1 kHz); a tick had computed
    the reactions the last good frame left in rho, and brought the motion back.
    """
    mixer, _ = limited_mixer(tile_timeout_s=60.0)
    moving = run(mixer, [400, 0, 0], 10.0, 300)[-1]
    assert np.any(moving)
    # the skin goes stale (its newest frame 0.6 s old), the frames stop reaching the mixer
    commands = [mixer.no_frame(10.9, wall=100.3)]
    commands += [mixer.tick(10.9 + 0.001 * k, wall=100.301 + 0.001 * k) for k in range(300)]
    sent = [c for c in commands if c is not None]
    norms = [np.linalg.norm(c) for c in sent]
    assert all(b <= a + 1e-12 for a, b in zip(norms, norms[1:])), norms    # down, only
    assert not np.any(sent[-1])
