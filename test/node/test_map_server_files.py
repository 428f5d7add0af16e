"""
The map server under hostile files and races (issue #34), over DDS with the real node.

A robot URDF that is no text, nests deep, holds 1e308, chains 5000 joints, is a FIFO or
/dev/zero, or one the fuzzer mutated: each ``~/calibrate`` is a failed call answered in
one line, and the tiles go on at their rate. A skin model file as hostile at start: the
server says why and runs without it. The skin model's path is the map file: the map is
never written over. Calls while a calibration runs are answered at once, and Ctrl-C in
the middle of one ends the node within seconds. A model whose normals are flipped is
refused, one with a few flipped units silences them.
"""

import os
from pathlib import Path
import signal
import threading
import time
import xml.etree.ElementTree as ElementTree

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from skin_reflex.bringup.processes import NodeProcess
from skin_reflex.core.calibration import calibrate_robot
from skin_reflex.core.compare import ideal_lateral
from skin_reflex.core.robot_model import RobotModel
from skin_reflex.core.smmap import SensoryMotorMap, Tile
from skin_reflex.ros import messages
from skin_reflex.sim.urdf_mutations import _chain, mutate, MUTATIONS
from std_msgs.msg import String
from std_srvs.srv import Trigger
import yaml

URDF = Path(__file__).resolve().parents[2] / 'urdf' / 'kuka_lbr_skin.urdf'
TEXT = URDF.read_text()
TRUTH = RobotModel(TEXT)
NAMES = TRUTH.joint_names


def ideal_map(path, poses):
    smmap = SensoryMotorMap()
    for pose in poses:
        jacobian, rest = TRUTH.unit_readings(NAMES, pose)
        lateral = np.array([ideal_lateral(c) for c in jacobian])
        smmap.add(Tile(TRUTH.su_ids, NAMES, pose, lateral, method='regression',
                       jacobian=jacobian, gravity=rest))
    smmap.save(path)
    return smmap


def chain_text(count, moving=True):
    root = ElementTree.fromstring(TEXT)
    _chain(root, count, moving)
    return ElementTree.tostring(root, encoding='unicode')


class Selection:
    """Publish joint states at one pose; keep when tile infos come (the server's beat)."""

    def __init__(self, client, ns=''):
        self.client = client
        self.infos = []
        client.subscribe(String, f'{ns}/{messages.ACTIVE_TILE_INFO}', messages.LATCHED,
                         on_message=lambda msg: self.infos.append(time.monotonic()))
        self.publisher = client.node.create_publisher(JointState, f'{ns}/joint_states',
                                                      messages.RELIABLE)
        self.running = True
        self.lock = threading.Lock()
        self.thread = threading.Thread(target=self.publish, daemon=True)
        self.thread.start()

    def publish(self):
        while self.running:
            msg = JointState(name=list(NAMES), position=[0.1] * 7)
            msg.header.stamp = self.client.node.get_clock().now().to_msg()
            self.publisher.publish(msg)
            time.sleep(0.02)

    def longest_gap_s(self, since):
        times = [since] + [t for t in self.infos if t >= since] + [time.monotonic()]
        return max(np.diff(times))

    def close(self):
        self.running = False
        self.thread.join()


@pytest.fixture(scope='module')
def hostile(graph, tmp_path_factory):
    """Yield a map server whose robot_urdf the tests write, and whose skin model is its map."""
    bringup, client = graph
    folder = tmp_path_factory.mktemp('hostile')
    map_file = folder / 'map.yaml'
    ideal_map(map_file, np.random.default_rng(3).uniform(-1.5, 1.5, (3, 7)))
    robot = folder / 'robot.urdf'
    node = bringup.start('map_server', use_sim_time=False, map_file=str(map_file),
                         robot_urdf=str(robot), skin_model_file=str(map_file))
    selection = Selection(client)
    client.wait(lambda: len(selection.infos) > 5, 30.0, 'tiles from the map server')
    yield bringup, client, node, robot, map_file, selection
    selection.close()


def make_file(path, data):
    """Write bytes at path, or make it a FIFO ('fifo') or /dev/zero ('device') instead."""
    if path.is_symlink() or path.exists():
        path.unlink()
    if data == 'fifo':
        os.mkfifo(path)
    elif data == 'device':
        path.symlink_to('/dev/zero')
    else:
        path.write_bytes(data)


