"""
The map_server node over DDS, fed with joint states by this test (wall time, no sim).

It selects the nearest tile for the newest joint state, ignores a malformed one with a
log line, and stops publishing the active tile when the joint states stop.
"""

import re
import time

import numpy as np
import pytest
from rclpy.qos import ReliabilityPolicy
from sensor_msgs.msg import JointState
from skin_reflex.core.smmap import SensoryMotorMap, Tile
from skin_reflex.nodes.map_server import TILE_CHANGES_S
from skin_reflex.ros import messages
from std_msgs.msg import String
import yaml

JOINTS = ['j1', 'j2']


@pytest.fixture(scope='module')
def server(graph, tmp_path_factory):
    bringup, client = graph
    path = str(tmp_path_factory.mktemp('map') / 'map.yaml')
    smmap = SensoryMotorMap()
    for q in ([0.0, 0.0], [1.0, 1.0]):
        smmap.add(Tile([1, 2], JOINTS, q, np.full((2, 2), 0.5 * q[0] + 0.25)))
    smmap.save(path)
    bringup.start('map_server', use_sim_time=False, map_file=path,
                  joint_state_timeout_s=0.3)
    client.subscribe(String, messages.ACTIVE_TILE_INFO, messages.LATCHED)
    publisher = client.node.create_publisher(JointState, messages.JOINT_STATES,
                                             messages.RELIABLE)
    return bringup, client, publisher


def publish_for(client, publisher, positions, duration_s, names=JOINTS):
    end = time.monotonic() + duration_s
    while time.monotonic() < end:
        msg = JointState(name=list(names), position=list(positions))
        msg.header.stamp = client.node.get_clock().now().to_msg()
        publisher.publish(msg)
        client.spin_for(0.01)


def active_index(client):
    return yaml.safe_load(client.latest[messages.ACTIVE_TILE_INFO].data)['index']


def test_the_tile_nearest_to_the_newest_joint_state_is_active(server):
    _, client, publisher = server
    client.wait(lambda: publisher.get_subscription_count() > 0, 30.0, 'map_server')
    publish_for(client, publisher, [0.9, 1.2], 1.0)
    client.wait(lambda: messages.ACTIVE_TILE_INFO in client.latest
                and active_index(client) == 1, 10.0, 'tile 1 active')
    publish_for(client, publisher, [0.1, -0.1], 1.0)
    client.wait(lambda: active_index(client) == 0, 10.0, 'tile 0 active')


def test_an_arm_between_two_tiles_is_said_once_not_at_every_switch(server):
    bringup, client, publisher = server
    client.wait(lambda: publisher.get_subscription_count() > 0, 30.0, 'map_server')
    process = bringup.nodes['map_server']
    publish_for(client, publisher, [0.1, 0.1], TILE_CHANGES_S + 0.5)   # tile 0, no change
    before = len(re.findall(r'active tile \d+ at distance', process.output()))
    switches = 0
    for _ in range(6):          # 3 s, the nearest tile switching every 0.25 s
        for pose, index in (([0.45, 0.45], 0), ([0.55, 0.55], 1)):
            publish_for(client, publisher, pose, 0.25)
            switches += active_index(client) == index
    assert switches >= 6, 'the active tile did not follow the arm between the tiles'
    said = len(re.findall(r'active tile \d+ at distance', process.output())) - before
    # once as the switching began; the switches after it wait for TILE_CHANGES_S
    assert said == 1, process.output()[-2000:]


