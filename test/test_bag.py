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
from skin_reflex.bag import BagError, BagReader, BagWriter
from skin_reflex.ros import bag_session, messages
from skin_reflex.ros.messages import from_multiarray
from skin_reflex.ros.polling import PolledReader
from std_msgs.msg import Float32MultiArray, UInt16MultiArray

BAGS = Path(__file__).resolve().parent / 'data' / 'bags'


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
    counts = bag_session.record(client, path, topics, duration_s=1.0, discovery_s=10.0)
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
    from skin_reflex.bringup import ros_env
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