def calibrate_with(client, robot, data):
    """Make robot_urdf what ``data`` says (make_file), call ~/calibrate; return the answer."""
    make_file(robot, data)
    return client.call(Trigger, '/map_server/calibrate', timeout_s=120.0)


HOSTILE = [('not utf-8', b'<robot name="\xff\xfe"/>', 'is not utf-8 text'),
           ('1000 deep', ('<robot name="r">' + '<link name="su_1">' * 1000
                          + '</link>' * 1000 + '</robot>').encode(), 'nests deeper than 100'),
           ('1e308', TEXT.replace('xyz="0 0 0.1575"', 'xyz="0 0 1e308"', 1).encode(),
            'farther than 100 m'),
           ('5000 joints', chain_text(5000).encode(), 'moving joints, more than the 200'),
           ('1000 extra joints', chain_text(1000).encode(), 'moving joints, more than'),
           ('a FIFO', 'fifo', 'is a FIFO, not a regular file'),
           ('/dev/zero', 'device', 'is a character device, not a regular file')]


def test_a_hostile_robot_urdf_fails_the_call_in_one_line_and_the_tiles_go_on(hostile):
    bringup, client, node, robot, map_file, selection = hostile
    for what, data, reason in HOSTILE:
        start = time.monotonic()
        answer = calibrate_with(client, robot, data)
        assert not answer.success and reason in answer.message, (what, answer.message)
        assert answer.message.startswith('not calibrated:') and '\n' not in answer.message
        assert node.alive(), node.output()[-2000:]
        # the tiles went on while the call ran, at their 10 Hz
        assert selection.longest_gap_s(start) < 1.0, what


def test_fuzzed_robot_urdfs_are_answered_and_the_server_stays_up(hostile):
    bringup, client, node, robot, map_file, selection = hostile
    rng = np.random.default_rng(11)
    before = map_file.read_text()
    for n in range(len(MUTATIONS)):
        kind, data = mutate(TEXT, rng, MUTATIONS[n])
        start = time.monotonic()
        answer = calibrate_with(client, robot, data)
        # a good calibration is refused too: its skin model's path is the map file
        assert not answer.success, (kind, answer.message)
        assert node.alive(), node.output()[-2000:]
        assert selection.longest_gap_s(start) < 1.0, kind
    assert map_file.read_text() == before


def test_the_skin_model_is_never_written_over_the_map_file(hostile):
    bringup, client, node, robot, map_file, selection = hostile
    before = map_file.read_text()
    answer = calibrate_with(client, robot, TEXT.encode())
    assert not answer.success
    assert 'is the map file (map_file): never written over' in answer.message, answer.message
    assert map_file.read_text() == before
    # at start the server said what it read there; without a model, skin_model gives no
    # tile at all, and says so
    log = node.output()
    assert 'skin model not used' in log and 'is not XML' in log
    try:
        assert client.set_parameters('map_server', tile_source='skin_model')[0].successful
        client.wait(lambda: 'tile_source skin_model but' in node.output()
                    and 'no tile at all' in node.output(), 10.0, 'the truth said')
    finally:
        assert client.set_parameters('map_server', tile_source='explored')[0].successful


@pytest.mark.parametrize('what, data, reason', [
    ('not utf-8', b'<robot name="\xff"/>', 'is not utf-8 text'),
    ('a FIFO', 'fifo', 'is a FIFO, not a regular file'),
    ('/dev/zero', 'device', 'is a character device, not a regular file'),
    ('5000 joints', chain_text(5000, moving=False).encode(), 'a chain of more than 1000')])
def test_a_hostile_skin_model_file_at_start_is_said_and_the_server_runs_without_it(
        graph, tmp_path, what, data, reason):
    bringup, client = graph
    map_file = tmp_path / 'map.yaml'
    ideal_map(map_file, [np.zeros(7)])
    model = tmp_path / 'model.urdf'
    make_file(model, data)
    node = bringup.start('map_server', name='started_map_server', use_sim_time=False,
                         map_file=str(map_file), skin_model_file=str(model),
                         tile_source='auto')
    try:
        client.wait(lambda: 'skin model not used' in node.output() or not node.alive(), 60.0,
                    'the refusal')
        assert reason in node.output(), node.output()
        assert client.call(Trigger, '/started_map_server/save', timeout_s=30.0).success
        assert node.alive()
    finally:
        assert bringup.nodes.pop('started_map_server').stop(timeout_s=10.0) == 0


