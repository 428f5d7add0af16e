"""
The reflex_mixer node over DDS, fed by this test (wall time, no sim).

The test is the skin bridge and the map server, so it knows the command that eqs. 7 and
8 must give.
"""

import math
import signal
import time

from builtin_interfaces.msg import Time
from chain_arm import ARM, publish_joint_states
import numpy as np
import pytest
from rclpy.qos import ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from skin_reflex.bringup.processes import NodeProcess
from skin_reflex.core import compare, reaction
from skin_reflex.nodes.reflex_mixer import FRAME_WAIT_S
from skin_reflex.ros import messages
from skin_reflex.ros.messages import to_multiarray
from skin_reflex.wire.tile_message import tile_identity
from std_msgs.msg import Float32MultiArray, Float64MultiArray, String, UInt16MultiArray
from visualization_msgs.msg import MarkerArray
import yaml

UNITS = [1, 2, 3]
JOINTS = ['j1', 'j2']
TILE = np.array([[0.5, -0.25], [-1.0, 0.75], [0.0, 0.1]])
GRAVITY = [0.0, 0.0, 9.81]
# the mixer's reaction loop waits FRAME_WAIT_S of wall time for a frame before it stops
# the arm; less a margin for the jitter of the commands' timestamps
STOP_AFTER_S = FRAME_WAIT_S - 0.01


def info_yaml(table=TILE, jacobian=None, **extra):
    """Return the map server's info of tile 0 (its table's and Jacobians' digests)."""
    return yaml.safe_dump({'index': 0, 'distance': 0.0, 'su_ids': UNITS, 'dof_names': JOINTS,
                           'jacobian': jacobian is not None,
                           **tile_identity(table, jacobian), **extra})


class FakeSkinAndMap:
    """
    Publishes what the bridge and the map server would, at 100 Hz of wall time.

    The bridge's part from the client's node, the map server's from a node named
    map_server: the mixer takes tiles from that node only.
    """

    def __init__(self, client):
        self.client = client
        node, map_server = client.node, client.named_node('map_server')
        self.units_pub = node.create_publisher(UInt16MultiArray, messages.SKIN_UNITS,
                                               messages.LATCHED)
        self.tile_pub = map_server.create_publisher(Float32MultiArray, messages.ACTIVE_TILE,
                                                    messages.LATCHED)
        self.info_pub = map_server.create_publisher(String, messages.ACTIVE_TILE_INFO,
                                                    messages.LATCHED)
        self.prox_pub = node.create_publisher(Float32MultiArray, messages.SKIN_PROXIMITY,
                                              messages.RELIABLE)
        self.accel_pub = node.create_publisher(Float32MultiArray, messages.SKIN_ACCEL,
                                               messages.RELIABLE)
        self.jacobian_pub = map_server.create_publisher(Float32MultiArray,
                                                        messages.ACTIVE_TILE_JACOBIAN,
                                                        messages.LATCHED)
        self.jacobian = None
        self.info_extra = {}     # more of the info, as the map server may say
        self.units_pub.publish(to_multiarray(np.array(UNITS), ('unit',), UInt16MultiArray))

    def publish_tile(self):
        self.tile_pub.publish(to_multiarray(TILE, ('unit', 'dof')))
        if self.jacobian is not None:
            self.jacobian_pub.publish(to_multiarray(self.jacobian, ('unit', 'axis', 'dof')))
        self.info_pub.publish(String(data=info_yaml(TILE, self.jacobian, **self.info_extra)))

    def play(self, duration_s, proximity, accel=None):
        """Send frames: proximity ticks per unit, accel (units x 3) or gravity."""
        accel = np.array([GRAVITY] * len(UNITS) if accel is None else accel)
        end = time.monotonic() + duration_s
        n = 0
        while time.monotonic() < end:
            if n % 10 == 0:
                self.publish_tile()
            self.accel_pub.publish(to_multiarray(accel, ('unit', 'axis')))
            self.prox_pub.publish(to_multiarray(np.array(proximity, dtype=float), ('unit',)))
            self.client.spin_for(0.01)
            n += 1


@pytest.fixture(scope='module')
def mixer(graph):
    bringup, client = graph
    bringup.start('reflex_mixer', **ARM, use_sim_time=False, joints=JOINTS,
                  modalities=['proximity', 'vibration'], stale_timeout_s=0.5,
                  tile_timeout_s=2.0, max_velocity_rad_s=0.5)
    seen = []
    client.subscribe(Float64MultiArray, messages.COMMANDS, messages.RELIABLE,
                     on_message=lambda msg: seen.append(np.array(msg.data)))
    client.seen_commands = seen
    fake = FakeSkinAndMap(client)
    publish_joint_states(client)
    client.wait(lambda: fake.prox_pub.get_subscription_count() > 0
                and fake.accel_pub.get_subscription_count() > 0
                and '3 skin units' in bringup.nodes['reflex_mixer'].output(), 30.0,
                'the mixer')
    return bringup, client, fake


def command(client):
    return np.array(client.latest[messages.COMMANDS].data)


def settle(client, fake, expected, **frames):
    """Play frames until the command is the expected one (or time out)."""
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline:
        fake.play(0.1, **frames)
        # (a command of another length: the mixer before, on other joints)
        if messages.COMMANDS in client.latest and command(client).shape == np.shape(
                expected) and np.allclose(command(client), expected, atol=1e-6):
            return
    raise AssertionError(f'command {command(client)} never became {expected}')


def test_tile_switches_while_touched_never_move_the_unit_into_the_touch(mixer):
    """
    Issue #34: a far tile's table came before its info, and the old info let it command.

    The map server sends a tile's table, then its info. Switched between a near tile and
    a far one (2.9 rad: no motion) while unit 1 was touched, the mixer took the far
    table with the near tile's info, which passed the distance guard: for a moment the
    far tile's command, which moves the unit into the touch.
    """
    _, client, fake = mixer
    settle(client, fake, 0.4 * TILE[0], proximity=[400, 0, 0])
    far = -TILE
    touched = to_multiarray(np.array([400.0, 0.0, 0.0]), ('unit',))
    gravity = to_multiarray(np.array([GRAVITY] * len(UNITS)), ('unit', 'axis'))
    count = len(client.seen_commands)
    for k in range(200):            # a switch every 10 ms or so, for 2 s
        table, distance = (far, 2.9) if k % 2 else (TILE, 0.0)
        fake.tile_pub.publish(to_multiarray(table, ('unit', 'dof')))
        for step in range(4):       # frames between the table and its info, and after
            fake.accel_pub.publish(gravity)
            fake.prox_pub.publish(touched)
            client.spin_for(0.001)
            if step == 1:
                fake.info_pub.publish(String(data=info_yaml(table, distance=distance)))
    fake.publish_tile()
    commands = client.seen_commands[count:]
    wrong = [c for c in commands if np.dot(c, far[0]) > 0.0]
    evaded = [c for c in commands if np.allclose(c, 0.4 * TILE[0], atol=1e-6)]
    assert not wrong, f'{len(wrong)} of {len(commands)} commands moved into the touch'
    assert len(evaded) > 20, f'only {len(evaded)} of {len(commands)} commands evaded'


