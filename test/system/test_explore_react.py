"""
The whole loop over DDS with the real nodes and the real pybullet sim.

Explore a pose, then touch units and measure in the sim how they move along their normals.
"""

import signal
import time
from types import SimpleNamespace

import numpy as np
import pytest
from sensor_msgs.msg import JointState
from skin_reflex.core.smmap import SensoryMotorMap
from skin_reflex.demo.trials import STRONGER, TouchTrials
from skin_reflex.ros import messages
from skin_reflex.ros.polling import PolledReader
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import SetBool, Trigger
import yaml

pytestmark = pytest.mark.sim

ROW = {u: u - 1 for u in range(1, 16)}    # the sim's units are 1..15 in order
# the map names the joints otherwise than the arm does, as a map explored in simulation
# and used on a real arm would: every node that reads the map maps the names
MAP_JOINTS = [f'arm_{k}' for k in range(1, 8)]
JOINT_NAME_MAP = [f'arm_{k}=lbr_iiwa_joint_{k}' for k in range(1, 8)]


@pytest.fixture(scope='module')
def system(graph, domain_id, tmp_path_factory):
    bringup, client = graph
    map_file = str(tmp_path_factory.mktemp('map') / 'map.yaml')
    port = 42000 + domain_id
    bringup.start('kuka_sim', skin_port=port)
    bringup.start('skin_bridge', listen_port=port)
    bringup.start('map_server', map_file=map_file, joint_name_map=JOINT_NAME_MAP)
    bringup.start('reflex_mixer', joint_name_map=JOINT_NAME_MAP)
    bringup.start('pose_explorer', joint_name_map=JOINT_NAME_MAP)
    trials = TouchTrials(client, list(range(1, 16)))
    client.subscribe(String, messages.ACTIVE_TILE_INFO, messages.LATCHED)
    trials.wait_ready()
    answer = client.call(Trigger, '/pose_explorer/explore', timeout_s=400.0)
    assert answer.success, answer.message
    return SimpleNamespace(bringup=bringup, client=client, trials=trials, map_file=map_file,
                           port=port)


def back_to_pose(client):
    """Return the arm to the explored pose (the explorer's ~/return_to_pose)."""
    back = client.call(Trigger, '/pose_explorer/return_to_pose', timeout_s=120.0)
    assert back.success, back.message


def touch(client, trials, units, measured=11):
    """Return how far unit 11 moved along its normal for a touch, from the explored pose."""
    back_to_pose(client)
    return trials.touch(units, duration_s=0.15)[measured]


def test_exploring_a_pose_gives_the_papers_fig8_result(system):
    smmap = SensoryMotorMap.load(system.map_file)
    assert len(smmap) == 1 and smmap.su_ids == tuple(range(1, 16))
    assert smmap.dof_names == tuple(MAP_JOINTS)      # the explorer stores the map's names
    lateral = smmap.tiles[0].lateral
    top = lateral[[ROW[u] for u in (11, 12, 13, 14)]]
    # units 11-14 side by side on one face: nearly the same weights on the joints that
    # move them (a joint that barely moves them gives eq. 6 a noisy ratio, as the paper's
    # Fig. 8 shows too)
    strong = np.abs(top.mean(axis=0)) > 0.2
    assert strong.sum() >= 2
    assert np.max(np.abs(top - top.mean(axis=0))[:, strong]) < 0.12
    assert np.linalg.norm(top.mean(axis=0)) > 0.5
    # unit 10 on the opposite face: the opposite sign where the weights are large
    assert np.all(np.sign(lateral[ROW[10], strong]) == -np.sign(top.mean(axis=0)[strong]))
    # unit 4, three DoFs from the base: moved by joint 2 above all (the paper's finding)
    assert np.argmax(np.abs(lateral[ROW[4]])) == 1
    # the paper's weights, and beside them the regression's Jacobians of the same records
    tile = smmap.tiles[0]
    assert tile.method == 'paper_eq6' and tile.jacobian.shape == (15, 3, len(MAP_JOINTS))
    assert np.abs(tile.jacobian[ROW[11], :, 1]).max() > 0.05   # joint 2 moves unit 11


