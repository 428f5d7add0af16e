"""
rosbag2 bags: reading, recording and replaying.

The real bags of other projects (test/data/bags, a copy of ../shared/bags with their
licences in its README) are read; a session of the real sim and
skin bridge is recorded over DDS and replayed.
"""

from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu, JointState
from skin_reflex.clients import bag_session
from skin_reflex.ros import messages
from skin_reflex.ros.messages import from_multiarray
from skin_reflex.ros.polling import PolledReader
from skin_reflex.wire.bag import BagError, BagReader, BagWriter
from std_msgs.msg import Float32MultiArray, UInt16MultiArray

pytestmark = pytest.mark.sim

BAGS = Path(__file__).resolve().parent.parent / 'data' / 'bags'


def messages_of(path, topic, msg_type):
    with BagReader(path) as bag:
        return [deserialize_message(data, msg_type) for _, _, _, data in bag.messages([topic])]


@pytest.mark.parametrize('name', ['standard_types_mcap', 'standard_types_sqlite3'])
def test_standard_types_decode_with_the_jazzy_messages(name):
    states = messages_of(BAGS / name, '/test/sensor_msgs/joint_state', JointState)
    assert len(states) == 2
    assert states[0].name == ['joint1', 'joint2', 'joint3']
    assert states[0].position.tolist() == pytest.approx([0.1, 0.2, 0.3])
    with BagReader(BAGS / name) as bag:
        assert sum(bag.check().values()) == 188
        multiarrays = [t for t, (msgtype, _) in bag.topics().items()
                       if msgtype == 'std_msgs/msg/Float32MultiArray']
    assert multiarrays
    frames = messages_of(BAGS / name, multiarrays[0], Float32MultiArray)
    assert len(frames) == 2 and len(frames[0].data) > 0


def test_a_bag_split_over_five_files_reads_whole():
    with BagReader(BAGS / 'rosbag2_multifile_mcap') as bag:
        counts = bag.check()
        assert counts == {t: n for t, (_, n) in bag.topics().items()}
        assert sum(counts.values()) == 6074 and len(counts) == 8


def test_a_real_robots_imu_reads_gravity():
    imu = messages_of(BAGS / 'jackal_imu_mcap', '/imu/data', Imu)
    assert len(imu) == 3061
    g = np.linalg.norm([[m.linear_acceleration.x, m.linear_acceleration.y,
                         m.linear_acceleration.z] for m in imu], axis=1)
    assert np.median(g) == pytest.approx(9.8, abs=0.5)
    assert np.std(g) > 0.0          # real sensor noise


@pytest.mark.parametrize('name', ['rosbag2_talker_mcap', 'rosbag2_talker_sqlite3'])
def test_storage_that_disagrees_with_its_metadata_is_an_error_not_a_short_read(name):
    with BagReader(BAGS / name) as bag:
        assert bag.topics()['/topic'] == ('std_msgs/msg/String', 10)
        with pytest.raises(BagError, match='/topic: 0 of 10'):
            bag.check()


def test_an_empty_bag_is_empty():
    with BagReader(BAGS / 'rosbag2_empty_bag') as bag:
        assert set(bag.check().values()) == {0}


def test_missing_not_a_bag_and_damaged_bags_are_refused(tmp_path):
    with pytest.raises(BagError, match='no bag at'):
        BagReader(tmp_path / 'nothing')
    with pytest.raises(BagError, match='not a rosbag2 bag'):
        BagReader(tmp_path)
    damaged = tmp_path / 'damaged'
    damaged.mkdir()
    (damaged / 'metadata.yaml').write_text('rosbag2_bagfile_information: [1, 2')
    with pytest.raises(BagError, match='cannot open the bag'):
        BagReader(damaged)


def test_a_written_bag_reads_back_and_is_never_written_over(tmp_path):
    path = tmp_path / 'bag'
    writer = BagWriter(path, 'sqlite3')
    writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
    for n in range(5):
        writer.write('/joint_states', 1000 + n, serialize_message(
            JointState(name=['a'], position=[float(n)])))
    writer.close()
    positions = [m.position[0] for m in messages_of(path, '/joint_states', JointState)]
    assert positions == [0.0, 1.0, 2.0, 3.0, 4.0]
    with pytest.raises(BagError, match='exists already'):
        BagWriter(path)
    with pytest.raises(BagError, match='not a ROS 2 Jazzy type'):
        BagWriter(tmp_path / 'other').add_topic('/x', 'my_msgs/msg/Unknown')


