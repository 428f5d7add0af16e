"""
A recorded session computed again (issue #12), with the real nodes, sim and recorder.

An exploration of one pose is recorded and its tile rebuilt offline by ``map rebuild``
against the tile the explorer stored; two touches are recorded and replayed, on sim
time, into a fresh map_server and reflex_mixer, which must select the same tile and
command the same velocities as the live ones did.
"""

from pathlib import Path
import signal
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from skin_reflex.clients import bag_session, map_rebuild
from skin_reflex.core.compare import ideal_lateral
from skin_reflex.core.names import METHOD_PAPER
from skin_reflex.core.smmap import SensoryMotorMap
from skin_reflex.demo.trials import TouchTrials
from skin_reflex.ros import messages
from skin_reflex.ros.paths import default_urdf
from skin_reflex.ros.polling import PolledReader
from skin_reflex.wire.bag import BagReader
from skin_reflex.wire.joint_limits import read_limits_yaml
from skin_reflex.wire.progress import parse_line, RecordedLine
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger
import yaml

pytestmark = pytest.mark.sim

COMMANDS, TILE_INFO = '/' + messages.COMMANDS, '/' + messages.ACTIVE_TILE_INFO
# what the fresh nodes are fed: what the sim and the bridge published
# the shipped KUKA joint_limits.yaml's acceleration limit: what every ramp keeps
KUKA_ACCELERATION = min(entry['max_acceleration'] for entry in read_limits_yaml(
    (Path(__file__).resolve().parents[2] / 'config' / 'kuka_joint_limits.yaml').read_text())
    .values())
REPLAYED = ('/clock', '/joint_states', '/skin/units', '/skin/proximity', '/skin/accel')