def test_tile_blending_publishes_the_inverse_distance_blend_of_the_nearest_tiles(server):
    """Issue #10: tiles at (0, 0) and (1, 1) with weights 0.25 and 0.75."""
    from std_msgs.msg import Float32MultiArray
    _, client, publisher = server
    client.subscribe(Float32MultiArray, messages.ACTIVE_TILE, messages.LATCHED)
    assert client.set_parameters('map_server', tile_blending=True)[0].successful
    try:
        # distances 0.354 and 1.061 rad: weights 3/4 and 1/4
        count = client.counts[messages.ACTIVE_TILE_INFO]
        publish_for(client, publisher, [0.25, 0.25], 1.0)
        client.wait(lambda: client.counts[messages.ACTIVE_TILE_INFO] > count + 2, 10.0,
                    'blended tiles')
        info = yaml.safe_load(client.latest[messages.ACTIVE_TILE_INFO].data)
        assert [b['index'] for b in info['blend']] == [0, 1] and info['index'] == 0
        assert [b['weight'] for b in info['blend']] == pytest.approx([0.75, 0.25])
        table = messages.from_multiarray(client.latest[messages.ACTIVE_TILE], ('unit', 'dof'))
        np.testing.assert_allclose(table, 0.75 * 0.25 + 0.25 * 0.75, rtol=1e-6)
        assert not client.set_parameters('map_server', blend_tiles=1)[0].successful
    finally:
        assert client.set_parameters('map_server', tile_blending=False)[0].successful
    count = client.counts[messages.ACTIVE_TILE_INFO]
    publish_for(client, publisher, [0.25, 0.25], 0.5)
    client.wait(lambda: client.counts[messages.ACTIVE_TILE_INFO] > count + 2, 10.0, 'tiles')
    assert 'blend' not in yaml.safe_load(client.latest[messages.ACTIVE_TILE_INFO].data)
    table = messages.from_multiarray(client.latest[messages.ACTIVE_TILE], ('unit', 'dof'))
    np.testing.assert_allclose(table, 0.25)     # the nearest tile alone, as the paper


def test_the_graph_client_asks_a_service_again_through_the_same_client(server):
    # a new client a call had its response reader discovered afresh every time, and a
    # response sent before the server had found that reader was lost (two CI runs)
    from rcl_interfaces.srv import SetParameters
    _, client, _ = server
    for _ in range(3):
        assert client.set_parameters('map_server', tile_blending=False)[0].successful
    names = [c.srv_name for c in client.node.clients if c.srv_type is SetParameters]
    assert names == ['/map_server/set_parameters'], names


def test_the_joint_states_are_read_best_effort_from_a_reliable_publisher(server):
    # the newest every 100 ms: a reliable sim keeps no acknowledgements for this reader
    _, client, publisher = server

    def readers():
        infos = client.node.get_subscriptions_info_by_topic('/' + messages.JOINT_STATES)
        return [info.qos_profile.reliability for info in infos
                if info.node_name == '_map_server_joint_states']
    client.wait(readers, 30.0, "the map server's joint state reader")
    assert readers() == [ReliabilityPolicy.BEST_EFFORT]
    assert publisher.qos_profile.reliability == ReliabilityPolicy.RELIABLE


def test_a_malformed_joint_state_is_logged_and_ignored(server):
    bringup, client, publisher = server
    publisher.publish(JointState(name=JOINTS, position=[0.5]))
    client.wait(lambda: 'joint state ignored' in bringup.nodes['map_server'].output(),
                10.0, 'the log line')
    bringup.check_alive()


def test_stale_joint_states_stop_the_active_tile(server):
    bringup, client, publisher = server
    log = bringup.nodes['map_server'].output
    warning = 'no /joint_states for 0.3 s'
    publish_for(client, publisher, [1.0, 1.0], 0.5)
    before = log().count(warning)
    client.wait(lambda: log().count(warning) > before, 10.0, 'the stale warning')
    client.spin_for(0.3)   # what was on its way has arrived
    count = client.counts[messages.ACTIVE_TILE_INFO]
    client.spin_for(1.0)
    assert client.counts[messages.ACTIVE_TILE_INFO] == count
    publish_for(client, publisher, [1.0, 1.0], 0.5)
    client.wait(lambda: client.counts[messages.ACTIVE_TILE_INFO] > count, 10.0,
                'the active tile again')
    client.wait(lambda: '/joint_states back' in log(), 10.0, 'the log line')


BILLION_LAUGHS = ('a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n'
                  + ''.join(f'{chr(98 + k)}: &{chr(98 + k)} [*{chr(97 + k)},*{chr(97 + k)},'
                            f'*{chr(97 + k)},*{chr(97 + k)},*{chr(97 + k)},*{chr(97 + k)},'
                            f'*{chr(97 + k)},*{chr(97 + k)},*{chr(97 + k)}]\n'
                            for k in range(8)))


def send_tile(client, publisher, text, request_id):
    """Publish a new_tile text; return the map server's answer to it."""
    publisher.publish(String(data=text))
    client.wait(lambda: any(yaml.safe_load(m.data)['id'] == request_id
                            for m in client.results), 10.0, f'the answer to {request_id}')
    return next(yaml.safe_load(m.data) for m in client.results
                if yaml.safe_load(m.data)['id'] == request_id)