def test_the_skin_frames_are_read_best_effort_from_a_reliable_publisher(mixer):
    # sensor data: the mixer takes the newest frames, and a reliable bridge then keeps no
    # acknowledgements for it (its DDS event thread had woken 5,500 times a second)
    _, client, fake = mixer
    for topic in (messages.SKIN_PROXIMITY, messages.SKIN_ACCEL):
        def readers():
            # a matched reader's node name comes with the node's discovery message, later
            infos = client.node.get_subscriptions_info_by_topic('/' + topic)
            return [info.qos_profile.reliability for info in infos
                    if info.node_name == '_reflex_mixer_skin']
        client.wait(readers, 30.0, f"the mixer's reader of {topic}")
        assert readers() == [ReliabilityPolicy.BEST_EFFORT], topic
    assert fake.prox_pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE
    before = len(client.seen_commands)
    fake.play(0.3, [400, 30, 30])       # and a reliable publisher's frames arrive
    assert len(client.seen_commands) > before


def test_a_touched_unit_gives_psi_times_its_tile_row(mixer):
    _, client, fake = mixer
    settle(client, fake, 0.4 * TILE[0], proximity=[400, 0, 0])           # eqs. 7, 8
    settle(client, fake, 0.4 * (TILE[0] + TILE[2]), proximity=[400, 0, 1000])
    settle(client, fake, [0.0, 0.0], proximity=[0, 0, 0])


def test_commands_are_clamped_to_the_velocity_limit(mixer):
    _, client, fake = mixer
    # TILE[1] + 0.4 * TILE[2] = [-1.0, 0.79], scaled into 0.5 rad/s: its direction kept
    result = client.set_parameters('reflex_mixer', **{'psi.proximity': [0.4, 1.0, 0.4]})
    assert result[0].successful
    settle(client, fake, [-0.5, 0.395], proximity=[0, 400, 400])
    client.set_parameters('reflex_mixer', **{'psi.proximity': [0.4]})
    settle(client, fake, [0.0, 0.0], proximity=[0, 0, 0])


def test_an_impact_on_the_accelerometer_reacts_through_the_polled_frames(mixer):
    _, client, fake = mixer
    hit = [GRAVITY, [0.0, 50.0, 9.81], GRAVITY]      # a 50 m/s^2 jump on unit 2
    expected = 0.4 * TILE[1]
    client.seen_commands.clear()
    deadline = time.monotonic() + 20.0
    while not any(np.allclose(c, expected, atol=1e-6) for c in client.seen_commands):
        assert time.monotonic() < deadline, f'no command {expected} after impacts'
        fake.play(0.05, proximity=[0, 0, 0])
        fake.play(0.05, proximity=[0, 0, 0], accel=hit)
    # no more jumps: the reaction ends after its 0.2 s hold
    settle(client, fake, [0.0, 0.0], proximity=[0, 0, 0], accel=hit)


def test_bad_frames_are_logged_and_ignored_and_nan_means_no_touch(mixer):
    bringup, client, fake = mixer
    # the accelerometer frame is read with the next proximity frame that fits (the loop
    # waits on the proximity frames alone): first, so that a good one comes after it
    fake.accel_pub.publish(to_multiarray(np.zeros((3, 2)), ('unit', 'axis')))
    fake.prox_pub.publish(to_multiarray(np.zeros(3), ('unit',)))   # takes the accel frame
    fake.prox_pub.publish(to_multiarray(np.array([400.0, 0.0]), ('unit',)))
    log = bringup.nodes['reflex_mixer'].output
    client.wait(lambda: 'skin frame ignored: 2 units, 3 units known' in log()
                and 'skin frame ignored: shape (3, 2), 3 axes per unit expected' in log(),
                10.0, 'the log lines')
    settle(client, fake, 0.4 * TILE[2], proximity=[math.nan, 0, 400])
    assert 'reaction failed' not in log()
    bringup.check_alive()


def test_psi_of_the_wrong_length_at_start_is_reported_once_the_units_are_known(mixer):
    bringup, client, fake = mixer
    second = bringup.start('reflex_mixer', **ARM, name='reflex_mixer_2', use_sim_time=False,
                           joints=JOINTS, **{'psi.proximity': [1.0, 2.0]})
    try:
        client.wait(lambda: 'psi.proximity has 2 values for 3 skin units' in second.output(),
                    30.0, 'the error line')
        assert second.alive()
    finally:
        bringup.nodes.pop('reflex_mixer_2').stop()


def test_psi_of_the_wrong_type_stops_the_start_with_one_line(mixer, tmp_path):
    bringup, _, _ = mixer
    process = bringup.start('reflex_mixer', **ARM, name='reflex_mixer_3', use_sim_time=False,
                            **{'psi.proximity': 0.4})
    assert process.process.wait(30.0) == 2
    bringup.nodes.pop('reflex_mixer_3').stop()
    output = process.output()
    assert 'cannot start: parameter psi.proximity' in output and 'DOUBLE_ARRAY' in output
    assert 'Traceback' not in output


def test_nan_and_impossible_tiles_and_distances_give_no_motion_and_a_log_line(mixer):
    bringup, client, fake = mixer
    log = bringup.nodes['reflex_mixer'].output
    settle(client, fake, 0.4 * TILE[0], proximity=[400, 0, 0])
    for bad, reason in ((np.where(TILE > 0.6, np.nan, TILE), 'NaN or infinite'),
                        (TILE * 3.0, 'beyond the 1 that eq. 6 allows')):
        end = time.monotonic() + 20.0
        while reason not in log() or np.any(command(client)):
            assert time.monotonic() < end, (reason, command(client))
            fake.tile_pub.publish(to_multiarray(bad, ('unit', 'dof')))
            fake.prox_pub.publish(to_multiarray(np.array([400.0, 0.0, 0.0]), ('unit',)))
            client.spin_for(0.01)
    settle(client, fake, 0.4 * TILE[0], proximity=[400, 0, 0])     # a good tile again
    nan_distance = info_yaml(distance=float('nan'))
    # the info is latched, depth 1: one kind of bad info at a time
    for bad, reason in ((nan_distance, 'distance nan is not a distance'),
                        ('[' * 2000 + ']' * 2000, 'nests deeper than')):
        end = time.monotonic() + 20.0
        while reason not in log() or np.any(command(client)):
            assert time.monotonic() < end, (reason, command(client))
            fake.info_pub.publish(String(data=bad))
            fake.prox_pub.publish(to_multiarray(np.array([400.0, 0.0, 0.0]), ('unit',)))
            client.spin_for(0.01)
        settle(client, fake, 0.4 * TILE[0], proximity=[400, 0, 0])
    bringup.check_alive()