def test_touching_unit_11_moves_it_away_inverted_toward_inhibited_not(system):
    """The hand is on the unit's +z side: evading is a motion along -normal."""
    bringup, client, trials = system.bringup, system.client, system.trials
    psi = client.get_parameters('reflex_mixer', 'psi.proximity')[0]
    away = touch(client, trials, [11])
    assert away < -0.005, away
    client.call(Trigger, '/reflex_mixer/proximity/invert')
    toward = touch(client, trials, [11])
    assert toward > 0.005, toward
    client.call(Trigger, '/reflex_mixer/proximity/inhibit')
    still = touch(client, trials, [11])
    # what is left is the velocity-controlled arm settling at rest, not a reaction
    assert abs(still) < 0.1 * abs(away), (still, away)
    client.call(Trigger, '/reflex_mixer/proximity/activate')
    # the gain inhibiting kept is the one activating gives back; how far a touch of 0.15
    # s of sim time moves the unit is no measure of it: the ramp gains a period's
    # acceleration a command, and a busy machine (the suite's other workers) gives
    # fewer commands in it (-13 mm away, -25 mm again in one CI run)
    assert client.get_parameters('reflex_mixer', 'psi.proximity')[0] == psi
    again = touch(client, trials, [11])
    assert again < -0.005, (again, away)
    bringup.check_alive()


def touch_commanded(client, trials, units):
    """touch(), and the fastest command in it (``TouchTrials.touch_commanded``)."""
    back_to_pose(client)
    moved, fastest = trials.touch_commanded(units, duration_s=0.15)
    return moved[11], fastest


def test_more_units_react_more_and_opposite_units_cancel(system):
    """Eq. 8 sums the units' reactions: four units side by side command a faster evasion."""
    client, trials = system.client, system.trials
    alone, alone_speed = touch_commanded(client, trials, [11])
    together, together_speed = touch_commanded(client, trials, [11, 12, 13, 14])
    opposite = touch(client, trials, [10, 11])
    assert together < 0 and alone < 0, (together, alone)
    assert together_speed > STRONGER * alone_speed, (together_speed, alone_speed)
    assert abs(opposite) < 0.5 * abs(alone), (opposite, alone)


def test_psi_set_through_set_parameters(system):
    client, trials = system.client, system.trials
    refused = client.set_parameters('reflex_mixer', **{'psi.proximity': [0.4, 0.4, 0.4]})[0]
    assert not refused.successful and 'needs 1 or 15' in refused.reason
    assert client.set_parameters('reflex_mixer', **{'psi.proximity': [0.0]})[0].successful
    assert client.get_parameters('reflex_mixer', 'psi.proximity')[0] == [0.0]
    alone = touch(client, trials, [11])
    assert client.set_parameters('reflex_mixer', **{'psi.proximity': [0.4]})[0].successful
    evade = touch(client, trials, [11])
    assert abs(alone) < 0.1 * abs(evade), (alone, evade)


def commands(client, on_message=None):
    """Subscribe to the mixer's commands for a with block (1 kHz while it reacts)."""
    return client.subscribed(Float64MultiArray, messages.COMMANDS, messages.RELIABLE,
                             on_message)


def test_react_switches_the_mixer_between_quiet_and_commanding(system):
    client = system.client
    with commands(client):
        client.wait_for_message(messages.COMMANDS, 10.0)   # keepalive zeros while reacting
        off = client.call(SetBool, '/reflex_mixer/react', SetBool.Request(data=False))
        assert off.success and 'quiet' in off.message
        client.spin_for(0.3)                                 # the last zero command arrives
        count = client.counts[messages.COMMANDS]
        for _ in range(5):                                   # renewed, as the explorer does
            client.call(SetBool, '/reflex_mixer/react', SetBool.Request(data=False))
            client.spin_for(0.2)
        assert client.counts[messages.COMMANDS] == count     # quiet: nothing at all
        on = client.call(SetBool, '/reflex_mixer/react', SetBool.Request(data=True))
        assert on.success
        client.wait_for_message(messages.COMMANDS, 10.0, after=count)