def test_calls_during_a_calibration_are_answered_at_once_and_ctrl_c_ends_it(graph, tmp_path):
    bringup, client = graph
    map_file = tmp_path / 'map.yaml'
    ideal_map(map_file, np.random.default_rng(5).uniform(-1.5, 1.5, (300, 7)))
    node = bringup.start('map_server', name='slow_map_server', use_sim_time=False,
                         map_file=str(map_file), robot_urdf=str(URDF))
    client.wait(lambda: 'loaded 300 tiles' in node.output(), 60.0, 'the map of 300 tiles')
    caller = client.node.create_client(Trigger, '/slow_map_server/calibrate')
    try:
        client.wait(lambda: caller.service_is_ready(), 30.0, 'the service')
        first = caller.call_async(Trigger.Request())
        client.spin_for(1.0)              # the first call is at work
        assert not first.done()
        sent = time.monotonic()
        others = [caller.call_async(Trigger.Request()) for _ in range(5)]
        client.wait(lambda: all(f.done() for f in others), 10.0, 'the answers')
        answered_s = time.monotonic() - sent
        assert [f.result().message for f in others] == ['busy: a calibration is running'] * 5
        assert answered_s < 5.0 and not first.done()
        # Ctrl-C mid-calibration: the node ends, its child with it, within seconds
        stopped = time.monotonic()
        node.process.send_signal(signal.SIGINT)
        assert node.process.wait(10.0) == 0
        assert time.monotonic() - stopped < 5.0
    finally:
        client.node.destroy_client(caller)
        bringup.nodes.pop('slow_map_server').stop()


def flipped(text, units):
    """Return a skin URDF whose units (ids) have their normals turned over."""
    root = ElementTree.fromstring(text)
    for joint in root.findall('joint'):
        child = joint.find('child').get('link')
        if child.startswith('su_') and int(child[3:]) in units:
            origin = joint.find('origin')
            r, p, y = (float(v) for v in origin.get('rpy', '0 0 0').split())
            turned = Rotation.from_euler('xyz', [r, p, y]) * Rotation.from_euler('x', np.pi)
            origin.set('rpy', ' '.join(f'{v:.9g}' for v in turned.as_euler('xyz')))
    return ElementTree.tostring(root, encoding='unicode')


def test_a_model_that_contradicts_the_map_is_refused_or_silenced_where_it_does(
        graph, tmp_path):
    bringup, client = graph
    map_file = tmp_path / 'map.yaml'
    smmap = ideal_map(map_file, np.random.default_rng(3).uniform(-1.5, 1.5, (3, 7)))
    _, skin, _ = calibrate_robot(TEXT, smmap)
    for name, units, said in (('every_normal', set(TRUTH.su_ids), 'skin model not used'),
                              ('three_normals', {9, 11, 13}, 'contradicts the explored')):
        model = tmp_path / f'{name}.urdf'
        model.write_text(flipped(skin, units))
        ns = f'/{name}'
        node = bringup.nodes[name] = NodeProcess(
            'map_server', {'map_file': str(map_file), 'skin_model_file': str(model),
                           'tile_source': 'skin_model'}, bringup.env, bringup.log_dir,
            use_sim_time=False, name='map_server', namespace=ns)
        selection = Selection(client, ns)
        diagnostics = []
        client.subscribe(DiagnosticArray, messages.DIAGNOSTICS, 10, on_message=lambda m: [
            diagnostics.append(s) for s in m.status if s.name == 'map_server: skin model'])
        try:
            client.wait(lambda: said in node.output(), 60.0, said)
            if name == 'every_normal':
                assert '15 of its 15 units contradict the explored tiles' in node.output()
                client.spin_for(1.0)
                assert not selection.infos          # skin_model without a model: no tile
                client.wait(lambda: any(s.level == DiagnosticStatus.ERROR
                                        for s in diagnostics), 10.0, 'ERROR')
            else:
                assert 'at units [9, 11, 13]' in node.output()
                client.wait(lambda: selection.infos, 10.0, 'a tile')
                info = yaml.safe_load(client.latest[f'{ns}/{messages.ACTIVE_TILE_INFO}'].data)
                assert info['silenced'] == [9, 11, 13]
                client.wait(lambda: any(s.level == DiagnosticStatus.WARN
                                        and '[9, 11, 13]' in s.message
                                        for s in diagnostics), 10.0, 'WARN')
        finally:
            selection.close()
            bringup.nodes.pop(name).stop()