def test_a_tile_from_a_node_that_is_not_the_map_server_is_refused(mixer):
    # issue #20: a negated copy of the active tile from another publisher, while a unit is
    # touched, gave the exact opposite command: the arm moved into the hand
    bringup, client, fake = mixer
    log = bringup.nodes['reflex_mixer'].output
    stray = client.node.create_publisher(Float32MultiArray, messages.ACTIVE_TILE,
                                         messages.LATCHED)
    try:
        settle(client, fake, 0.4 * TILE[0], proximity=[400, 0, 0])
        end = time.monotonic() + 20.0
        while 'a tile from /skin_reflex_client' not in log():
            assert time.monotonic() < end, 'no refusal of the stray tile'
            stray.publish(to_multiarray(-TILE, ('unit', 'dof')))
            fake.prox_pub.publish(to_multiarray(np.array([400.0, 0.0, 0.0]), ('unit',)))
            client.spin_for(0.01)
        # the stray tile goes on; the commands stay the map server's tile's
        client.seen_commands.clear()
        for _ in range(20):
            stray.publish(to_multiarray(-TILE, ('unit', 'dof')))
            fake.play(0.02, proximity=[400, 0, 0])
        moving = [c for c in client.seen_commands if np.any(c)]
        assert moving and all(np.allclose(c, 0.4 * TILE[0], atol=1e-6) for c in moving)
        assert 'refused: only /map_server sends these' in log()
        client.wait(lambda: 'another publisher on /sensory_motor_map/active_tile: '
                    '/skin_reflex_client' in log(), 10.0, 'the stray publisher named')
    finally:
        client.node.destroy_publisher(stray)
    bringup.check_alive()


def stand_in_publishers(client, ns):
    """Return {topic: publisher} of the unit list, the tile and the frames, in ns."""
    map_server = client.named_node('map_server', ns)
    return {topic: publisher.create_publisher(msg_type, f'{ns}/{topic}', qos) for
            publisher, topic, msg_type, qos in (
                (client.node, messages.SKIN_UNITS, UInt16MultiArray, messages.LATCHED),
                (map_server, messages.ACTIVE_TILE, Float32MultiArray, messages.LATCHED),
                (map_server, messages.ACTIVE_TILE_INFO, String, messages.LATCHED),
                (client.node, messages.SKIN_PROXIMITY, Float32MultiArray, messages.RELIABLE))}


def feed_sim_time_mixer(client, ns, node):
    """
    Stand in for the skin, the map server and the sim's clock of a mixer on sim time.

    Return (publishers by topic, the /clock publisher, the commands that come), once the
    mixer in ns has the units, and its commands come, at a sim time just below 100 s.
    """
    pub = stand_in_publishers(client, ns)
    clock_pub = client.node.create_publisher(Clock, messages.CLOCK, 10)
    commands = []
    client.subscribe(Float64MultiArray, f'{ns}/{messages.COMMANDS}', messages.RELIABLE,
                     on_message=lambda msg: commands.append(np.array(msg.data)))
    pub[messages.SKIN_UNITS].publish(to_multiarray(np.array(UNITS), ('unit',),
                                                   UInt16MultiArray))
    client.wait(lambda: pub[messages.SKIN_PROXIMITY].get_subscription_count() > 0
                and '3 skin units' in node.output(), 30.0, 'the mixer')
    # and its commands reach this client: untouched frames until a (zero) command comes.
    # A client sees the mixer's reader before the mixer has matched the client's; a
    # reaction sent meanwhile is lost (seen in a fresh-clone run: no reaction in 10 s,
    # and not one warning in the mixer's log). A clock tick with each frame, from 99 s on
    # and never up to the 100 s the tests start at: no stopped clock, no jump back
    untouched = to_multiarray(np.zeros(len(UNITS)), ('unit',))
    for k in range(1000):
        clock_pub.publish(Clock(clock=Time(sec=99, nanosec=k * 1_000_000)))
        pub[messages.SKIN_PROXIMITY].publish(untouched)
        client.spin_for(0.03)
        if commands:
            break
    else:
        raise AssertionError(f"no command of the mixer's for 1000 frames:\n{node.output()}")
    commands.clear()
    return pub, clock_pub, commands


def test_a_clock_that_stops_while_frames_come_stops_the_arm(graph):
    """
    Issue #20: a clock that stops while the skin sends stops the arm.

    On sim time every timeout runs on /clock; a clock that stopped kept the frames and the
    tile fresh for ever. Frames per clock tick are counted instead, with wall time
    (``core.mixer.clock_stopped``: over 50 frames and 0.1 s; test_mixer pins the
    numbers). How many frames that is here depends on the load: a mixer starved for a
    moment takes the frames that waited in a burst (seen: the 197th frame after the
    stop answered with motion, beside a busy loop), so the test asks that the arm stops
    while the frames still come, and not on the first frame.

    The mixer reacts in proportion to the ticks, and frame k after the stop carries ticks
    of its own: the last moving command before the zero tells which frame it answered.
    """
    bringup, client = graph
    ns = '/stopped'
    publish_joint_states(client, ns)
    node = bringup.nodes['stopped_mixer'] = NodeProcess(
        'reflex_mixer', {**ARM, 'joints': JOINTS, 'modalities': ['proximity'],
                         'proximity_mode': 'proportional', 'stale_timeout_s': 0.2,
                         'tile_timeout_s': 60.0},
        bringup.env, bringup.log_dir, use_sim_time=True, name='stopped_mixer', namespace=ns)
    pub, clock_pub, commands = feed_sim_time_mixer(client, ns, node)
    per_tick = 0.4 / 650.0 * TILE[0]       # psi times one tick above the threshold of 350

    def frame(ticks):
        pub[messages.SKIN_PROXIMITY].publish(
            to_multiarray(np.array([ticks, 0.0, 0.0]), ('unit',)))
        client.spin_for(0.001)

    t_ns = 100 * 10**9
    for k in range(300):        # the clock ticks every 10 frames, as the sim's
        if k % 10 == 0:
            t_ns += 10_000_000
            clock_pub.publish(Clock(clock=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)))
        if k % 50 == 0:
            pub[messages.ACTIVE_TILE].publish(to_multiarray(TILE, ('unit', 'dof')))
            pub[messages.ACTIVE_TILE_INFO].publish(String(data=info_yaml()))
        frame(1000.0)
    client.wait(lambda: commands and np.allclose(commands[-1], 650 * per_tick, atol=1e-6),
                10.0, 'the reaction while the clock ticks')
    # the clock stops; frame k after it carries 360 + k ticks
    count = len(commands)
    for k in range(600):        # 0.6 s of wall time at the least
        frame(360.0 + k)
        if any(not np.any(c) for c in commands[count:]):
            break
    else:
        raise AssertionError(f'600 frames after the clock stopped, no zero command: '
                             f'{commands[-1]}')
    after = commands[count:]
    first_zero = next(n for n, c in enumerate(after) if not np.any(c))
    answered = [int(round(c[0] / per_tick[0])) - 10 for c in after[:first_zero]
                if np.any(c) and c[0] / per_tick[0] < 650]
    # the first frames after the stop are no stopped clock (a burst between two ticks)
    assert answered, after[:first_zero + 1]
    assert '/clock stopped?' in node.output()
    # the clock goes on: so does the reflex
    for k in range(100):
        if k % 10 == 0:
            t_ns += 10_000_000
            clock_pub.publish(Clock(clock=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)))
        frame(1000.0)
    client.wait(lambda: np.allclose(commands[-1], 650 * per_tick, atol=1e-6), 10.0,
                'the reaction once the clock goes on')
    bringup.nodes.pop('stopped_mixer').stop()