def test_a_bridge_starved_for_a_moment_is_no_stopped_clock(system):
    # a bridge starved of the CPU sends the frames waiting in its socket in a burst: the
    # mixer counted them against the clock's ticks, said the clock had stopped and did not
    # react to a touch (beside a busy loop, test_reflex_everywhere)
    bringup, client = system.bringup, system.client
    bridge, mixer = bringup.nodes['skin_bridge'], bringup.nodes['reflex_mixer']
    start = len(mixer.output())
    with commands(client):
        client.wait_for_message(messages.COMMANDS, 10.0)   # reacting: every frame counted
        for _ in range(3):
            bridge.process.send_signal(signal.SIGSTOP)
            time.sleep(0.2)
            bridge.process.send_signal(signal.SIGCONT)
            client.spin_for(0.5)
        client.wait_for_message(messages.COMMANDS, 10.0)
    assert 'clock has not moved' not in mixer.output()[start:], mixer.output()[start:]


def test_a_restarted_map_server_reloads_the_map_and_selects_the_same_tile(system):
    bringup, client = system.bringup, system.client
    client.call(Trigger, '/pose_explorer/return_to_pose', timeout_s=120.0)
    before = yaml.safe_load(client.wait_for_message(messages.ACTIVE_TILE_INFO).data)
    bringup.nodes['map_server'].stop()
    count = client.counts[messages.ACTIVE_TILE_INFO]
    bringup.start('map_server', map_file=system.map_file, joint_name_map=JOINT_NAME_MAP)
    after = yaml.safe_load(client.wait_for_message(messages.ACTIVE_TILE_INFO, 60.0,
                                                   after=count).data)
    assert after['index'] == before['index'] and after['tiles'] == before['tiles']
    assert after['distance'] == pytest.approx(before['distance'], abs=0.01)
    assert 'loaded 1 tile from' in bringup.nodes['map_server'].output()


def explore_until_second_joint(system):
    """
    Start ~/explore; once the second joint's pattern has begun, return its future.

    And the log position of the start. The moment is read from the explorer's log, not
    its progress topic: this test's own subscriptions may fall a second behind on a busy
    machine.
    """
    client, explorer = system.client, system.bringup.nodes['pose_explorer']
    start = len(explorer.output())
    explore = client.node.create_client(Trigger, '/pose_explorer/explore')
    client.wait(explore.service_is_ready, 30.0, 'the explorer')
    future = explore.call_async(Trigger.Request())
    wait_for_log(explorer, start, 'dof 2/7')
    return future, start


def pause_skin(system, wall_s=1.0, sim_s=0.4):
    """
    Let wall_s of wall time and sim_s of sim time pass (the skin bridge held stopped).

    The explorer takes frames for stopped after skin_timeout_s (0.25 s) of sim time: 1 s
    of wall time alone was 0.25 s of it beside a busy loop (the sim at a quarter of real
    time), and none of three pauses was seen. More than SKIN_RESUME_S (2 s) of wall time
    after that, and the explorer aborts instead of playing the joint again.
    """
    client, trials = system.client, system.trials
    client.spin_for(0.05)       # the newest /clock, not one that waited in the queue
    sim_end, wall_end = trials.sim_time() + sim_s, time.monotonic() + wall_s
    client.wait(lambda: trials.sim_time() >= sim_end and time.monotonic() >= wall_end,
                10.0, f'{sim_s:g} s of sim time')


def wait_for_log(node, start, text, timeout_s=120.0):
    """Wait for text (or one of a tuple) in a node's log after start; fail on an abort."""
    texts = (text,) if isinstance(text, str) else text
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        log = node.output()[start:]
        assert 'aborted' not in log, log
        if any(t in log for t in texts):
            return
        time.sleep(0.005)
    raise TimeoutError(f'no {text!r} in the log of {node.name} in {timeout_s:g} s')


