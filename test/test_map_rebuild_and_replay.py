"""
A recorded session computed again (issue #12), with the real nodes, sim and recorder.

An exploration of one pose is recorded and its tile rebuilt offline by ``map rebuild``
against the tile the explorer stored; two touches are recorded and replayed, on sim
time, into a fresh map_server and reflex_mixer, which must select the same tile and
command the same velocities as the live ones did.
"""

import signal
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from skin_reflex import map_rebuild
from skin_reflex.bag import BagReader
from skin_reflex.core.smmap import SensoryMotorMap
from skin_reflex.ros import bag_session, messages
from skin_reflex.ros.polling import PolledReader
from skin_reflex.trials import TouchTrials
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger
import yaml

COMMANDS, TILE_INFO = '/' + messages.COMMANDS, '/' + messages.ACTIVE_TILE_INFO
# what the fresh nodes are fed: what the sim and the bridge published
REPLAYED = ('/clock', '/joint_states', '/skin/units', '/skin/proximity', '/skin/accel')


def recorder(bringup, out, topics):
    """Start ``python -m skin_reflex record`` on the graph, as a terminal would."""
    return subprocess.Popen(
        [sys.executable, '-m', 'skin_reflex', 'record', '--out', str(out), '--topics',
         *topics, '--seconds', '600'], env=bringup.env, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def stop(process):
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=60)
    assert process.returncode == 0, stderr
    return stdout


@pytest.fixture(scope='module')
def session(graph, domain_id, tmp_path_factory):
    bringup, client = graph
    work = tmp_path_factory.mktemp('session')
    map_file = str(work / 'map.yaml')
    port = 43000 + domain_id
    bringup.start('kuka_sim', skin_port=port)
    bringup.start('skin_bridge', listen_port=port)
    bringup.start('map_server', map_file=map_file)
    bringup.start('reflex_mixer')
    bringup.start('pose_explorer')
    trials = TouchTrials(client, list(range(1, 16)))
    trials.wait_ready()
    # the exploration, recorded: the recorder subscribes to every topic at one look, so
    # its subscription of the progress means all
    exploring = recorder(bringup, work / 'exploring', map_rebuild.REBUILD_TOPICS)
    client.wait(lambda: client.node.count_subscribers(map_rebuild.PROGRESS) > 0, 60.0,
                'the recorder')
    answer = client.call(Trigger, '/pose_explorer/explore', timeout_s=400.0)
    assert answer.success, answer.message
    stop(exploring)
    # two touches, recorded
    before = client.node.count_subscribers(TILE_INFO)
    touching = recorder(bringup, work / 'touching', REPLAYED + (COMMANDS, TILE_INFO))
    client.wait(lambda: client.node.count_subscribers(TILE_INFO) > before, 60.0,
                'the second recorder')
    moved = {u: trials.touch([u], duration_s=0.3)[u] for u in (11, 10)}
    stop(touching)
    return SimpleNamespace(bringup=bringup, client=client, map_file=map_file, work=work,
                           moved=moved)


def test_map_rebuild_gives_the_tile_the_explorer_stored(session, capsys):
    stored = SensoryMotorMap.load(session.map_file).tiles
    assert len(stored) == 1
    tiles, left_out = map_rebuild.rebuild(session.work / 'exploring')
    assert len(tiles) == 1 and not left_out
    tile, theirs = tiles[0]
    assert theirs is not None          # the tile on /sensory_motor_map/new_tile
    np.testing.assert_allclose(theirs.lateral, stored[0].lateral, atol=1e-9)
    np.testing.assert_allclose(tile.pose, stored[0].pose, atol=1e-3)
    diff = np.abs(tile.lateral - stored[0].lateral)
    print(f'rebuilt against stored: mean |dw| {diff.mean():.5f}, max {diff.max():.5f}')
    # the same frames give the same weights, to the bit (measured: 6 of 7 columns); a
    # record may start a frame off where the recorder saw the progress line and the
    # frames in another order than the explorer did. That moves a weight a unit feels
    # well (|w| >= 0.1) by under 0.01, and may flip the sign of one it barely feels (eq.
    # 6's ratio of a joint that hardly moves the unit, the paper's own caveat): measured
    # -0.0528 against +0.0528 once
    w = np.abs(stored[0].lateral)
    assert np.all(diff[w >= 0.1] < 0.01), diff
    assert np.all(diff[w < 0.1] <= 2 * w[w < 0.1] + 0.01), diff
    assert diff.mean() < 0.005
    # with the other method: that method's tile, from the same records
    (other, _), = map_rebuild.rebuild(session.work / 'exploring', 'regression')[0]
    assert other.method == 'regression' and other.jacobian is not None
    strong = np.abs(stored[0].lateral) >= 0.3
    assert np.mean(np.sign(other.lateral[strong]) == np.sign(stored[0].lateral[strong])) > 0.9
    # the command line writes it, and never over an existing file
    from skin_reflex.__main__ import main
    out = session.work / 'rebuilt.yaml'
    assert main(['map', 'rebuild', str(session.work / 'exploring'), '--out', str(out)]) == 0
    assert "against the explorer's tile" in capsys.readouterr().out
    assert len(SensoryMotorMap.load(out)) == 1
    assert main(['map', 'rebuild', str(session.work / 'exploring'), '--out', str(out)]) == 2
    assert 'never written over' in capsys.readouterr().err