def test_no_jump_of_the_clock_ends_a_quiet_lease(graph):
    """
    Issue #20: a quiet lease (~/react false, the explorer's) ran on sim time only.

    A clock that jumped ahead by more than the lease ended it: the mixer commanded the
    arm while the explorer explored. It lapses now only once wall time has passed too.
    """
    from std_srvs.srv import SetBool
    bringup, client = graph
    ns = '/leased'
    publish_joint_states(client, ns)
    node = bringup.nodes['leased_mixer'] = NodeProcess(
        'reflex_mixer', {**ARM, 'joints': JOINTS, 'modalities': ['proximity'],
                         'quiet_lease_s': 1.0},
        bringup.env, bringup.log_dir, use_sim_time=True, name='leased_mixer', namespace=ns)
    clock_pub = client.node.create_publisher(Clock, messages.CLOCK, 10)
    commands = []
    client.subscribe(Float64MultiArray, f'{ns}/{messages.COMMANDS}', messages.RELIABLE,
                     on_message=lambda msg: commands.append(np.array(msg.data)))
    clock_pub.publish(Clock(clock=Time(sec=100)))
    quiet = client.call(SetBool, f'{ns}/leased_mixer/react', SetBool.Request(data=False))
    assert quiet.success and 'quiet' in quiet.message
    for sec in (130, 160, 40):           # ahead by 30 s twice, then back
        clock_pub.publish(Clock(clock=Time(sec=sec)))
        client.spin_for(0.2)
    assert 'quiet lease lapsed' not in node.output()
    # without a renewal it lapses once a lease of wall time has passed as well
    for sec in range(41, 45):
        clock_pub.publish(Clock(clock=Time(sec=sec)))
        client.spin_for(0.5)
    client.wait(lambda: 'quiet lease lapsed' in node.output(), 10.0, 'the lease to lapse')
    bringup.nodes.pop('leased_mixer').stop()


def test_a_negative_or_infinite_proximity_is_logged_and_gives_no_reaction(mixer):
    bringup, client, fake = mixer
    settle(client, fake, 0.4 * TILE[2], proximity=[-5.0, math.inf, 400])
    assert 'is [-5.0, inf], not a proximity' in bringup.nodes['reflex_mixer'].output()


def test_late_frames_are_said_only_when_the_arm_was_moving(mixer):
    bringup, client, fake = mixer
    # a mixer with the default 20 ms stale timeout, fed at 100 Hz with pauses of 0.15 s
    quick = bringup.start('reflex_mixer', **ARM, name='reflex_mixer_4', use_sim_time=False,
                          joints=JOINTS, tile_timeout_s=2.0)
    try:
        client.wait(lambda: '3 skin units' in quick.output(), 30.0, 'the second mixer')
        for _ in range(3):                   # nothing touched: the arm stands still
            fake.play(0.2, proximity=[0, 0, 0])
            client.spin_for(0.15)
        assert 'old: zero velocity' not in quick.output()
        for _ in range(3):                   # touched: the arm was moving
            fake.play(0.2, proximity=[400, 0, 0])
            client.spin_for(0.15)
        client.wait(lambda: 'old: zero velocity' in quick.output(), 10.0, 'the warning')
    finally:
        bringup.nodes.pop('reflex_mixer_4').stop()


def test_no_zero_command_falls_between_reactions_while_frames_arrive(graph):
    """
    Frames keep coming while the clock runs ahead of them by more than the stale timeout.

    A sim stepping in bursts, a late bridge on a busy machine.

    The mixer's old watchdog, an executor timer, judged the frames stale before the
    reaction loop had taken the one waiting for it, and its zero commands fell between
    the reactions: the reflex stuttered (issue #9). Staleness is now judged by the loop
    that takes the frames, so only frames that stop coming stop the arm: a zero is sent
    only once the loop has waited FRAME_WAIT_S of wall time for a frame. On a busy
    machine the frames can stop reaching the mixer for that long although they were
    sent without such a gap; such a stop is right, and the mixer's own timestamps tell
    it from a stutter.
    """
    bringup, client = graph
    ns = '/clocked'
    publish_joint_states(client, ns)
    bringup.nodes['clocked_mixer'] = NodeProcess(
        'reflex_mixer', {**ARM, 'joints': JOINTS, 'modalities': ['proximity'],
                         'stale_timeout_s': 0.2, 'tile_timeout_s': 60.0},
        bringup.env, bringup.log_dir, use_sim_time=True, name='clocked_mixer', namespace=ns)
    node, map_server = client.node, client.named_node('map_server', ns)
    publishers = {topic: publisher.create_publisher(msg_type, f'{ns}/{topic}', qos) for
                  publisher, topic, msg_type, qos in (
                      (node, messages.SKIN_UNITS, UInt16MultiArray, messages.LATCHED),
                      (map_server, messages.ACTIVE_TILE, Float32MultiArray, messages.LATCHED),
                      (map_server, messages.ACTIVE_TILE_INFO, String, messages.LATCHED),
                      (node, messages.SKIN_PROXIMITY, Float32MultiArray, messages.RELIABLE))}
    clock_pub = node.create_publisher(Clock, messages.CLOCK, 10)
    commands, sent_s = [], []       # each command, and when the mixer sent it (wall time)
    node.create_subscription(
        Float64MultiArray, f'{ns}/{messages.COMMANDS}',
        lambda msg, info: (commands.append(np.array(msg.data)),
                           sent_s.append(info['source_timestamp'] * 1e-9)),
        messages.RELIABLE)
    t_ns = 100_000_000_000
    clock_pub.publish(Clock(clock=Time(sec=100)))
    publishers[messages.SKIN_UNITS].publish(
        to_multiarray(np.array(UNITS), ('unit',), UInt16MultiArray))
    # (every input matched: a tile sent before the mixer's reader of it is lost, and a
    # burst of frames that finds no tile gives no reaction)
    client.wait(lambda: all(p.get_subscription_count() > 0 for p in publishers.values())
                and '3 skin units' in bringup.nodes['clocked_mixer'].output(), 30.0,
                'the clocked mixer')
    touched = to_multiarray(np.array([400.0, 0.0, 0.0]), ('unit',))
    sent_at = []        # wall time of each frame: a zero after a long gap is a stop
    for _ in range(40):
        # the clock jumps 0.25 s of sim time ahead, and the frames follow 5 ms later
        t_ns += 250_000_000
        clock_pub.publish(Clock(clock=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)))
        publishers[messages.ACTIVE_TILE].publish(to_multiarray(TILE, ('unit', 'dof')))
        publishers[messages.ACTIVE_TILE_INFO].publish(String(data=info_yaml()))
        client.spin_for(0.005)
        count = len(commands)
        for _ in range(8):
            publishers[messages.SKIN_PROXIMITY].publish(touched)
            sent_at.append(time.monotonic())
            client.spin_for(0.001)
        # a busy machine hands the mixer the frames in bursts, and it reacts to a burst's
        # newest: one reaction to these frames at least, before the clock jumps again. The
        # tile goes again meanwhile: one that came before this jump of the clock is stamped
        # with the time before it (a mixer that just started: 0 s), too old now. So does
        # the clock: a mixer whose /clock reader matched after the last one reads zero,
        # and moves nothing

        def reacted():
            clock_pub.publish(Clock(clock=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)))
            publishers[messages.ACTIVE_TILE].publish(to_multiarray(TILE, ('unit', 'dof')))
            publishers[messages.ACTIVE_TILE_INFO].publish(String(data=info_yaml()))
            publishers[messages.SKIN_PROXIMITY].publish(touched)
            return any(np.any(c) for c in commands[count:])
        client.wait(reacted, 10.0, 'a reaction')
    client.spin_for(0.5)
    moving = [k for k, c in enumerate(commands) if np.any(c)]
    assert len(moving) >= 40, f'only {len(moving)} reaction commands'
    between = range(moving[0], moving[-1] + 1)
    zeros = [k for k in between if not np.any(commands[k])]
    # a zero the mixer sent after its loop's wait of FRAME_WAIT_S with no frame is a
    # stop, and right: the frames did stop reaching it (a busy machine, a late delivery).
    # A zero sooner than that fell between two reactions
    stutter = [k for k in zeros if sent_s[k] - sent_s[k - 1] < STOP_AFTER_S]
    said = [line for line in bringup.nodes['clocked_mixer'].output().splitlines()
            if 'zero velocity' in line]
    assert not stutter, (
        f'{len(stutter)} zero commands among {len(between)} came within {STOP_AFTER_S:g} s '
        f'of a reaction while frames arrived (the longest wall gap between the frames '
        f'{np.diff(sent_at).max():.3f} s; each zero, and how long after the command before '
        f'it: {[(k, round(sent_s[k] - sent_s[k - 1], 4)) for k in zeros]}); the mixer said '
        f'{said}')
    np.testing.assert_allclose(commands[moving[-1]], 0.4 * TILE[0], atol=1e-6)