def test_bag_info_cli_checks_the_bag(tmp_path):
    def info(path):
        return subprocess.run([sys.executable, '-m', 'skin_reflex', 'bag-info', str(path)],
                              capture_output=True, text=True, timeout=60)
    good = info(BAGS / 'jackal_imu_mcap')
    assert good.returncode == 0 and '/imu/data  sensor_msgs/msg/Imu  3061' in good.stdout
    bad = info(BAGS / 'rosbag2_talker_sqlite3')
    assert bad.returncode == 2 and 'error:' in bad.stderr and '0 of 10' in bad.stderr
    copy = tmp_path / 'copy'
    shutil.copytree(BAGS / 'rosbag2_empty_bag', copy)
    assert info(copy).returncode == 0


@pytest.mark.parametrize('old, new, said', [
    ('  - message_count: 10\n    topic_metadata:\n      name: /topic',
     '  - message_count: abc\n    topic_metadata:\n      name: /topic',
     "the message_count of /topic is 'abc', not a count"),
    ('storage_identifier: mcap', 'storage_identifier: mcap : : [',
     'mapping values are not allowed here (metadata.yaml line'),
])
def test_damaged_metadata_is_one_error_line_in_bag_info_and_replay(tmp_path, old, new, said):
    # issue #12: a TypeError traceback from topics(), a YAML error over 8 lines
    bag = tmp_path / 'bag'
    shutil.copytree(BAGS / 'rosbag2_talker_mcap', bag)
    metadata = (bag / 'metadata.yaml').read_text()
    assert old in metadata
    (bag / 'metadata.yaml').write_text(metadata.replace(old, new, 1))
    for command in ('bag-info', 'replay'):
        result = subprocess.run([sys.executable, '-m', 'skin_reflex', command, str(bag)],
                                capture_output=True, text=True, timeout=60)
        lines = result.stderr.strip().splitlines()
        assert result.returncode == 2 and len(lines) == 1, result.stderr
        assert lines[0].startswith('error:') and said in lines[0], lines[0]


FQN = {t: '/' + t for t in (messages.JOINT_STATES, messages.SKIN_PROXIMITY, messages.SKIN_UNITS)}


@pytest.fixture(scope='module')
def recorded(graph, domain_id, tmp_path_factory):
    """Record 1 s of the real sim and skin bridge; then stop them, so replay is alone."""
    bringup, client = graph
    port = 44000 + domain_id
    bringup.start('kuka_sim', skin_port=port)
    bringup.start('skin_bridge', listen_port=port)
    path = tmp_path_factory.mktemp('bags') / 'session'
    # relative names, as a user types them: the bag holds the graph's /joint_states
    topics = (messages.JOINT_STATES, messages.SKIN_PROXIMITY, messages.SKIN_UNITS)
    client.subscribe(UInt16MultiArray, messages.SKIN_UNITS, messages.LATCHED)
    client.wait_for_message(messages.SKIN_UNITS, 60.0)
    # the recorder subscribes what the graph shows a publisher of: the bridge's unit list
    # does not say that the sim's /joint_states is shown yet (beside a busy loop it was
    # not, for the whole second: the bag had no /joint_states)
    client.wait(lambda: all(client.node.count_publishers(t) > 0 for t in topics), 60.0,
                f'publishers of {topics}')
    counts = bag_session.record(client, path, topics, duration_s=1.0)
    bringup.nodes.pop('kuka_sim').stop()
    bringup.nodes.pop('skin_bridge').stop()
    return client, path, counts


def test_a_recorded_session_holds_every_topic_and_decodes(recorded):
    _, path, counts = recorded
    units, joints = FQN[messages.SKIN_UNITS], FQN[messages.JOINT_STATES]
    prox = FQN[messages.SKIN_PROXIMITY]
    assert counts[units] == 1                       # latched: caught
    assert counts[joints] > 100 and counts[prox] > 100
    with BagReader(path) as bag:
        assert bag.check() == counts
        assert bag.latched(units) and not bag.latched(joints)
    frame = messages_of(path, FQN[messages.SKIN_PROXIMITY], Float32MultiArray)[0]
    assert from_multiarray(frame, ('unit',)).shape == (15,)
    units = messages_of(path, FQN[messages.SKIN_UNITS], UInt16MultiArray)[0]
    assert list(units.data) == list(range(1, 16))