def test_a_bag_without_an_exploration_says_what_is_missing(session, capsys):
    from skin_reflex.__main__ import main
    code = main(['map', 'rebuild', str(session.work / 'touching'), '--out',
                 str(session.work / 'none.yaml')])
    err = capsys.readouterr().err
    assert code == 2 and err.count('\n') == 1
    assert "lacks ['/pose_explorer/progress']" in err, err


def commands_of(path):
    with BagReader(path) as bag:
        return [np.array(deserialize_message(data, Float64MultiArray).data)
                for _, _, _, data in bag.messages([COMMANDS])]


def test_the_touches_replayed_into_fresh_nodes_select_the_tile_and_command_the_same(session):
    bringup, client = session.bringup, session.client
    assert session.moved[11] < -0.005 and session.moved[10] < -0.005   # both evaded
    for name in list(bringup.nodes):
        bringup.nodes.pop(name).stop()
    bringup.start('map_server', map_file=session.map_file)
    node = bringup.start('reflex_mixer')
    reader = PolledReader(client.node, 'replayed')
    commands = reader.subscribe(Float64MultiArray, COMMANDS, messages.RECORDING)
    infos = reader.subscribe(String, TILE_INFO, messages.RECORDING)
    client.wait(lambda: client.node.count_subscribers('/skin/proximity') > 0
                and client.node.count_subscribers('/joint_states') > 0, 30.0,
                'the fresh map server and mixer')
    bag_session.replay(client, session.work / 'touching', REPLAYED)
    client.spin_for(0.5)
    assert 'Traceback' not in node.output()
    replayed = [np.array(m.data) for m in commands.take_all()]
    tiles = {yaml.safe_load(m.data)['index'] for m in infos.take_all()}
    reader.close()
    with BagReader(session.work / 'touching') as bag:
        live_tiles = {yaml.safe_load(deserialize_message(data, String).data)['index']
                      for _, _, _, data in bag.messages([TILE_INFO])}
    assert tiles == live_tiles == {0}
    live = commands_of(session.work / 'touching')
    moving_live = np.array([c for c in live if np.any(c)])
    moving = np.array([c for c in replayed if np.any(c)])
    peak = np.max(np.linalg.norm(moving_live, axis=1))
    # each command of the replay is one the live mixer gave (the same frame through the
    # same tile), and the other way round: nearest distances, relative to the peak
    to_live = np.min(np.linalg.norm(moving[:, None] - moving_live[None], axis=2), axis=1)
    to_replay = np.min(np.linalg.norm(moving_live[:, None] - moving[None], axis=2), axis=1)
    print(f'live {len(moving_live)} moving commands, replay {len(moving)}; peak {peak:.4f} '
          f'rad/s; nearest: replay->live median {np.median(to_live) / peak:.2e} max '
          f'{to_live.max() / peak:.2e}, live->replay median {np.median(to_replay) / peak:.2e}'
          f' max {to_replay.max() / peak:.2e}')
    assert np.max(np.linalg.norm(moving, axis=1)) == pytest.approx(peak, rel=0.02)
    assert np.median(to_live) < 1e-6 * peak and np.median(to_replay) < 1e-6 * peak
    assert to_live.max() < 0.05 * peak and to_replay.max() < 0.05 * peak
    # how many: each mixer reacts to the newest frame when it wakes, and skips frames
    # when it wakes late (measured 461 live, 489 replayed): a reaction either way
    assert len(moving) > 100 and len(moving_live) > 100


def test_the_progress_lines_give_each_exploration_and_each_joints_last_attempt():
    lines = ['pose 1/2: moving there', 'pose 1/2: dof 1/3 a', 'pose 1/2: dof 1/3 a (retry 1)',
             'pose 1/2: dof 2/3 b', 'pose 1/2: dof 3/3 c', 'pose 1/2: dof 3/3 c (retry 1)',
             'pose 2/2: moving there', 'pose 2/2: dof 1/3 a', 'pose 2/2: dof 2/3 b',
             'aborted: units [11] were touched while exploring', 'pose: dof 2/3 b']
    found = map_rebuild.find_explorations(list(enumerate(lines)))
    assert [(e.label, e.joints, e.start_ns, e.aborted) for e in found] == [
        ('pose 1/2', ['a', 'b', 'c'], 1, ''),
        ('pose 2/2', ['a', 'b', None], 7, 'aborted: units [11] were touched while exploring')]
    assert found[0].joint_start_ns == {'a': 2, 'b': 3, 'c': 5}   # the retries' lines
    # the last line: a bag that began mid-exploration has no first joint: left out