def assert_arm_stops(system):
    """Assert that every joint is still half a second of sim time later."""
    client, trials = system.client, system.trials
    reader = PolledReader(client.node, 'joint_states')
    joint_states = reader.subscribe(JointState, messages.JOINT_STATES, messages.LATEST)
    start = trials.sim_time()
    client.wait(lambda: trials.sim_time() > start + 0.5, 30.0, '0.5 s of sim time')
    client.wait(lambda: joint_states.wait(0.0), 10.0, 'a joint state')
    assert np.max(np.abs(joint_states.newest().velocity)) < 0.01
    reader.close()


def test_ctrl_c_while_exploring_stops_cleanly_and_the_arm_stops(system):
    bringup, client = system.bringup, system.client
    explore_until_second_joint(system)
    explorer = bringup.nodes['pose_explorer']
    mixer_log = bringup.nodes['reflex_mixer'].output
    reacting = mixer_log().count(']: reacting')
    assert explorer.stop() == 0                          # SIGINT, as Ctrl-C
    assert 'Traceback' not in explorer.output()
    assert_arm_stops(system)       # its stop as it ended, or the sim's command timeout
    # the mixer reacts again: the explorer hands it back as it ends, or, had it not
    # (killed), nobody renews the quiet lease and it lapses
    client.wait(lambda: 'quiet lease lapsed' in mixer_log()
                or mixer_log().count(']: reacting') > reacting, 30.0,
                'the mixer to react again')
    with commands(client):
        client.wait(lambda: client.counts[messages.COMMANDS] > 0, 10.0, 'its zero commands')
        assert not any(client.latest[messages.COMMANDS].data)
    bringup.start('pose_explorer', joint_name_map=JOINT_NAME_MAP)


def test_a_pattern_or_method_it_could_not_explore_with_is_refused_at_set_time(system):
    client = system.client
    for values, reason in (({'weight_method': 'sideways'}, 'is not one of'),
                           ({'frequency_hz': 3.0}, 'not a whole number of periods'),
                           ({'window': 'hamming'}, 'unknown window'),
                           ({'amplitude_rad_s': 2.0}, 'exceeds the limit')):
        result = client.set_parameters('pose_explorer', **values)[0]
        assert not result.successful and reason in result.reason, (values, result.reason)
    assert client.get_parameters('pose_explorer', 'frequency_hz')[0] == 2.0
    # one at a time, as `ros2 param set` sets them, through patterns that fit
    for name, value in (('duration_s', 1.0), ('frequency_hz', 3.0), ('frequency_hz', 2.0),
                        ('duration_s', 0.5)):
        assert client.set_parameters('pose_explorer', **{name: value})[0].successful


def urdf_figures(tile):
    """Return a tile's figures against the URDF's kinematics at its pose (core.compare)."""
    from skin_reflex.core.compare import compare_tile
    from skin_reflex.sim.kinematics import Kinematics
    from skin_reflex.ros.paths import default_urdf
    kinematics = Kinematics(default_urdf())
    try:
        pose = {name.replace('arm_', 'lbr_iiwa_joint_'): q
                for name, q in tile.pose_by_name().items()}
        truth = kinematics.tile_truth(pose, tile.su_ids, list(pose))
    finally:
        kinematics.close()
    return compare_tile(tile.lateral, truth, tile.jacobian)