def tile_text(request_id, lateral, pose=(0.5, 0.5)):
    return yaml.safe_dump({'id': request_id, 'su_ids': [1, 2], 'dof_names': JOINTS,
                           'pose': list(pose), 'lateral': lateral})


@pytest.fixture(scope='module')
def tiles(server):
    bringup, client, _ = server
    client.results = []
    client.subscribe(String, messages.TILE_RESULT, on_message=client.results.append)
    # as the explorer: the map server stores tiles from that node only
    publisher = client.named_node('pose_explorer').create_publisher(String, messages.NEW_TILE,
                                                                    messages.RELIABLE)
    client.wait(lambda: publisher.get_subscription_count() > 0
                and client.node.count_publishers(messages.TILE_RESULT) > 0, 10.0,
                'the map server')
    client.spin_for(0.5)   # it has seen our subscription of its answers too
    return bringup, client, publisher


def test_refused_and_stored_tiles_in_turn_keep_the_server_up(tiles):
    bringup, client, publisher = tiles
    refused = send_tile(client, publisher, tile_text('bad', [[0.1, 0.2]]), 'bad')
    assert not refused['stored'] and 'shape' in refused['message']
    good = send_tile(client, publisher, tile_text('good', [[0.1, 0.2], [0.3, 0.4]]), 'good')
    assert good['stored'], good
    again = send_tile(client, publisher, tile_text('bad2', [[0.1]]), 'bad2')
    assert not again['stored']
    bringup.check_alive()


def test_impossible_weights_and_hostile_yaml_are_refused_at_once(tiles):
    bringup, client, publisher = tiles
    huge = send_tile(client, publisher, tile_text('huge', [[1e300, 0.0], [0.0, 0.0]]), 'huge')
    assert not huge['stored'] and 'eq. 6' in huge['message']
    log = bringup.nodes['map_server'].output
    for text, reason in (('[' * 2000 + ']' * 2000, 'nests deeper'),
                         (BILLION_LAUGHS, 'aliases'), ('{su_ids: [1, 2', 'not valid YAML')):
        publisher.publish(String(data=text))
        client.wait(lambda r=reason: r in log(), 10.0, reason)
    good = send_tile(client, publisher, tile_text('after', [[0.1, 0.2], [0.3, 0.4]],
                                                  pose=(0.7, 0.7)), 'after')
    assert good['stored']
    bringup.check_alive()


def call_refused_save(client, srv_type, name, tries=3):
    """
    Call a save that is refused (so calling it again changes nothing), up to tries times.

    Two CI runs saw no answer in 30 s from a server whose service was ready: a response
    the server sent before its side of discovery had found the client's reader is lost
    (the module's client has seen a dozen servers come and go by then).
    """
    for attempt in range(1, tries + 1):
        try:
            return client.call(srv_type, name, timeout_s=10.0)
        except TimeoutError:
            print(f'{name}: no answer in 10 s (attempt {attempt} of {tries})')
            if attempt == tries:
                raise


def test_a_map_file_that_cannot_be_read_is_kept_and_never_saved_over(graph, tmp_path):
    from std_srvs.srv import Trigger
    bringup, client = graph
    damaged = tmp_path / 'damaged.yaml'
    damaged.write_bytes(b'\xff\xfe not utf-8 \x80')
    leftover = tmp_path / '.damaged.yaml.abcd1234'     # an interrupted save's
    leftover.write_text('partial')
    folder = tmp_path / 'a_folder.yaml'
    folder.mkdir()
    for path, reason in ((damaged, 'not UTF-8'), (folder, 'is a directory, not a regular file')):
        name = f'map_server_{path.stem}'
        node = bringup.start('map_server', name=name, use_sim_time=False, map_file=str(path))
        client.wait(lambda n=node, r=reason: r in n.output(), 20.0, reason)
        answer = call_refused_save(client, Trigger, f'/{name}/save')
        assert not answer.success and 'kept as it is' in answer.message, answer.message
        assert node.alive()
        bringup.nodes.pop(name).stop()
    assert damaged.read_bytes() == b'\xff\xfe not utf-8 \x80' and folder.is_dir()
    assert not leftover.exists()