def recorder(bringup, out, topics):
    """Start ``python -m skin_reflex record`` on the graph, as a terminal would."""
    process = subprocess.Popen(
        [sys.executable, '-m', 'skin_reflex', 'record', '--out', str(out), '--topics',
         *topics, '--seconds', '600'], env={**bringup.env, 'PYTHONUNBUFFERED': '1'},
        stdout=open(f'{out}.log', 'w'),
        stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    process.log_path = f'{out}.log'
    return process


def wait_for_recorder(client, process, topics, before, streaming):
    """
    Wait until the recorder records: its subscriptions, and a message of each stream.

    Each topic has one subscriber more than before (the recorder's), and the recorder
    has had a first message of each streaming topic: a subscription the graph shows may
    not be matched to its publishers yet, and the first messages would be lost (seen on a
    busy machine: 5 of some 450 commands of a touch in the bag).
    """
    client.wait(lambda: all(client.node.count_subscribers(t) > before[t] for t in topics),
                60.0, f'the recorder to subscribe to {list(topics)}')
    client.wait(lambda: all(f'{t}: a first message' in open(process.log_path).read()
                            for t in streaming), 60.0,
                f'the recorder to have a message of each of {list(streaming)}')


def stop(process):
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 0, stderr
    return open(process.log_path).read()


@pytest.fixture(scope='module')
def session(graph, domain_id, tmp_path_factory):
    bringup, client = graph
    work = tmp_path_factory.mktemp('session')
    map_file = str(work / 'map.yaml')
    port = 43000 + domain_id
    bringup.start('kuka_sim', skin_port=port)
    bringup.start('skin_bridge', listen_port=port)
    bringup.start('map_server', map_file=map_file)
    # proximity alone: the commands follow from the recorded frames and the tile only
    bringup.start('reflex_mixer', modalities=['proximity'])
    bringup.start('pose_explorer')
    trials = TouchTrials(client, list(range(1, 16)))
    trials.wait_ready()
    before = {t: client.node.count_subscribers(t) for t in map_rebuild.REBUILD_TOPICS}
    # the exploration, recorded: once the recorder is subscribed to every topic (it
    # subscribes to each as it sees its publisher)
    exploring = recorder(bringup, work / 'exploring', map_rebuild.REBUILD_TOPICS)
    # the explorer's progress and tiles come only once it explores
    wait_for_recorder(client, exploring, map_rebuild.REBUILD_TOPICS, before,
                      (map_rebuild.UNITS, map_rebuild.ACCEL, map_rebuild.JOINT_STATES))
    answer = client.call(Trigger, '/pose_explorer/explore', timeout_s=400.0)
    assert answer.success, answer.message
    stop(exploring)
    # two touches, recorded
    topics = REPLAYED + (COMMANDS, TILE_INFO)
    before = {t: client.node.count_subscribers(t) for t in topics}
    touching = recorder(bringup, work / 'touching', topics)
    wait_for_recorder(client, touching, topics, before, topics)
    moved = {u: trials.touch([u], duration_s=0.3)[u] for u in (11, 10)}
    stop(touching)
    return SimpleNamespace(bringup=bringup, client=client, map_file=map_file, work=work,
                           moved=moved)


def urdf_jacobians(tile):
    """Return the default robot's unit Jacobians at a tile's pose (units x 3 x dofs)."""
    from skin_reflex.sim.kinematics import Kinematics
    kinematics = Kinematics(default_urdf())
    try:
        return kinematics.tile_truth(tile.pose_by_name(), tile.su_ids, tile.dof_names)
    finally:
        kinematics.close()


def test_map_rebuild_gives_the_tile_the_explorer_stored(session, capsys):
    stored = SensoryMotorMap.load(session.map_file).tiles
    assert len(stored) == 1
    tiles, left_out = map_rebuild.rebuild(session.work / 'exploring')
    assert len(tiles) == 1 and not left_out, (len(tiles), left_out)
    tile, theirs, by_arrival = tiles[0]
    assert theirs is not None          # the tile on /sensory_motor_map/new_tile
    np.testing.assert_allclose(theirs.lateral, stored[0].lateral, atol=1e-9)
    np.testing.assert_allclose(tile.pose, stored[0].pose, atol=1e-3)
    # every joint's record found by its first frame (the explorer's "recorded" line): the
    # frames the explorer took, so its weights, to the bit
    assert by_arrival == []
    np.testing.assert_array_equal(tile.lateral, stored[0].lateral)
    # a bag without those lines (an older explorer's): each record is the frames that
    # arrived after its progress line, which may start some frames off where the
    # recorder saw the line and the frames in another order than the explorer did (on a
    # busy machine, up to 5 frames either way). Its ends then hold other noise, and eq.
    # 6's peak-to-peak amplitudes with them: a weight a unit feels well moves by a
    # percent or two of itself (a CI run's bag rebuilt at each shift of 1 to 12 frames:
    # 1.5 % at the most, 0.0117 of 0.784), under 0.02. One it barely feels may flip its
    # sign (eq. 6's ratio of a joint that hardly moves the unit, the paper's own caveat).
    # Where a weight is well defined the URDF says: the joint moves the unit well (>= 0.1
    # m/rad) and not only sideways (|w*| >= 0.1). Elsewhere eq. 6's ratio is noise of
    # either sign (a joint that moves a unit along its surface: w* = 0 with a large
    # Jacobian)
    data = map_rebuild.read_bag(session.work / 'exploring')
    older = [(stamp, text) for stamp, text in data['progress']
             if not isinstance(parse_line(text), RecordedLine)]
    assert len(older) < len(data['progress'])
    exploration, = map_rebuild.find_explorations(older)
    arrived, by_arrival = map_rebuild.rebuild_tile(exploration, data, METHOD_PAPER)
    assert by_arrival == list(tile.dof_names)
    diff = np.abs(arrived.lateral - stored[0].lateral)
    print(f'rebuilt by arrival against stored: mean |dw| {diff.mean():.5f}, max '
          f'{diff.max():.5f}')
    w = np.maximum(np.abs(stored[0].lateral), np.abs(arrived.lateral))
    truth = urdf_jacobians(stored[0])
    ideal = np.array([ideal_lateral(c) for c in truth])
    defined = (np.linalg.norm(truth, axis=1) >= 0.1) & (np.abs(ideal) >= 0.1)
    assert defined.sum() >= 0.2 * defined.size, defined.sum()    # 27 of 105 here
    assert np.all(diff[defined] < 0.02), (diff[defined].max(), diff, defined)
    assert np.all(diff[~defined] <= 2 * w[~defined] + 0.01), (diff, defined)
    assert diff.mean() < 0.005, diff.mean()
    # with the other method: that method's tile, from the same records
    (other, _, _), = map_rebuild.rebuild(session.work / 'exploring', 'regression')[0]
    assert other.method == 'regression' and other.jacobian is not None
    # (on the paper's rectangular window, which does not suit it: the significance test
    # zeroes some cells, 6 of 25 strong ones in one run; those it keeps agree in sign)
    strong = np.abs(stored[0].lateral) >= 0.3
    kept = strong & (other.lateral != 0.0)
    agree = np.mean(np.sign(other.lateral[kept]) == np.sign(stored[0].lateral[kept]))
    assert kept.sum() >= 0.5 * strong.sum() and agree > 0.9, (kept.sum(), strong.sum(), agree)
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
    node = bringup.start('reflex_mixer', modalities=['proximity'])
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
    # every command is ramped (within 1 ms of the KUKA's acceleration limit from the one
    # before), and once a ramp has reached its target the command holds it: a moving
    # command that repeats the one before is eqs. 7 and 8's for one recorded frame
    for commands in (live, replayed):
        steps = np.abs(np.diff(np.array(commands), axis=0))
        assert steps.max() <= KUKA_ACCELERATION * 0.001 + 1e-9, steps.max()
    moving_live = settled(live)
    moving = settled(replayed)
    # what eqs. 7 and 8 give for each recorded frame through the tile: each mixer reacts to
    # the newest frame when it wakes, so which frames it commands depends on the load;
    # that every settled command it gives is one of these does not
    possible = possible_commands(session.work / 'touching',
                                 SensoryMotorMap.load(session.map_file).tiles[0])
    peak = np.max(np.linalg.norm(possible, axis=1))

    def off(commands):
        return np.min(np.linalg.norm(commands[:, None] - possible[None], axis=2), axis=1)
    print(f'live {len(moving_live)} moving commands, replay {len(moving)}, {len(possible)} '
          f'distinct possible; peak {peak:.4f} rad/s; largest distance to a possible one: '
          f'live {off(moving_live).max():.2e}, replay {off(moving).max():.2e} rad/s')
    assert off(moving_live).max() < 1e-5 * peak     # the check of the check: live as well
    assert off(moving).max() < 1e-5 * peak
    assert len(moving) > 100 and len(moving_live) > 100


def settled(commands):
    """Return the moving commands that repeat the one before: ramps that reached their target."""
    return np.array([c for b, c in zip(commands, commands[1:])
                     if np.any(c) and np.array_equal(b, c)])


def possible_commands(path, tile):
    """Return the distinct commands eqs. 7 and 8 give for a bag's proximity frames."""
    from skin_reflex.core import reaction
    from std_msgs.msg import Float32MultiArray
    with BagReader(path) as bag:
        frames = [messages.from_multiarray(deserialize_message(data, Float32MultiArray),
                                           ('unit',))
                  for _, _, _, data in bag.messages(['/skin/proximity'])]
    lateral = tile.lateral.astype(np.float32).astype(np.float64)   # as the tile travels
    commands = []
    for prox in frames:
        rho = reaction.proximity_reaction(prox, reaction.PROXIMITY_THRESHOLD_TICKS, 'switch')
        omega = reaction.map_to_joint_velocities(lateral, reaction.DEFAULT_PSI * rho)
        commands.append(reaction.clamp_velocities(omega, 0.5))
    return np.unique(np.round(np.array(commands), 12), axis=0)