def test_a_regression_tile_and_normal_dls_move_the_touched_unit_straight_away(system):
    """
    Issue #10: a regression tile holds Jacobians; normal_dls moves a unit away on them.

    The tile of each joint in turn, over DDS on the free-running sim, measured against the
    URDF's kinematics: within 5 % (issue #10's target), and eq. 6's signs right wherever
    abs(w*) >= 0.1.
    """
    client, trials = system.client, system.trials
    assert client.set_parameters('pose_explorer', weight_method='regression')[0].successful
    try:
        answer = client.call(Trigger, '/pose_explorer/explore', timeout_s=400.0)
        assert answer.success, answer.message
        # a tile of its own, or in place of one of the same pose: the one of this pose
        tiles = [t for t in SensoryMotorMap.load(system.map_file).tiles
                 if t.method == 'regression']
        assert len(tiles) == 1 and tiles[0].jacobian is not None
        figures = urdf_figures(tiles[0])
        print(f'sequential regression: Jacobian error {figures["jacobian_error"]:.1%}, sign '
              f'{figures["sign_agreement"]:.1%}, mean abs(w - w*) '
              f'{figures["mean_abs_err"]:.4f}')
        assert figures['jacobian_error'] <= 0.05, figures['jacobian_error']
        assert figures['sign_agreement'] >= 0.99, figures['sign_agreement']
        assert figures['mean_abs_err'] <= 0.02, figures['mean_abs_err']
        eq8 = touch(client, trials, [11]), trials.normal_fraction(11)
        assert client.set_parameters('reflex_mixer', reaction='normal_dls')[0].successful
        moved = touch(client, trials, [11])
        fraction = trials.normal_fraction(11)
        print(f'unit 11 touched: lateral_eq8 {1000 * eq8[0]:+.1f} mm along its normal, '
              f'normal fraction {eq8[1]:.3f}; normal_dls {1000 * moved:+.1f} mm, {fraction:.3f}')
        # issue #10 asks 0.9; measured 1.000 at the default pose in six runs (eq. 8: 0.82)
        assert moved < 0 and fraction >= 0.9, (moved, fraction)
    finally:
        client.set_parameters('reflex_mixer', reaction='lateral_eq8')
        client.set_parameters('pose_explorer', weight_method='paper_eq6')


def test_a_simultaneous_exploration_gives_the_urdfs_jacobians_in_two_seconds(system):
    """Issue #10: every joint at once, over DDS, on the sim: Jacobians within 5 %."""
    client = system.client
    refused = client.set_parameters('pose_explorer', excitation='simultaneous')[0]
    assert not refused.successful and 'needs weight_method regression' in refused.reason
    try:
        # one at a time, as ros2 param set sets them: the method first
        results = client.set_parameters('pose_explorer', weight_method='regression',
                                        excitation='simultaneous')
        assert all(r.successful for r in results), [r.reason for r in results]
        before = {t.duration_s for t in SensoryMotorMap.load(system.map_file).tiles}
        start = len(system.bringup.nodes['pose_explorer'].output())
        answer = client.call(Trigger, '/pose_explorer/explore', timeout_s=400.0)
        assert answer.success, answer.message
    finally:
        client.set_parameters('pose_explorer', excitation='sequential',
                              weight_method='paper_eq6')
    # a pattern played again (the explorer fell behind the arm: a busy machine) counts
    attempts = 1 + system.bringup.nodes['pose_explorer'].output()[start:].count(
        'all 7 dofs at once (retry')
    tiles = [t for t in SensoryMotorMap.load(system.map_file).tiles
             if t.method == 'regression' and t.duration_s not in before]
    assert len(tiles) == 1, [(t.method, t.duration_s) for t in tiles]
    tile = tiles[0]
    figures = urdf_figures(tile)
    print(f'simultaneous: {tile.duration_s:.2f} s of sim time, Jacobian error '
          f'{figures["jacobian_error"]:.1%}, sign {figures["sign_agreement"]:.1%}, spurious '
          f'{figures["spurious"]:.4f}')
    # the record takes 1.8 s; waiting for its last frames and the computing add a little
    # (the moves back to the pose are not counted). The sim runs free here: how much
    # depends on the machine's load, so the bound is loose (measured 1.85-1.87 s)
    assert 1.8 <= tile.duration_s < 3.0 * attempts
    assert figures['jacobian_error'] <= 0.05
    assert figures['sign_agreement'] >= 0.95


def command_direction(client, trials, units):
    """Return the mean command, normalised, of a touch of units from the explored pose."""
    back_to_pose(client)
    seen = []     # the mixer's commands of the touch, not the explorer's of the way back
    with commands(client, on_message=lambda msg: seen.append(np.array(msg.data))):
        trials.touch(units, duration_s=0.15)
    moving = [c for c in seen if np.any(c)]
    assert moving, 'no command for the touch'
    mean = np.mean(moving, axis=0)
    return mean / np.linalg.norm(mean)