def test_sigkill_while_saving_leaves_a_map_that_loads_and_no_temporary_file(tmp_path):
    """Twenty SIGKILLs of a map server that saves a tile every few milliseconds."""
    import glob
    import random
    from skin_reflex.bringup.domains import next_domain_id
    from skin_reflex.bringup.processes import Bringup
    from skin_reflex.clients.graph_client import GraphClient
    # a domain of its own, and a client of its own for each server: a killed participant
    # lingers in the view of a client that knew it until its lease ends, its reader still
    # matched. One client for all twenty servers took seconds a server to see the next
    # one and have its tile stored, and the module's client, after them, once saw no
    # publication of the next restarted server before its timeout (in a CI run)
    domain = next_domain_id()
    bringup = Bringup(domain, str(tmp_path / 'logs'))
    path = tmp_path / 'map.yaml'
    # UDP only: a killed process leaves no shared-memory segments of Fast DDS behind
    bringup.env['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'
    rng = random.Random(7)
    saved = 0
    client = None
    try:
        for kill in range(20):
            node = bringup.start('map_server', name='map_server_killed', use_sim_time=False,
                                 map_file=str(path))
            client = GraphClient('sigkill_client', env_domain_id=domain)
            publisher = client.named_node('pose_explorer').create_publisher(
                String, messages.NEW_TILE, messages.RELIABLE)
            client.wait(lambda: publisher.get_subscription_count() > 0, 30.0, 'the server')
            if kill:
                # what the last kill left: a map that loads, and no temporary file once
                # the server runs again
                client.wait(lambda n=node: 'tile' in n.output(), 10.0, 'the map loaded')
                assert not glob.glob(str(tmp_path / '.map.yaml.*')), kill
            end = time.monotonic() + rng.uniform(0.05, 0.3)
            deadline = time.monotonic() + 20.0
            # saving all along, and at least one tile stored by this server before the kill
            while time.monotonic() < end or not any(
                    done in node.output() for done in ('stored tile', 'replaced tile')):
                assert time.monotonic() < deadline, node.output()
                saved += 1
                publisher.publish(String(data=tile_text(f'k{saved}', [[0.1, 0.2], [0.3, 0.4]],
                                                        pose=(0.01 * (saved % 20), 0.0))))
                client.spin_for(0.002)
            node.process.kill()
            bringup.nodes.pop('map_server_killed').stop()     # reaps it, closes its log
            client.close()
            client = None
            assert len(SensoryMotorMap.load(path)) > 0, kill
    finally:
        if client is not None:
            client.close()
        bringup.stop()


def test_joint_name_map_selects_tiles_from_a_real_arms_joint_names(server, tmp_path):
    """A map explored on the sim's names; joint states of a real LBR's driver, out of order."""
    bringup, client, publisher = server
    bringup.nodes.pop('map_server').stop()
    sim = ['lbr_iiwa_joint_1', 'lbr_iiwa_joint_2']
    real = ['lbr_joint_1', 'lbr_joint_0']
    path = str(tmp_path / 'sim_map.yaml')
    smmap = SensoryMotorMap()
    for q in ([0.0, 0.0], [1.0, 2.0]):
        smmap.add(Tile([1, 2], sim, q, np.full((2, 2), 0.5)))
    smmap.save(path)
    # without the mapping: a warning that names both sets, and no tile
    node = bringup.start('map_server', use_sim_time=False, map_file=path,
                         joint_state_timeout_s=0.3)
    count = client.counts[messages.ACTIVE_TILE_INFO]
    # published until it is seen: the stopped server may still count as a subscriber
    client.wait(lambda: publish_for(client, publisher, [2.0, 1.0], 0.05, names=real)
                or "/joint_states names ['lbr_joint_1', 'lbr_joint_0'], the map "
                "['lbr_iiwa_joint_1', 'lbr_iiwa_joint_2'] (joint_name_map: none"
                in node.output(), 30.0, 'the warning naming both sets')
    client.wait(lambda: 'no /joint_states for 0.3 s' in node.output(), 10.0, 'stale')
    assert client.counts[messages.ACTIVE_TILE_INFO] == count
    assert 'no longer published' not in node.output()     # none ever was
    bringup.nodes.pop('map_server').stop()
    # with it: lbr_joint_0 is lbr_iiwa_joint_1, whatever the order of the message
    node = bringup.start('map_server', use_sim_time=False, map_file=path,
                         joint_state_timeout_s=0.3,
                         joint_name_map=['lbr_iiwa_joint_1=lbr_joint_0',
                                         'lbr_iiwa_joint_2=lbr_joint_1'])
    client.wait(lambda: publish_for(client, publisher, [2.0, 1.0], 0.05, names=real)
                or client.counts[messages.ACTIVE_TILE_INFO] > count, 30.0, 'a tile')
    info = yaml.safe_load(client.latest[messages.ACTIVE_TILE_INFO].data)
    assert info['index'] == 1 and info['distance'] == pytest.approx(0.0)
    assert info['dof_names'] == sim      # the map's names: the mixer maps them too
    assert 'joint_name_map: lbr_iiwa_joint_1=lbr_joint_0' in node.output()
    bad = bringup.start('map_server', name='map_server_bad', use_sim_time=False,
                        map_file=path, joint_name_map=['lbr_iiwa_joint_1'])
    assert bad.process.wait(30.0) != 0
    assert "joint_name_map entry 'lbr_iiwa_joint_1' is not MAP_NAME=ROBOT_NAME" in bad.output()
    assert 'Traceback' not in bad.output()
    bringup.nodes.pop('map_server_bad').stop()


def one_tile_map(tmp_path):
    """Return the path of a map of one tile, at the pose 0, 0."""
    path = str(tmp_path / 'map.yaml')
    smmap = SensoryMotorMap()
    smmap.add(Tile([1, 2], JOINTS, [0.0, 0.0], np.full((2, 2), 0.5)))
    smmap.save(path)
    return path


def sim_time_server(graph, tmp_path, name, ns, **params):
    """
    Start a map server on sim time in a namespace, with a map of one tile.

    Return (its NodeProcess, a /clock publisher, a joint state publisher, the tile infos
    it publishes as they come).
    """
    from rosgraph_msgs.msg import Clock
    from skin_reflex.bringup.processes import NodeProcess
    bringup, client = graph
    node = bringup.nodes[name] = NodeProcess(
        'map_server', {'map_file': one_tile_map(tmp_path), **params}, bringup.env,
        bringup.log_dir, use_sim_time=True, name=name, namespace=ns)
    clock_pub = client.node.create_publisher(Clock, messages.CLOCK, 10)
    states = client.node.create_publisher(JointState, f'{ns}/{messages.JOINT_STATES}',
                                          messages.RELIABLE)
    infos = []
    client.subscribe(String, f'{ns}/{messages.ACTIVE_TILE_INFO}', messages.LATCHED,
                     on_message=infos.append)
    client.wait(lambda: states.get_subscription_count() > 0, 30.0, 'the server')
    return node, clock_pub, states, infos


def test_a_clock_that_jumps_back_forgets_the_joint_state_instead_of_keeping_it_fresh(
        graph, tmp_path):
    """Issue #12: a bag played twice; before, the old joint state was fresh for 90 s."""
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock
    bringup, client = graph
    ns = '/replayed'
    node, clock_pub, states, infos = sim_time_server(graph, tmp_path, 'replayed_server', ns,
                                                     joint_state_timeout_s=0.3)

    def play(t_ns, steps, with_states):
        for _ in range(steps):
            t_ns += 5_000_000
            clock_pub.publish(Clock(clock=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)))
            if with_states:
                states.publish(JointState(name=JOINTS, position=[0.0, 0.0]))
            client.spin_for(0.005)
        return t_ns

    t_ns = play(100 * 10**9, 100, with_states=True)
    client.wait(lambda: infos, 10.0, 'a tile')
    play(t_ns, 20, with_states=False)      # 0.1 s: every joint state taken, none stale
    play(10 * 10**9, 200, with_states=False)    # back to 10 s; 1 s without joint states
    count = len(infos)
    play(11 * 10**9, 100, with_states=False)
    assert len(infos) == count, 'the tile of a joint state from before the jump'
    assert 'time jumped back' in node.output()
    bringup.nodes.pop('replayed_server').stop()