def test_replay_publishes_every_recorded_message_again(recorded):
    client, path, counts = recorded
    reader = PolledReader(client.node, 'replay_listener')
    prox = reader.subscribe(Float32MultiArray, messages.SKIN_PROXIMITY, messages.RECORDING)
    units = reader.subscribe(UInt16MultiArray, messages.SKIN_UNITS, messages.LATCHED)
    played = bag_session.replay(client, path, [messages.SKIN_PROXIMITY, messages.SKIN_UNITS])
    assert played == counts[FQN[messages.SKIN_PROXIMITY]] + counts[FQN[messages.SKIN_UNITS]]
    got = []
    client.wait(lambda: got.extend(prox.take_all()) or len(got) >= counts[
        FQN[messages.SKIN_PROXIMITY]], 20.0, 'the replayed frames')
    assert len(got) == counts[FQN[messages.SKIN_PROXIMITY]]
    assert list(units.newest().data) == list(range(1, 16))
    reader.close()


def test_a_missing_bag_or_topic_or_an_existing_output_is_a_clear_error(recorded, tmp_path):
    client, path, _ = recorded
    with pytest.raises(BagError, match='exists already'):
        bag_session.record(client, path)
    with pytest.raises(BagError, match='no bag at'):
        bag_session.replay(client, tmp_path / 'none')
    with pytest.raises(BagError, match='has no topic /nothing'):
        bag_session.replay(client, path, ['/nothing'])


def cli(command, args, domain_id):
    """Start ``python -m skin_reflex`` on the test's graph, as a terminal would run it."""
    from skin_reflex.bringup.processes import ros_env
    return subprocess.Popen([sys.executable, '-m', 'skin_reflex', command, *args],
                            env=ros_env(domain_id), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            # a terminal's child: SIGINT at its default, not ignored
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def test_ctrl_c_on_record_and_replay_stops_cleanly_and_the_bag_reads(
        graph, domain_id, tmp_path):
    # issue #12: a KeyboardInterrupt traceback and exit 130 before
    _, client = graph
    publisher = client.node.create_publisher(UInt16MultiArray, '/bag_ctrl_c', 10)
    out = tmp_path / 'interrupted'
    recorder = cli('record', ['--out', str(out), '--topics', '/bag_ctrl_c', '--seconds',
                              '600'], domain_id)
    client.wait(lambda: publisher.get_subscription_count() > 0, 60.0, 'the recorder')
    for k in range(50):
        publisher.publish(UInt16MultiArray(data=[k]))
        client.spin_for(0.02)
    recorder.send_signal(signal.SIGINT)
    stdout, stderr = recorder.communicate(timeout=60)
    assert recorder.returncode == 0 and 'Traceback' not in stderr, stderr
    assert 'stopped by Ctrl-C' in stdout and f'bag written: {out}' in stdout
    with BagReader(out) as bag:
        bag.check()
        assert bag.topics()['/bag_ctrl_c'][1] > 0
    player = cli('replay', [str(BAGS / 'jackal_imu_mcap')], domain_id)
    time.sleep(3.0)
    player.send_signal(signal.SIGINT)
    stdout, stderr = player.communicate(timeout=60)
    assert player.returncode == 0 and 'Traceback' not in stderr, stderr
    assert 'stopped by Ctrl-C after' in stdout and 'played' in stdout


def test_a_topic_is_latched_only_when_all_its_recorded_publishers_were(tmp_path):
    # issue #12: the player took any transient-local publisher, the recorder all of them
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.metadata import (Qos, QosDurability, QosHistory, QosLiveliness,
                                          QosReliability, QosTime)
    from rosbags.typesys import get_typestore, Stores
    never = QosTime(0x7FFFFFFF, 0xFFFFFFFF)

    def qos(durability):
        return Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, durability, never, never,
                   QosLiveliness.AUTOMATIC, never, False)
    store = get_typestore(Stores.ROS2_JAZZY)
    writer = Writer(tmp_path / 'bag', version=9)
    writer.open()
    for topic, durabilities in (
            ('/mixed', [QosDurability.TRANSIENT_LOCAL, QosDurability.VOLATILE]),
            ('/all_latched', [QosDurability.TRANSIENT_LOCAL] * 2)):
        writer.add_connection(topic, 'std_msgs/msg/String', typestore=store,
                              offered_qos_profiles=[qos(d) for d in durabilities])
    writer.close()
    with BagReader(tmp_path / 'bag') as bag:
        assert not bag.latched('/mixed')
        assert bag.latched('/all_latched')
        assert not bag.latched('/not_there')