def test_unit_lists_from_another_node_leave_the_reflex_as_it_was(system):
    """
    Issue #20: a reversed list, or one of 100,000 ids, from a second publisher.

    It gave the mixer and the explorer a new unit order: a touch of unit 11 then moved
    other joints (cosine 0.017 against the touch before). The list counts only from the
    node that sends the skin frames, the bridge.
    """
    from std_msgs.msg import UInt16MultiArray
    bringup, client, trials = system.bringup, system.client, system.trials
    before = command_direction(client, trials, [11])
    stray = []
    for name, ids in (('stray_units', list(range(15, 0, -1))),
                      ('stray_many_units', [k % 65536 for k in range(100_000)])):
        node = client.named_node(name)
        publisher = node.create_publisher(UInt16MultiArray, messages.SKIN_UNITS,
                                          messages.LATCHED)
        publisher.publish(UInt16MultiArray(data=ids))    # no dims, as ros2 topic pub sends it
        stray.append((node, publisher))
    try:
        for node in ('reflex_mixer', 'pose_explorer'):
            log = bringup.nodes[node].output
            client.wait(lambda: all(f'a unit list from /{name} on /skin/units refused' in log()
                                    for name in ('stray_units', 'stray_many_units')), 30.0,
                        f'the refusals of {node}')
        after = command_direction(client, trials, [11])
        assert float(before @ after) > 0.99, (before, after)
        assert '15 skin units: [15, 14' not in bringup.nodes['reflex_mixer'].output()
    finally:
        for node, publisher in stray:
            node.destroy_publisher(publisher)


def test_clocks_below_zero_are_dropped_and_the_system_goes_on(system):
    """
    Issue #20: a /clock of -5 s killed the clock thread of every node on sim time.

    The map server's tile info stopped, every exploration aborted. It is dropped now, and
    the second publisher of /clock is named.
    """
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock
    bringup, client = system.bringup, system.client
    node = client.named_node('stray_clock')
    stray = node.create_publisher(Clock, messages.CLOCK, 10)
    try:
        for _ in range(5):
            stray.publish(Clock(clock=Time(sec=-5)))
            client.spin_for(0.05)
        for name in ('map_server', 'reflex_mixer', 'pose_explorer', 'skin_bridge'):
            log = bringup.nodes[name].output
            client.wait(lambda: 'a time below zero' in log() and '2 publishers of /clock, from '
                        '/kuka_sim, /stray_clock' in log(), 30.0, f'what {name} says')
        count = client.counts[messages.ACTIVE_TILE_INFO]
        client.wait(lambda: client.counts[messages.ACTIVE_TILE_INFO] > count + 10, 10.0,
                    'the tile info going on')
        results = client.set_parameters('pose_explorer', weight_method='regression',
                                        excitation='simultaneous')
        assert all(r.successful for r in results), [r.reason for r in results]
        answer = client.call(Trigger, '/pose_explorer/explore', timeout_s=400.0)
        assert answer.success and 'tile' in answer.message, answer.message
    finally:
        client.set_parameters('pose_explorer', excitation='sequential',
                              weight_method='paper_eq6')
        node.destroy_publisher(stray)
    for process in bringup.nodes.values():
        assert 'Traceback' not in process.output(), (process.name, process.output()[-3000:])


def test_four_explore_requests_at_once_are_answered_at_once_but_one(system):
    """Issue #20: each request waited in a queue, to run a whole exploration in turn."""
    client = system.client
    results = client.set_parameters('pose_explorer', weight_method='regression',
                                    excitation='simultaneous')
    assert all(r.successful for r in results), [r.reason for r in results]
    callers = [client.node.create_client(Trigger, '/pose_explorer/explore') for _ in range(4)]
    try:
        for caller in callers:
            client.wait(caller.service_is_ready, 30.0, 'the explorer')
        answered = []
        futures = [caller.call_async(Trigger.Request()) for caller in callers]
        for future in futures:
            future.add_done_callback(lambda f: answered.append(f.result()))
        client.wait(lambda: len(answered) == 4, 400.0, 'the four answers')
    finally:
        for caller in callers:
            client.node.destroy_client(caller)
        client.set_parameters('pose_explorer', excitation='sequential',
                              weight_method='paper_eq6')
    # three at once, while the fourth explored; then the fourth, its tile stored
    busy, explored = answered[:3], answered[3]
    assert all(not a.success and a.message.startswith('already exploring') for a in busy), \
        [a.message for a in answered]
    assert explored.success, explored.message