def test_a_clock_below_zero_and_a_second_clock_leave_the_tile_info_coming(graph, tmp_path):
    """
    Issue #20: a /clock of -5 s killed the clock thread of every node on sim time.

    The map server's timer, on that clock, never selected a tile again. It is dropped
    with a line, and a second publisher of /clock is named with the first.
    """
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock
    bringup, client = graph
    ns = '/two_clocks'
    node, clock_pub, states, infos = sim_time_server(graph, tmp_path, 'two_clocks_server', ns)
    stray = client.named_node('stray_clock').create_publisher(Clock, messages.CLOCK, 10)
    t_ns = 100 * 10**9

    def play(steps, stray_every=None):
        nonlocal t_ns
        for k in range(steps):
            t_ns += 5_000_000
            clock_pub.publish(Clock(clock=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)))
            if stray_every and k % stray_every == 0:
                stray.publish(Clock(clock=Time(sec=-5)))
            states.publish(JointState(name=JOINTS, position=[0.0, 0.0]))
            client.spin_for(0.005)

    play(100)
    client.wait(lambda: infos, 10.0, 'a tile')
    play(200, stray_every=20)            # 1 s of sim time, a clock below zero among it
    client.wait(lambda: 'a time below zero' in node.output() and 'publishers of /clock, from '
                '/skin_reflex_client, /stray_clock' in node.output(), 10.0, 'both said')
    count = len(infos)
    play(100)                            # the clock goes on, and the tile with it
    client.wait(lambda: len(infos) >= count + 3, 10.0, 'the tile info going on')
    assert 'Traceback' not in node.output()
    bringup.nodes.pop('two_clocks_server').stop()
    client.node.destroy_publisher(clock_pub)
    client.named_node('stray_clock').destroy_publisher(stray)