def test_markers_are_sent_for_every_unit_then_only_for_those_that_change(mixer):
    _, client, fake = mixer
    seen = []
    client.subscribe(MarkerArray, messages.MARKERS, 10,
                     on_message=lambda msg: seen.append(msg))
    settle(client, fake, [0.0, 0.0], proximity=[0, 0, 0])
    client.wait(lambda: any(len(m.markers) == 3 for m in seen), 10.0, 'all markers')
    seen.clear()
    settle(client, fake, 0.4 * TILE[0], proximity=[400, 0, 0])
    fake.play(0.5, proximity=[400, 0, 0])
    # the touched unit alone changed: its marker alone, red, longer
    changed = [m for m in seen if m.markers and len(m.markers) < 3]
    assert changed, [len(m.markers) for m in seen]
    marker = changed[0].markers[0]
    assert [mk.id for mk in changed[0].markers] == [1]
    assert marker.header.frame_id == 'su_1' and marker.color.r == 1.0
    assert marker.scale.x > 0.03
    settle(client, fake, [0.0, 0.0], proximity=[0, 0, 0])


def test_a_unit_whose_mount_the_calibration_left_open_has_its_own_colour(mixer):
    _, client, fake = mixer
    seen = []
    client.subscribe(MarkerArray, messages.MARKERS, 10, on_message=seen.append)
    fake.info_extra = {'unobservable': [2]}
    try:
        def colour(unit):
            markers = [mk for m in seen for mk in m.markers if mk.id == unit]
            return markers and (markers[-1].color.r, round(markers[-1].color.g, 3))
        client.wait(lambda: (fake.play(0.1, proximity=[0, 0, 0]), colour(2))[1] == (1.0, 0.7),
                    20.0, "unit 2's marker in its own colour")
        assert colour(1) != (1.0, 0.7) and colour(3) != (1.0, 0.7)
        # touched: red, as any unit
        client.wait(lambda: (fake.play(0.1, proximity=[0, 400, 0]), colour(2))[1] == (1.0, 0.2),
                    20.0, "unit 2's marker red")
    finally:
        fake.info_extra = {}
        settle(client, fake, [0.0, 0.0], proximity=[0, 0, 0])


def test_a_new_unit_list_leaves_the_markers_and_the_node_going(mixer):
    # the reactions of the old unit list must not meet the new one (the fuzz test found
    # the marker timer failing on that, and the node with it)
    bringup, client, fake = mixer
    settle(client, fake, 0.4 * TILE[0], proximity=[400, 0, 0])
    seen = []
    client.subscribe(MarkerArray, messages.MARKERS, 10, on_message=seen.append)
    fake.units_pub.publish(to_multiarray(np.array(UNITS[:2]), ('unit',), UInt16MultiArray))
    client.wait(lambda: '2 skin units' in bringup.nodes['reflex_mixer'].output(), 10.0,
                'the new unit list')
    client.spin_for(1.0)      # five marker periods, no frame
    bringup.check_alive()
    assert any(len(m.markers) == 2 for m in seen)
    fake.units_pub.publish(to_multiarray(np.array(UNITS), ('unit',), UInt16MultiArray))
    settle(client, fake, [0.0, 0.0], proximity=[0, 0, 0])
    bringup.check_alive()


def test_normal_dls_moves_the_touched_unit_along_its_normal_and_needs_jacobians(mixer):
    bringup, client, fake = mixer
    assert client.set_parameters('reflex_mixer', reaction='normal_dls')[0].successful
    # a tile without Jacobians: eq. 8, said once
    settle(client, fake, 0.4 * TILE[0], proximity=[400, 0, 0])
    assert 'normal_dls: the active tile has no Jacobians' in bringup.nodes[
        'reflex_mixer'].output()
    # units x axes x joints, m/rad, exactly representable in float32
    fake.jacobian = np.array([[[0.25, -0.125], [0.0, 0.5], [-0.5, 0.25]]] * 3)
    omega = reaction.normal_velocities(fake.jacobian[0], 0.4)
    expected = reaction.clamp_velocities(omega, 0.5)
    settle(client, fake, expected, proximity=[400, 0, 0])
    # the unit moves as close to straight away as two joints allow: more than eq. 8's
    c = fake.jacobian[0]
    assert compare.normal_fraction(c, expected) > compare.normal_fraction(c, 0.4 * TILE[0])
    assert not client.set_parameters('reflex_mixer', reaction='sideways')[0].successful
    client.set_parameters('reflex_mixer', reaction='lateral_eq8')
    fake.jacobian = None
    settle(client, fake, [0.0, 0.0], proximity=[0, 0, 0])


def test_joint_name_map_puts_the_tiles_columns_on_the_robots_joints(mixer):
    """The tile names j1, j2 (the map's); the arm's driver r1, r2, r3, in its own order."""
    bringup, client, fake = mixer
    bringup.nodes.pop('reflex_mixer').stop()
    node = bringup.start('reflex_mixer', **ARM, use_sim_time=False, joints=['r2', 'r3', 'r1'],
                         joint_name_map=['j1=r1', 'j2=r2'], stale_timeout_s=0.5,
                         tile_timeout_s=2.0, max_velocity_rad_s=0.5)
    client.wait(lambda: '3 skin units' in node.output(), 30.0, 'the new mixer')
    settle(client, fake, 0.4 * np.array([TILE[0, 1], 0.0, TILE[0, 0]]), proximity=[400, 0, 0])
    # the joint the tile lacks is named, with the tile's joints and the mapping
    assert ("joints ['r3'] are not in the tile, which has ['j1', 'j2']: they get zero "
            'velocity (joint_name_map: j1=r1, j2=r2)') in node.output()
    settle(client, fake, [0.0, 0.0, 0.0], proximity=[0, 0, 0])
    bringup.check_alive()