# --- issue #12: real robots' bags, discovery, foreign types and names ---------------------------

KUKA_NAMES = ['lbr_joint_1', 'lbr_joint_2', 'lbr_joint_3', 'lbr_joint_0', 'lbr_joint_4',
              'lbr_joint_5', 'lbr_joint_6']
KUKA_RATE_HZ, KUKA_COUNT = 400, 800
# rosbag2 Foxy's offered_qos_profiles string (reliable, volatile)
QOS_V4 = ('- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n'
          '  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n'
          '  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n'
          '  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n'
          '  avoid_ros_namespace_conventions: false')


def kuka_positions(k):
    """Return the positions of message k, in KUKA_NAMES order."""
    return [0.1 * j + 0.001 * k for j in range(len(KUKA_NAMES))]


def kuka_like_bag(path):
    """
    Write a bag as a real KUKA LBR's driver recorded it; return its path.

    /joint_states at 400 Hz, joint names out of order, sqlite3 in rosbag2 Foxy's schema,
    metadata version 4.
    """
    import sqlite3
    import yaml
    path.mkdir()
    db = sqlite3.connect(path / 'kuka_0.db3')
    db.executescript("""
        CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
                            serialization_format TEXT NOT NULL,
                            offered_qos_profiles TEXT NOT NULL);
        CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
                              timestamp INTEGER NOT NULL, data BLOB NOT NULL);
        CREATE INDEX timestamp_idx ON messages (timestamp ASC);""")
    db.execute('INSERT INTO topics VALUES (1, ?, ?, ?, ?)',
               ('/joint_states', 'sensor_msgs/msg/JointState', 'cdr', QOS_V4))
    t0, period_ns = 1_700_000_000_000_000_000, 1_000_000_000 // KUKA_RATE_HZ
    for k in range(KUKA_COUNT):
        msg = JointState(name=KUKA_NAMES, position=kuka_positions(k))
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t0 + k * period_ns, 10**9)
        db.execute('INSERT INTO messages (topic_id, timestamp, data) VALUES (1, ?, ?)',
                   (t0 + k * period_ns, serialize_message(msg)))
    db.commit()
    db.close()
    (path / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': {
        'version': 4, 'storage_identifier': 'sqlite3', 'relative_file_paths': ['kuka_0.db3'],
        'duration': {'nanoseconds': (KUKA_COUNT - 1) * period_ns},
        'starting_time': {'nanoseconds_since_epoch': t0}, 'message_count': KUKA_COUNT,
        'topics_with_message_count': [{'topic_metadata': {
            'name': '/joint_states', 'type': 'sensor_msgs/msg/JointState',
            'serialization_format': 'cdr', 'offered_qos_profiles': QOS_V4},
            'message_count': KUKA_COUNT}],
        'compression_format': '', 'compression_mode': ''}}, sort_keys=False))
    return path


def test_a_kuka_like_bag_of_metadata_version_4_reads_whole(tmp_path):
    path = kuka_like_bag(tmp_path / 'kuka')
    with BagReader(path) as bag:
        assert bag.check() == {'/joint_states': KUKA_COUNT}
        assert bag.duration_s() == pytest.approx((KUKA_COUNT - 1) / KUKA_RATE_HZ)
    first = messages_of(path, '/joint_states', JointState)[0]
    assert first.name == KUKA_NAMES


def test_replay_at_rate_16_into_a_subscriber_started_before_it_gets_every_message(
        graph, domain_id, tmp_path):
    # issue #12: at --rate 16, 0 of 2839 messages arrived in 3 of 3 runs (a fixed 0.5 s
    # of discovery)
    _, client = graph
    path = kuka_like_bag(tmp_path / 'kuka')
    reader = PolledReader(client.node, 'rate16')
    try:
        states = reader.subscribe(JointState, '/joint_states', messages.RECORDING)
        # the subscriber is known to be there: asked for, the player waits for it (a
        # clean CI machine once took over 1 s to discover it, past the default wait)
        player = cli('replay', [str(path), '--rate', '16', '--wait-for-subscribers', '1'],
                     domain_id)
        stdout, stderr = player.communicate(timeout=120)
        assert player.returncode == 0, stderr
        got = []
        client.wait(lambda: got.extend(states.take_all()) or len(got) >= KUKA_COUNT, 20.0,
                    'every message')
    finally:
        reader.close()
    np.testing.assert_allclose([m.position for m in got],
                               [kuka_positions(k) for k in range(KUKA_COUNT)])
    assert f'/joint_states: {KUKA_COUNT} messages, 1 subscribers' in stdout, stdout
    assert 'missed' not in stdout