def test_a_tile_from_a_node_that_is_not_the_explorer_is_refused(tiles):
    # issue #20: the map server stores what the explorer sends, and no one else
    bringup, client, _ = tiles
    stray = client.node.create_publisher(String, messages.NEW_TILE, messages.RELIABLE)
    log = bringup.nodes['map_server'].output
    try:
        client.wait(lambda: stray.get_subscription_count() > 0, 10.0, 'the map server')
        for _ in range(20):
            stray.publish(String(data=tile_text('stray', [[0.1, 0.2], [0.3, 0.4]],
                                                pose=(2.0, 2.0))))
            client.spin_for(0.2)
            if 'a new tile from /skin_reflex_client on' in log():
                break
        assert 'refused: only /pose_explorer sends these' in log(), log()[-2000:]
        assert not any(yaml.safe_load(r.data)['id'] == 'stray' for r in client.results)
    finally:
        client.node.destroy_publisher(stray)


def test_map_file_set_to_nothing_is_its_default_and_clear_says_what_became_of_the_file(
        graph, tmp_path):
    """Issue #20: '' was refused, and a clear that could not save said nothing of the file."""
    import os
    from std_srvs.srv import Trigger
    bringup, client = graph
    path = tmp_path / 'map.yaml'
    smmap = SensoryMotorMap()
    smmap.add(Tile([1, 2], JOINTS, [0.0, 0.0], np.full((2, 2), 0.5)))
    smmap.save(str(path))
    # a ROS_HOME of its own: the default map of this module's others is not this one's
    from skin_reflex.bringup.processes import NodeProcess
    env = dict(bringup.env, ROS_HOME=str(tmp_path / 'ros_home'))
    node = bringup.nodes['map_server_locked'] = NodeProcess(
        'map_server', {'map_file': str(path)}, env, bringup.log_dir, use_sim_time=False,
        name='map_server_locked')
    client.wait(lambda: 'loaded 1 tile' in node.output(), 30.0, 'the server')
    # a map_file no save can write, even as root: its folder is a file
    (tmp_path / 'not_a_folder').write_text('')
    unwritable = str(tmp_path / 'not_a_folder' / 'map.yaml')
    assert client.set_parameters('map_server_locked', map_file=unwritable)[0].successful
    cleared = client.call(Trigger, '/map_server_locked/clear')
    assert not cleared.success and 'map cleared in memory (1 tile gone), but' in \
        cleared.message and 'could not be saved and still holds what it held' in \
        cleared.message, cleared.message
    saved = client.call(Trigger, '/map_server_locked/save')
    assert not saved.success and 'cannot save' in saved.message
    client.wait(lambda: saved.message in node.output(), 10.0, 'the failed save logged')
    assert SensoryMotorMap.load(str(path)).tiles, 'the first file lost its tile'
    # '' as the parameter file says: $ROS_HOME/skin_reflex/map.yaml
    result = client.set_parameters('map_server_locked', map_file='')[0]
    assert result.successful, result.reason
    default = os.path.join(env['ROS_HOME'], 'skin_reflex', 'map.yaml')
    assert client.get_parameters('map_server_locked', 'map_file') == [default]
    cleared = client.call(Trigger, '/map_server_locked/clear')
    assert cleared.success and f'{default} now holds the empty map' in cleared.message
    bringup.nodes.pop('map_server_locked').stop()