def test_a_second_joint_states_publisher_is_named_and_nothing_is_explored(system):
    from sensor_msgs.msg import JointState
    client = system.client
    node = client.named_node('stray_arm')
    stray = node.create_publisher(JointState, messages.JOINT_STATES, 10)
    try:
        client.wait(lambda: client.node.count_publishers('/joint_states') == 2, 30.0,
                    'the second publisher')
        answer = client.call(Trigger, '/pose_explorer/explore', timeout_s=120.0)
    finally:
        node.destroy_publisher(stray)
    assert not answer.success
    assert '/joint_states has 2 publishers (/kuka_sim, /stray_arm)' in answer.message, \
        answer.message


def fresh_reflex_path(system):
    """
    Put a new skin bridge and reflex_mixer in the place of a mixer SIGSTOPped for seconds.

    Fast DDS's shared-memory transport takes a port whose reader does not answer within
    its health check (1 s) for a dead process's and makes it anew (eProsima/Fast-DDS#5053),
    and that recovery can leave the writer sending to it stuck (#6484): a mixer stopped
    that long may come back deaf, and the bridge that sent it frames may send no more.
    Seen in CI (after the first test below the mixer answered no request) and beside a
    busy loop (a new mixer alone heard no unit list in 60 s). Returned once the
    explorer's ~/return_to_pose (a move the explorer sends as the mixer's task) reached the
    new mixer: an explorer that does not see a mixer moves without one.
    """
    bringup, client = system.bringup, system.client
    bringup.nodes['reflex_mixer'].stop()
    bringup.nodes['skin_bridge'].stop()
    bringup.start('skin_bridge', listen_port=system.port)
    mixer = bringup.start('reflex_mixer', joint_name_map=JOINT_NAME_MAP)
    client.wait(lambda: '15 skin units' in mixer.output(), 60.0, 'the new mixer')
    deadline = time.monotonic() + 60.0
    while 'task commands on ~/task_commands' not in mixer.output():
        assert time.monotonic() < deadline, "the explorer's task never reached the new mixer"
        back = client.call(Trigger, '/pose_explorer/return_to_pose', timeout_s=120.0)
        assert back.success, back.message


def test_an_explorer_whose_mixer_does_not_answer_moves_nothing(system):
    # the demo once explored both key poses beside a mixer that never heard its react
    # request, the mixer's zero commands among the patterns (a Jacobian column zeroed)
    bringup, client = system.bringup, system.client
    mixer, explorer = bringup.nodes['reflex_mixer'], bringup.nodes['pose_explorer']
    start = len(explorer.output())
    # there, and deaf; the bridge too, whose 1 kHz frames would fill the stopped mixer's
    # shared-memory port in half a second (fresh_reflex_path)
    stopped = (mixer, bringup.nodes['skin_bridge'])
    for node in stopped:
        node.process.send_signal(signal.SIGSTOP)
    try:
        answer = client.call(Trigger, '/pose_explorer/explore', timeout_s=120.0)
    finally:
        for node in stopped:
            node.process.send_signal(signal.SIGCONT)
        fresh_reflex_path(system)
    assert not answer.success and 'does not answer' in answer.message, answer.message
    assert 'dof 1/' not in explorer.output()[start:]