def test_a_clock_that_jumps_back_resets_the_ages_and_stale_frames_still_stop_the_arm(graph):
    """
    Issue #12: a bag played twice in a row takes sim time back.

    Before, every age measured against the old time was negative: frames that stopped
    after the jump were never stale, so the arm kept its last reaction.
    """
    bringup, client = graph
    ns = '/replayed'
    publish_joint_states(client, ns)
    node = bringup.nodes['replayed_mixer'] = NodeProcess(
        'reflex_mixer', {**ARM, 'joints': JOINTS, 'modalities': ['proximity'],
                         'stale_timeout_s': 0.2, 'tile_timeout_s': 60.0},
        bringup.env, bringup.log_dir, use_sim_time=True, name='replayed_mixer', namespace=ns)
    pub, clock_pub, commands = feed_sim_time_mixer(client, ns, node)

    def play(t_ns, steps, touched):
        """Advance the clock 2 ms a step from t_ns; with a touch frame each step if touched."""
        for k in range(steps):
            t_ns += 2_000_000
            clock_pub.publish(Clock(clock=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)))
            if touched:
                if k % 25 == 0:
                    pub[messages.ACTIVE_TILE].publish(to_multiarray(TILE, ('unit', 'dof')))
                    pub[messages.ACTIVE_TILE_INFO].publish(String(data=info_yaml()))
                pub[messages.SKIN_PROXIMITY].publish(
                    to_multiarray(np.array([400.0, 0.0, 0.0]), ('unit',)))
            client.spin_for(0.002)
        return t_ns

    play(100 * 10**9, 150, touched=True)
    client.wait(lambda: commands and np.allclose(commands[-1], 0.4 * TILE[0], atol=1e-6),
                10.0, 'the reaction')
    # the bag again: time back to 10 s, and the frames stop
    count = len(commands)
    t_ns = play(10 * 10**9, 250, touched=False)
    client.wait(lambda: len(commands) > count and not np.any(commands[-1]), 10.0,
                'a zero command: stale frames stop the arm')
    assert 'time jumped back' in node.output()
    # and the mixer reacts on the new time as on the old
    play(t_ns, 150, touched=True)
    client.wait(lambda: np.allclose(commands[-1], 0.4 * TILE[0], atol=1e-6), 10.0,
                'the reaction after the jump')
    bringup.nodes.pop('replayed_mixer').stop()


def test_the_mixer_reacts_to_the_union_of_skin_branches_and_a_silent_branch_stops_it(graph):
    """Issue #9: two bridges (branches a and b) on the same topics, one mixer."""
    bringup, client = graph
    ns = '/branched'
    publish_joint_states(client, ns)
    node = bringup.nodes['branched_mixer'] = NodeProcess(
        'reflex_mixer', {**ARM, 'joints': JOINTS, 'modalities': ['proximity', 'vibration'],
                         'stale_timeout_s': 0.3, 'tile_timeout_s': 60.0},
        bringup.env, bringup.log_dir, use_sim_time=False, name='branched_mixer',
        namespace=ns)
    pub = {}
    for name, topic, msg_type, qos in (
            ('units_a', messages.SKIN_UNITS, UInt16MultiArray, messages.LATCHED),
            ('units_b', messages.SKIN_UNITS, UInt16MultiArray, messages.LATCHED),
            ('units_c', messages.SKIN_UNITS, UInt16MultiArray, messages.LATCHED),
            ('prox', messages.SKIN_PROXIMITY, Float32MultiArray, messages.RELIABLE),
            ('accel', messages.SKIN_ACCEL, Float32MultiArray, messages.RELIABLE),
            ('tile', messages.ACTIVE_TILE, Float32MultiArray, messages.LATCHED),
            ('info', messages.ACTIVE_TILE_INFO, String, messages.LATCHED)):
        # the tile from a node named map_server: the mixer takes it from that node only
        publisher = client.named_node('map_server', ns) if name in ('tile', 'info') \
            else client.node
        pub[name] = publisher.create_publisher(msg_type, f'{ns}/{topic}', qos)
    # units 1, 2 on branch a, 3 on branch b: the union is the tile's [1, 2, 3]
    pub['units_b'].publish(to_multiarray(np.array([3]), ('unit:b',), UInt16MultiArray))
    pub['units_a'].publish(to_multiarray(np.array([1, 2]), ('unit:a',), UInt16MultiArray))
    pub['tile'].publish(to_multiarray(TILE, ('unit', 'dof')))
    pub['info'].publish(String(data=info_yaml()))
    commands = []
    client.subscribe(Float64MultiArray, f'{ns}/{messages.COMMANDS}', messages.RELIABLE,
                     on_message=lambda msg: commands.append(np.array(msg.data)))
    client.wait(lambda: '3 skin units: [1, 2, 3] (branches' in node.output(), 30.0,
                'the union of both branches')

    def play(duration_s, prox_a, prox_b):
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            for label, prox in (('unit:a', prox_a), ('unit:b', prox_b)):
                if prox is not None:
                    pub['prox'].publish(to_multiarray(np.array(prox, dtype=float), (label,)))
                    pub['accel'].publish(to_multiarray(np.array([GRAVITY] * len(prox)),
                                                       (label, 'axis')))
            client.spin_for(0.005)

    def settle(expected, prox_a, prox_b):
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:
            play(0.1, prox_a, prox_b)
            if commands and np.allclose(commands[-1], expected, atol=1e-6):
                return
        raise AssertionError(f'command {commands[-1:]} never became {expected}')

    settle(0.4 * TILE[2], [0, 0], [400])                 # unit 3, on branch b
    settle(0.4 * (TILE[0] + TILE[2]), [400, 0], [400])   # one unit of each
    # a quiet spell (an exploration's) longer than the stale timeout, frames dropped
    # unread, and back: no branch is taken for silent when the frames come again
    # (what the mixer says from here on: before it, a starved test process may have let a
    # branch go silent for real, on a host that took much of a run's CPU)
    from std_srvs.srv import SetBool
    react = f'{ns}/branched_mixer/react'
    start = len(node.output())
    assert client.call(SetBool, react, SetBool.Request(data=False)).success
    play(0.6, [0, 0], [0])
    assert client.call(SetBool, react, SetBool.Request(data=True)).success
    play(0.1, [400, 0], None)        # branch a first: b has the stale timeout to follow
    settle(0.4 * TILE[2], [0, 0], [400])
    assert 'sent no frame' not in node.output()[start:]
    # branch b goes silent while a goes on: its units cannot sense, the arm stops
    count = len(commands)
    play(1.0, [400, 0], None)
    assert len(commands) > count and not np.any(commands[-1])
    assert "skin branches ['b'] sent no frame for over 0.3 s: zero velocity" in node.output()
    # a list without dims is the one unnamed bridge's (a hand-typed `ros2 topic pub`), and
    # a branch that names another's units is refused; the union stays as it was
    pub['units_c'].publish(UInt16MultiArray(data=[1]))
    client.wait(lambda: 'branch (unnamed) names units [1], which branch a has' in
                node.output(), 10.0, 'the unnamed one refused')
    pub['units_c'].publish(to_multiarray(np.array([2, 9]), ('unit:c',), UInt16MultiArray))
    client.wait(lambda: 'branch c names units [2], which branch a has' in node.output(),
                10.0, 'the refusal')
    settle(0.4 * TILE[0], [400, 0], [0])
    bringup.check_alive()
    bringup.nodes.pop('branched_mixer').stop()