def bag_with_types(path, topics):
    """Write a bag of {topic: message type}: UInt16MultiArray, or types of our own; 5 each."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    for msgtype in set(topics.values()):
        if msgtype not in store.types:
            store.register(get_types_from_msg('uint32 seq', msgtype))
    writer = Writer(path, version=9)
    writer.open()
    for n, (topic, msgtype) in enumerate(sorted(topics.items())):
        connection = writer.add_connection(topic, msgtype, typestore=store)
        for k in range(5):
            if msgtype.startswith('std_msgs'):
                data = serialize_message(UInt16MultiArray(data=[k]))
            else:
                data = bytes(store.serialize_cdr(store.types[msgtype](seq=k), msgtype))
            writer.write(connection, 10**9 + (5 * n + k) * 10**6, data)
    writer.close()
    return path


def test_a_bag_with_types_not_installed_plays_the_rest_and_names_each_once(graph, tmp_path):
    # issue #12: one unknown type made a whole bag unplayable, naming only the first
    _, client = graph
    path = bag_with_types(tmp_path / 'mixed', {
        '/tf_like': 'robot_drivers_msgs/msg/Status', '/plan': 'planning_msgs/msg/Trajectory',
        '/bag_units': 'std_msgs/msg/UInt16MultiArray'})
    reader = PolledReader(client.node, 'mixed')
    units = reader.subscribe(UInt16MultiArray, '/bag_units', messages.RECORDING)
    said = []
    assert bag_session.replay(client, path, progress=said.append) == 5
    skipped = [s for s in said if s.startswith('not played')]
    assert skipped == ['not played, message type not installed: /plan '
                       '(planning_msgs/msg/Trajectory), /tf_like (robot_drivers_msgs/msg/Status)']
    got = []
    client.wait(lambda: got.extend(units.take_all()) or len(got) >= 5, 10.0, 'the rest')
    assert [list(m.data) for m in got] == [[k] for k in range(5)]
    reader.close()
    only = bag_with_types(tmp_path / 'foreign', {'/plan': 'planning_msgs/msg/Trajectory'})
    with pytest.raises(BagError, match='no topic of .* can be played'):
        bag_session.replay(client, only)


def test_record_started_before_the_publisher_records_it_from_then_on(
        graph, domain_id, tmp_path):
    # issue #12: a topic with no publisher in the first 5 s was dropped for good
    _, client = graph
    out = tmp_path / 'late'
    recorder = cli('record', ['--out', str(out), '--topics', '/bag_late', '--seconds',
                              '600'], domain_id)
    # the recorder runs, nobody publishes /bag_late yet: past the 5 s that were all
    time.sleep(5.5)
    publisher = client.node.create_publisher(UInt16MultiArray, '/bag_late', 10)
    client.wait(lambda: publisher.get_subscription_count() > 0, 60.0, 'the recorder')
    for k in range(20):
        publisher.publish(UInt16MultiArray(data=[k]))
        client.spin_for(0.02)
    client.spin_for(0.5)
    recorder.send_signal(signal.SIGINT)
    stdout, stderr = recorder.communicate(timeout=60)
    assert recorder.returncode == 0, stderr
    assert '/bag_late: a publisher after' in stdout, stdout
    # and when its messages began to reach the bag (what a user may wait for)
    assert stdout.count('/bag_late: a first message after') == 1, stdout
    assert [list(m.data) for m in messages_of(out, '/bag_late', UInt16MultiArray)] == [
        [k] for k in range(20)]


def test_recorded_stamps_are_each_messages_receive_time_not_the_polls(graph, tmp_path):
    # issue #12: 893 of 1459 gaps were under 0.1 ms: every message of a poll got its time
    _, client = graph
    reader = PolledReader(client.node, 'stamps')
    sub = reader.subscribe(UInt16MultiArray, '/bag_stamps', messages.RECORDING, raw=True)
    publisher = client.node.create_publisher(UInt16MultiArray, '/bag_stamps',
                                             messages.RELIABLE)
    client.wait(lambda: publisher.get_subscription_count() > 0, 30.0, 'the subscription')
    sent = []
    for k in range(30):
        sent.append(time.time_ns())
        publisher.publish(UInt16MultiArray(data=[k]))
        time.sleep(0.02)
    time.sleep(0.2)
    # one late poll takes them all, as a recorder that fell behind does
    writer = BagWriter(tmp_path / 'stamps', 'mcap')
    writer.add_topic('/bag_stamps', 'std_msgs/msg/UInt16MultiArray')
    bag_session.write_taken(writer, {'/bag_stamps': sub})
    writer.close()
    reader.close()
    with BagReader(tmp_path / 'stamps') as bag:
        stamps = np.array([stamp for _, _, stamp, _ in bag.messages(['/bag_stamps'])])
    assert len(stamps) == 30 and np.all(np.diff(stamps) > 0)
    # the span of the receive times is that of the sending (a poll's time: 0)
    assert stamps[-1] - stamps[0] > 0.5 * (sent[-1] - sent[0])
    assert np.all(stamps >= np.array(sent))     # received after it was sent


def test_a_kuka_bag_replayed_into_map_server_selects_tiles_by_the_mapped_names(
        graph, tmp_path):
    """Issue #12: a map explored on lbr_iiwa_joint_* and a real LBR's lbr_joint_* states."""
    import yaml
    from skin_reflex.core.smmap import SensoryMotorMap, Tile
    from std_msgs.msg import String
    bringup, client = graph
    path = kuka_like_bag(tmp_path / 'kuka')
    sim = [f'lbr_iiwa_joint_{k}' for k in range(1, 8)]     # lbr_joint_0 .. 6 on the arm
    by_name = dict(zip(KUKA_NAMES, kuka_positions(KUKA_COUNT - 1)))
    right = [by_name[f'lbr_joint_{k}'] for k in range(7)]
    wrong = kuka_positions(KUKA_COUNT - 1)     # the message's order taken for the map's
    smmap = SensoryMotorMap()
    for pose in (wrong, right):
        smmap.add(Tile([1], sim, pose, np.full((1, 7), 0.5)))
    map_file = tmp_path / 'sim_map.yaml'
    smmap.save(map_file)
    node = bringup.start('map_server', use_sim_time=False, map_file=str(map_file),
                         joint_name_map=[f'lbr_iiwa_joint_{k + 1}=lbr_joint_{k}'
                                         for k in range(7)])
    infos = []
    client.subscribe(String, messages.ACTIVE_TILE_INFO, messages.LATCHED,
                     on_message=lambda msg: infos.append(yaml.safe_load(msg.data)))
    client.wait(lambda: client.node.count_subscribers('/joint_states') > 0, 30.0, 'map_server')
    bag_session.replay(client, path)
    client.wait(lambda: infos and infos[-1]['distance'] < 0.01, 20.0, 'the right tile')
    assert infos[-1]['index'] == 1 and infos[-1]['dof_names'] == sim
    bringup.nodes.pop('map_server').stop()
    assert 'cannot select' not in node.output()


def test_a_recorder_started_before_a_replay_records_every_message(graph, domain_id, tmp_path):
    # issue #12: `record` beside a replay missed the first 2.96 s in 1 of 3 runs
    _, client = graph
    path = kuka_like_bag(tmp_path / 'kuka')
    out = tmp_path / 'again'
    recorder = cli('record', ['--out', str(out), '--topics', '/joint_states', '--seconds',
                              '600'], domain_id)
    time.sleep(2.0)        # the recorder runs, with nothing to record yet
    player = cli('replay', [str(path), '--rate', '4', '--wait-for-subscribers', '1'],
                 domain_id)
    stdout, stderr = player.communicate(timeout=120)
    assert player.returncode == 0, stderr
    assert '/joint_states: 800 messages, 1 subscribers' in stdout, stdout
    recorder.send_signal(signal.SIGINT)
    stdout, stderr = recorder.communicate(timeout=60)
    assert recorder.returncode == 0, stderr
    again = messages_of(out, '/joint_states', JointState)
    np.testing.assert_allclose([m.position for m in again],
                               [kuka_positions(k) for k in range(KUKA_COUNT)])