def test_a_mixer_that_answers_late_is_asked_again_and_then_explored_beside(system):
    bringup, client = system.bringup, system.client
    mixer = bringup.nodes['reflex_mixer']
    start = len(mixer.output())
    results = client.set_parameters('pose_explorer', weight_method='regression',
                                    excitation='simultaneous')
    assert all(r.successful for r in results), [r.reason for r in results]
    explore = client.node.create_client(Trigger, '/pose_explorer/explore')
    try:
        client.wait(explore.service_is_ready, 30.0, 'the explorer')
        # the bridge and the sim too: the bridge's 1 kHz frames and the sim's 1 kHz joint
        # states would fill the stopped mixer's shared-memory port in half a second, which
        # sets off the health check (fresh_reflex_path): the mixer came back deaf to the
        # third request in CI once it read /joint_states. The explorer alone goes on
        stopped = (mixer, bringup.nodes['skin_bridge'], bringup.nodes['kuka_sim'])
        for node in stopped:
            node.process.send_signal(signal.SIGSTOP)
        try:
            future = explore.call_async(Trigger.Request())
            # the first request goes unanswered for its 2 s (it leaves the explorer within
            # 0.5 s of this call); the mixer comes back after, and has what is left of the
            # second's 2 s and the third's to answer (stopped for 3 s, it had 3 s: once in
            # CI not enough, three test modules at once on the two cores)
            client.spin_for(2.5)
        finally:
            for node in stopped:
                node.process.send_signal(signal.SIGCONT)
        client.wait(future.done, 400.0, 'the exploration')
        assert future.result().success, future.result().message
        assert 'quiet: not commanding' in mixer.output()[start:]
    finally:
        client.node.destroy_client(explore)
        fresh_reflex_path(system)
        client.set_parameters('pose_explorer', excitation='sequential',
                              weight_method='paper_eq6')


def test_stale_skin_data_gives_zero_velocity(system):
    bringup, client = system.bringup, system.client
    bringup.nodes['skin_bridge'].stop()
    with commands(client):
        client.wait(lambda: client.counts[messages.COMMANDS] > 3, 30.0,
                    'the mixer to command after the skin stopped')
        assert list(client.latest[messages.COMMANDS].data) == [0.0] * 7
    client.wait(lambda: 'zero velocity' in bringup.nodes['reflex_mixer'].output(), 10.0,
                'the stale-data warning')


def test_skin_frames_pausing_replay_the_pattern_and_stopping_abort_and_stop_the_arm(system):
    bringup, client = system.bringup, system.client
    if 'skin_bridge' not in bringup.nodes or not bringup.nodes['skin_bridge'].alive():
        bringup.start('skin_bridge', listen_port=system.port)   # the test above stopped it
    explorer, bridge = bringup.nodes['pose_explorer'], bringup.nodes['skin_bridge']
    for attempt in range(3):
        future, start = explore_until_second_joint(system)
        # frozen at once, well before the 1.5 s record of the joint ends (SIGSTOP, not
        # SIGKILL: a killed process leaves its DDS shared memory behind): a bridge starved
        # of the CPU, whose datagrams wait in its socket; the explorer plays the joint again
        bridge.process.send_signal(signal.SIGSTOP)
        pause_skin(system)
        bridge.process.send_signal(signal.SIGCONT)
        # (a retry for a command gap, a busy machine, may come first: the skin's is said)
        replayed = 'they came back: the pattern is played again'
        wait_for_log(explorer, start, (replayed, 'dof 3/7'))
        if replayed in explorer.output()[start:]:
            break
        # the stop came after the record's last 0.25 s (this process saw the line late,
        # a busy CI machine once): the frames it held came, the record was whole. Again
        client.wait(future.done, 120.0, 'the answer of ~/explore')
    else:
        raise AssertionError('three stops of the bridge all missed the record')
    wait_for_log(explorer, start, 'dof 2/7 lbr_iiwa_joint_2 (retry ')
    # and now for good
    wait_for_log(explorer, start, 'dof 3/7')
    bridge.process.send_signal(signal.SIGSTOP)
    try:
        client.wait(future.done, 60.0, 'the answer of ~/explore')
        answer = future.result()
        assert not answer.success
        assert 'skin frames stopped: none for' in answer.message   # the live check, not the end
        assert_arm_stops(system)
    finally:
        bridge.process.send_signal(signal.SIGCONT)
        bridge.stop()