@pytest.fixture
def lone_mixer():
    """
    Yield (mixer, spin, client): a ReflexMixer of this process and a client, alone in a domain.

    ``spin()`` runs the mixer's executor once (up to 50 ms) and the client's callbacks.
    A domain of its own: no reader of this module's markers is there.
    """
    import rclpy
    from skin_reflex.bringup.domains import next_domain_id
    from rclpy.executors import SingleThreadedExecutor
    from skin_reflex.nodes.reflex_mixer import ReflexMixer
    from skin_reflex.clients.graph_client import GraphClient
    domain = next_domain_id()
    rclpy.init(args=['--ros-args', '-p', 'use_sim_time:=false', '-p', f'joints:={JOINTS}',
                     '--log-level', 'warn'], domain_id=domain)
    client = GraphClient('lone_mixer_client', env_domain_id=domain)
    try:
        node = ReflexMixer()
        executor = SingleThreadedExecutor()
        executor.add_node(node)

        def spin():
            executor.spin_once(timeout_sec=0.05)
            client.spin(0.0)
        yield node, spin, client
        executor.shutdown()
        node.close()
        node.destroy_node()
    finally:
        client.close()
        rclpy.shutdown()


def give_units_and_tile_info(node, table=TILE, jacobian=None):
    """Hand an in-process mixer the unit list and tile 0's info, as bridge and map server."""
    node.on_units(to_multiarray(np.array(UNITS), ('unit',), UInt16MultiArray))
    node.on_tile_info(String(data=info_yaml(table, jacobian)))


def test_the_same_tile_again_keeps_the_tile_in_command_order(lone_mixer):
    # the map server republishes the active tile every 100 ms; made again in the mixer's
    # order on the next reacting frame, at 1260 x 50 that frame waited milliseconds, and
    # bench_latency saw fewer touched frames commanded within 1 ms
    node, _, _ = lone_mixer
    give_units_and_tile_info(node)
    node.on_tile(to_multiarray(TILE, ('unit', 'dof')))
    mapped = node.mixer.mapped_tile()
    node.on_tile(to_multiarray(TILE, ('unit', 'dof')))
    assert node.mixer.mapped_tile() is mapped
    node.on_tile(to_multiarray(-TILE, ('unit', 'dof')))      # a new tile's table ...
    assert node.mixer.mapped_tile() is mapped
    node.on_tile_info(String(data=info_yaml(-TILE)))        # ... and its info: made again
    assert np.allclose(node.mixer.mapped_tile(), -TILE, atol=1e-6)     # (float32 on the wire)


def test_the_tile_in_force_keeps_its_jacobians_until_another_tile_is_complete(lone_mixer):
    # the map server sends tile, Jacobians and info every 100 ms: a frame between the
    # tile and its Jacobians took them for another tile's, and normal_dls fell back to
    # eq. 8 (the demo's warning "the active tile has no Jacobians")
    node, _, _ = lone_mixer
    jacobian = np.arange(18, dtype=float).reshape(3, 3, 2) / 100.0
    give_units_and_tile_info(node, TILE, jacobian)
    node.on_tile(to_multiarray(TILE, ('unit', 'dof')))
    node.on_jacobian(to_multiarray(jacobian, ('unit', 'axis', 'dof')))
    assert np.allclose(node.mixer.tile_jacobian(), jacobian, atol=1e-6)
    time.sleep(0.2)
    node.on_tile(to_multiarray(TILE, ('unit', 'dof')))     # the same, its Jacobians to come
    assert np.allclose(node.mixer.tile_jacobian(), jacobian, atol=1e-6)
    node.on_tile(to_multiarray(-TILE, ('unit', 'dof')))    # another tile's table: the one in
    node.on_tile_info(String(data=info_yaml(-TILE, -jacobian)))     # force until complete
    assert np.allclose(node.mixer.tile_jacobian(), jacobian, atol=1e-6)
    assert np.allclose(node.mixer.mapped_tile(), TILE, atol=1e-6)
    node.on_jacobian(to_multiarray(-jacobian, ('unit', 'axis', 'dof')))
    assert np.allclose(node.mixer.tile_jacobian(), -jacobian, atol=1e-6)
    assert np.allclose(node.mixer.mapped_tile(), -TILE, atol=1e-6)


def test_the_markers_timer_runs_only_while_the_markers_have_a_reader(lone_mixer):
    # every executor wake-up holds the GIL the reaction loop needs: a marker timer for
    # nobody (and the watchdog at 20 Hz) had touched frames commanded late in
    # bench_latency, more of them at 1260 units (its full refresh every 2 s)
    from skin_reflex.clients.graph_client import wait_until
    node, spin, client = lone_mixer
    spin()
    assert node.markers.timer.is_canceled()
    reader = client.node.create_subscription(MarkerArray, messages.MARKERS,
                                             lambda msg: None, 10)
    wait_until(lambda: not node.markers.timer.is_canceled(), 30.0, spin,
               'the markers timer running for a reader')
    client.node.destroy_subscription(reader)
    wait_until(node.markers.timer.is_canceled, 30.0, spin,
               'the markers timer stopped without one')


def test_a_new_reader_gets_a_whole_skin_of_markers_a_hundred_at_a_time(lone_mixer):
    # a MarkerArray is converted in one C call that holds the GIL: 1260 markers at once
    # (every 2 s, until then) stalled the reaction loop for a whole message with RViz open
    from skin_reflex.clients.graph_client import wait_until
    from skin_reflex.nodes.reflex_mixer_markers import MARKER_CHUNK
    node, spin, client = lone_mixer
    units = list(range(1, 251))
    node.on_units(to_multiarray(np.array(units), ('unit',), UInt16MultiArray))
    sizes, ids = [], set()

    def on_markers(msg):
        sizes.append(len(msg.markers))
        ids.update(m.id for m in msg.markers)
    client.node.create_subscription(MarkerArray, messages.MARKERS, on_markers, 100)
    wait_until(lambda: ids == set(units), 60.0, spin, 'every marker')
    assert max(sizes) <= MARKER_CHUNK and len(sizes) >= 3, sizes
    count = len(sizes)
    for _ in range(20):     # four ticks: nothing changed, nothing sent again
        spin()
    client.spin_for(0.2)
    assert len(sizes) == count, sizes[count:]


def namespaced_mixer(graph, ns, tile=True, **params):
    """
    Start a reflex_mixer in ns beside this module's, its inputs stood in for; the tile too.

    Return (the node, the stand-ins' publishers, the commands it sends, the Event that
    ends its joint states).
    """
    bringup, client = graph
    stop_states = publish_joint_states(client, ns)
    node = bringup.nodes[ns] = NodeProcess(
        'reflex_mixer', {**ARM, 'joints': JOINTS, 'modalities': ['proximity'],
                         'stale_timeout_s': 0.5, 'tile_timeout_s': 60.0, **params},
        bringup.env, bringup.log_dir, use_sim_time=False, name='reflex_mixer', namespace=ns)
    pub = stand_in_publishers(client, ns)
    commands = []
    client.subscribe(Float64MultiArray, f'{ns}/{messages.COMMANDS}', messages.RELIABLE,
                     on_message=lambda msg: commands.append(np.array(msg.data)))
    pub[messages.SKIN_UNITS].publish(to_multiarray(np.array(UNITS), ('unit',),
                                                   UInt16MultiArray))
    if tile:
        publish_tile(pub)
    return node, pub, commands, stop_states


def publish_tile(pub):
    pub[messages.ACTIVE_TILE].publish(to_multiarray(TILE, ('unit', 'dof')))
    pub[messages.ACTIVE_TILE_INFO].publish(String(data=info_yaml()))


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_a_mixer_that_shuts_down_while_commanding_the_arm_stops_it_first(graph, signum):
    """
    Issue #34: a velocity controller keeps the last command it got.

    Shut down while a touch moved the arm, the mixer left its last reaction in force; it
    now sends zero on the way out, from a context of its own once the signal has shut its
    own down.
    """
    bringup, client = graph
    ns = f'/stopping_{signum.name.lower()}'
    node, pub, commands, _ = namespaced_mixer(graph, ns)
    touched = to_multiarray(np.array([400.0, 0.0, 0.0]), ('unit',))
    deadline = time.monotonic() + 30.0
    while not (commands and np.allclose(commands[-1], 0.4 * TILE[0], atol=1e-6)):
        assert time.monotonic() < deadline, node.output()
        pub[messages.SKIN_PROXIMITY].publish(touched)
        client.spin_for(0.005)
    node.process.send_signal(signum)
    while node.process.poll() is None:       # the touch goes on while it shuts down
        assert time.monotonic() < deadline + 30.0
        pub[messages.SKIN_PROXIMITY].publish(touched)
        client.spin_for(0.005)
    client.spin_for(0.5)
    assert node.process.returncode == 0
    # ramped to zero on the way out, or (the context gone first) zero from a context of
    # its own
    assert not np.any(commands[-1]), commands[-3:]
    bringup.nodes.pop(ns).stop()


@pytest.mark.parametrize('case', ['missing', 'malformed', 'other_joints', 'other_robot'])
def test_a_joint_limits_file_that_cannot_serve_is_said_in_one_line_and_nothing_moves(
        graph, tmp_path, case):
    # (and a robot_urdf whose joints are not the arm's: the installed KUKA for j1, j2)
    bringup, client = graph
    path = tmp_path / 'joint_limits.yaml'
    says = {'missing': f'cannot read joint_limits_file {path}: No such file',
            'malformed': 'not valid YAML',
            'other_joints': "names joints ['elbow']",
            'other_robot': "joints ['j1', 'j2'] are not moving joints of robot_urdf"}[case]
    if case == 'malformed':
        path.write_text('joint_limits: {{{\n')
    elif case == 'other_joints':
        path.write_text('joint_limits:\n  elbow:\n    has_acceleration_limits: true\n'
                        '    max_acceleration: 1.0\n')
    ns = f'/limits_{case}'
    node, pub, commands, stop_states = namespaced_mixer(
        graph, ns, **({'robot_urdf': ''} if case == 'other_robot' else
                      {'joint_limits_file': str(path)}))
    touched = to_multiarray(np.array([400.0, 0.0, 0.0]), ('unit',))
    try:
        deadline = time.monotonic() + 30.0
        while 'no motion: ' not in node.output() or says not in node.output():
            assert time.monotonic() < deadline, node.output()
            pub[messages.SKIN_PROXIMITY].publish(touched)
            client.spin_for(0.005)
        for _ in range(200):                 # a touch of 1 s more: still nothing moves
            pub[messages.SKIN_PROXIMITY].publish(touched)
            client.spin_for(0.005)
        assert not any(np.any(c) for c in commands), commands[-3:]
        assert node.output().count(says) == 1, node.output()
        assert node.alive()
    finally:
        stop_states.set()
        bringup.nodes.pop(ns).stop()


def test_bad_tasks_and_a_task_with_a_blind_skin_are_said_in_one_line_each_and_move_nothing(
        graph):
    bringup, client = graph
    ns = '/task_inputs'
    node, pub, commands, stop_states = namespaced_mixer(graph, ns, tile=False,
                                                        max_velocity_rad_s=0.5)
    task_pub = client.node.create_publisher(Float64MultiArray, f'{ns}/reflex_mixer/task_commands',
                                            messages.RELIABLE)
    untouched = to_multiarray(np.array([30.0, 30.0, 30.0]), ('unit',))

    def drive(task, says, seconds=30.0):
        deadline = time.monotonic() + seconds
        while says not in node.output():
            assert time.monotonic() < deadline, (says, node.output()[-2000:])
            task_pub.publish(Float64MultiArray(data=task))
            pub[messages.SKIN_PROXIMITY].publish(untouched)
            client.spin_for(0.005)
    try:
        client.wait(lambda: task_pub.get_subscription_count() > 0, 30.0, "the mixer's task")
        # no tile yet: a task alone, without the skin's protection, moves nothing
        drive([0.2, 0.1], 'no tile: no motion')
        client.spin_for(0.3)
        publish_tile(pub)
        for task, says in (([0.1], 'task command refused: 1 values for the 2 joints'),
                           ([math.nan, 0.0], 'task command refused: NaN or infinite values'),
                           ([3.0, 0.0], 'beyond their limits')):
            drive(task, says)
        assert not any(np.any(c) for c in commands), commands[-3:]
        # a good one then passes: the inputs were refused, not the task input itself
        deadline = time.monotonic() + 30.0
        while not (commands and np.allclose(commands[-1], [0.2, 0.1], atol=1e-6)):
            assert time.monotonic() < deadline, (commands[-3:], node.output()[-2000:])
            task_pub.publish(Float64MultiArray(data=[0.2, 0.1]))
            pub[messages.SKIN_PROXIMITY].publish(untouched)
            client.spin_for(0.005)
        # a dead unit (its row NaN, as the bridge sends it): the task ramps to a stop
        dead = to_multiarray(np.array([30.0, math.nan, 30.0]), ('unit',))
        deadline = time.monotonic() + 30.0
        while not ('task stopped: units [2] send no proximity' in node.output()
                   and commands and not np.any(commands[-1])):
            assert time.monotonic() < deadline, (commands[-3:], node.output()[-2000:])
            task_pub.publish(Float64MultiArray(data=[0.2, 0.1]))
            pub[messages.SKIN_PROXIMITY].publish(dead)
            client.spin_for(0.005)
        assert node.alive()
    finally:
        stop_states.set()
        bringup.nodes.pop(ns).stop()
