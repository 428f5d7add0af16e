"""
A reflex a real arm accepts, over DDS with the real nodes and a strict sim (issue #37).

kuka_sim checks every command as a real arm's controller does (``strict_limits``: the
first command into a position bound, beyond an acceleration limit or a velocity limit
stops the arm until ``~/recover``), against the installed KUKA joint_limits.yaml. The
mixer reads the same limits. Tiles come from the skin model of an ideal map
(test_reflex_everywhere's), so that any pose has one.

- Near a bound: joint 1 starts 0.05 rad below its upper bound, and the touched unit is
  one whose unbounded evasion turns joint 1 up. Joint 1 does not move on toward its
  bound, the other joints evade, and the arm never trips.
- A task and a touch: a task turns joint 1 at 0.2 rad/s; a touch midway is evaded; the
  task goes on after it; the arm never trips. The task then goes silent: the arm stops
  within task_timeout_s and the ramp.
- A blind skin: a unit's sensors stuck (kuka_sim's ``stuck_unit``), the bridge takes it
  for dead, and the task ramps to a stop until the unit senses again.
"""

import signal

import numpy as np
import pytest
from sensor_msgs.msg import JointState
from skin_reflex.core.robot_model import RobotModel
from skin_reflex.demo.real_arm import bound_evading_unit, kuka_limits, SimLimitCounts
from skin_reflex.demo.trials import TouchTrials
from skin_reflex.ros import messages
from skin_reflex.ros.messages import stamp_to_s
from skin_reflex.wire.joint_limits import read_limits_yaml, urdf_limits
from skin_reflex.wire.tile_message import parse_tile_info
from skin_reflex.wire.touch import touch_yaml
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import SetBool
from test_reflex_everywhere import ideal_map_and_model, KEY_POSES, URDF
import yaml

pytestmark = pytest.mark.sim

MARGIN_RAD = 0.1
KUKA_LIMITS = URDF.parents[1] / 'config' / 'kuka_joint_limits.yaml'
# the acceleration limit every ramp keeps: the smallest in that file
KUKA_ACCELERATION = min(entry['max_acceleration'] for entry in read_limits_yaml(
    KUKA_LIMITS.read_text()).values())


@pytest.fixture(scope='module')
def strict_system(graph, domain_id, tmp_path_factory):
    bringup, client = graph
    map_file = ideal_map_and_model(tmp_path_factory.mktemp('map') / 'map.yaml')
    upper = urdf_limits(URDF.read_text())['lbr_iiwa_joint_1'][1]
    start = KEY_POSES[0].copy()
    start[0] = upper - 0.05
    port = 42000 + domain_id
    bringup.start('kuka_sim', skin_port=port, initial_positions=start.tolist(),
                  strict_limits=True)
    bringup.start('skin_bridge', listen_port=port)
    bringup.start('reflex_mixer', reaction='normal_dls')
    bringup.start('map_server', map_file=map_file, tile_source='skin_model')
    trials = TouchTrials(client, list(range(1, 16)))
    client.subscribe(JointState, messages.JOINT_STATES, messages.SENSOR)
    client.sim_limits = SimLimitCounts(client)
    client.statuses = []
    client.subscribe(String, '/reflex_mixer/status', messages.LATCHED,
                     on_message=lambda msg: client.statuses.append(msg.data))
    client.commands = []       # every command, as a listener sees it (none dropped)
    client.subscribe(Float64MultiArray, messages.COMMANDS, messages.RECORDING,
                     on_message=lambda msg: client.commands.append(np.array(msg.data)))
    trials.wait_ready()
    # every command counted from here on: the listener matched the mixer's writer (once in
    # CI its first commands came only after the first test's touch had ended)
    client.wait(lambda: client.commands, 60.0, "the mixer's commands at the listener")
    # a tile at every pose: the skin model's, once the map server has made it
    client.subscribe(String, messages.ACTIVE_TILE_INFO, messages.LATCHED)
    client.wait(lambda: messages.ACTIVE_TILE_INFO in client.latest and parse_tile_info(
        client.latest[messages.ACTIVE_TILE_INFO].data).get('source') == 'skin_model', 60.0,
        "the skin model's tile")
    return bringup, client, trials, start, upper


def positions(client):
    return np.array(client.latest[messages.JOINT_STATES].position)


def assert_ramped(client):
    """No step between two consecutive commands beyond 1 ms of the acceleration limit."""
    assert len(client.commands) > 1, 'no commands seen'
    steps = np.abs(np.diff(np.array(client.commands), axis=0))
    assert steps.max() <= KUKA_ACCELERATION * 0.001 + 1e-9, steps.max()


def task_driver(client, trials, task):
    """Return drive(seconds): send the task every 10 ms of wall time for seconds of sim time."""
    task_pub = client.node.create_publisher(Float64MultiArray, '/reflex_mixer/task_commands',
                                            messages.RELIABLE)
    client.wait(lambda: task_pub.get_subscription_count() > 0, 30.0, "the mixer's task input")

    def drive(seconds):
        end = trials.sim_time() + seconds
        while trials.sim_time() < end:
            task_pub.publish(Float64MultiArray(data=task.tolist()))
            client.spin_for(0.01)
    return drive


def task_passing(client, drive, task, more_s=2.0):
    """
    Drive the task on until the mixer passes it and the arm follows it; return the status.

    A stall of the skin frames beyond ``stale_timeout_s`` (a busy machine: 20 ms of sim
    time) stops the arm, as stale inputs must, and the task passes again once the frames
    come: one look at the status could fall in such a stop (a landing CI run: 'stopping',
    'skin data stale'). Gives up after ``more_s`` of sim time; the caller asserts.
    """
    end = None
    while True:
        status = yaml.safe_load(client.latest['/reflex_mixer/status'].data)
        state = client.latest[messages.JOINT_STATES]
        if status['task'] == 'passed' and status['state'] == 'task' and \
                abs(state.velocity[0] - task[0]) < 0.05:
            return status
        now = stamp_to_s(state.header.stamp)
        if end is None:
            end = now + more_s
        elif now > end:
            return status
        drive(0.05)


def assert_the_arm_took_every_command(bringup, client):
    """Assert the strict sim refused nothing, each step kept the ramp, every node is up."""
    counts = client.sim_limits.counts()
    assert not any(counts.values()), (counts, bringup.nodes['kuka_sim'].output()[-3000:])
    assert_ramped(client)
    bringup.check_alive()


def test_near_a_bound_the_other_joints_evade_and_the_arm_never_trips(strict_system):
    bringup, client, trials, start, upper = strict_system
    # a unit whose unbounded evasion turns joint 1 up, and that the other joints can
    # still move away (one on the first link cannot evade with joint 1 held)
    unit = bound_evading_unit(RobotModel(URDF.read_text()), positions(client),
                              kuka_limits(str(URDF)))
    assert unit is not None
    client.wait(lambda: client.sim_limits.counts() is not None, 5.0, "kuka_sim's diagnostics")
    moved = trials.touch([unit], duration_s=0.5)[unit]
    q = positions(client)
    assert q[0] <= upper - MARGIN_RAD + 0.05 + 1e-3, q      # not on toward the bound
    assert moved * 1000.0 < -1.0, (moved, client.statuses[-6:])
    assert_the_arm_took_every_command(bringup, client)
    status = yaml.safe_load(client.latest['/reflex_mixer/status'].data)
    assert set(status) >= {'state', 'joints', 'units', 'task'}


def test_a_task_goes_on_beside_a_touch_and_stops_when_it_goes_silent(strict_system):
    bringup, client, trials, start, upper = strict_system
    task = np.zeros(7)
    task[0] = -0.2           # away from the bound it starts near
    before = positions(client)[0]
    drive = task_driver(client, trials, task)
    drive(0.5)
    swept = before - positions(client)[0]
    assert swept > 0.05, swept        # the task moves the arm (0.2 rad/s for 0.5 s)
    status = task_passing(client, drive, task)
    assert status['task'] == 'passed', status
    # touched midway: the unit evades while the task goes on
    unit = 15
    row = trials.row[unit]
    before_touch = trials.poses()[row]
    trials.publisher.publish(String(data=touch_yaml([unit], 1.0, 0.3)))
    drive(0.3)
    moved = np.dot(trials.poses()[row, :3] - before_touch[:3], before_touch[3:])
    assert moved * 1000.0 < -1.0, moved
    # after the touch: the task's own command again
    drive(0.4)
    status = task_passing(client, drive, task)
    assert status['task'] == 'passed' and status['state'] == 'task', status
    assert abs(np.array(client.latest[messages.JOINT_STATES].velocity)[0] - task[0]) < 0.05
    # silent: the arm stops within task_timeout_s and the ramp, in sim time (twice under
    # the suite's load the newest joint state a second of wall time later was in the ramp)
    silent_s = trials.sim_time()
    client.wait(lambda: stamp_to_s(client.latest[messages.JOINT_STATES].header.stamp)
                > silent_s + 0.5, 30.0, 'a joint state 0.5 s of sim time after the task')
    js = client.latest[messages.JOINT_STATES]
    assert np.max(np.abs(js.velocity)) < 0.01, js.velocity
    assert_the_arm_took_every_command(bringup, client)


def conflicting_pair(model, pose):
    """Return the two units whose evasions alone turn the joints most against each other."""
    jacobians, _ = model.unit_readings(model.joint_names, pose)
    alone = {}
    for unit, jacobian in zip(model.su_ids, jacobians):
        omega = np.linalg.lstsq(jacobian, [0.0, 0.0, -1.0], rcond=None)[0]
        if np.linalg.norm(jacobian[2]) > 0.05:          # a unit the joints can move away
            alone[unit] = omega / np.linalg.norm(omega)
    pairs = [(float(alone[a] @ alone[b]), a, b) for a in alone for b in alone if a < b]
    return min(pairs)


def test_two_touches_that_conflict_move_neither_unit_into_its_hand(strict_system):
    bringup, client, trials, start, upper = strict_system
    cosine, first, second = conflicting_pair(RobotModel(URDF.read_text()), positions(client))
    assert cosine < -0.5, (cosine, first, second)      # their evasions pull apart
    count = len(client.commands)
    moved = trials.touch([first, second], duration_s=0.5)
    # a compromise: neither moves toward its hand (each hand 1 mm away: it would be
    # touched), and the command keeps every limit
    assert max(moved.values()) * 1000.0 < 0.5, (moved, cosine)
    assert np.any(np.array(client.commands[count:])), 'the touches were commanded'
    assert_the_arm_took_every_command(bringup, client)


def test_a_task_stops_in_a_ramp_when_the_skin_goes_quiet_stale_or_blind(strict_system):
    bringup, client, trials, start, upper = strict_system
    task = np.zeros(7)
    task[0] = -0.2
    drive = task_driver(client, trials, task)

    def moving():
        return np.max(np.abs(client.latest[messages.JOINT_STATES].velocity))

    def status():
        return yaml.safe_load(client.latest['/reflex_mixer/status'].data)

    def stick(unit):
        assert client.set_parameters('kuka_sim', stuck_unit=unit)[0].successful
    # the mixer told to be quiet (~/react false), its skin data stale (the bridge
    # stopped), and a unit dead (its sensors stuck, kuka_sim's stuck_unit: the bridge
    # takes it for dead after freeze_samples, 0.5 s): each time the task's motion ends in
    # a ramp the strict arm takes, and goes on once the skin can protect the arm again
    for stop, resume, seconds, says in (
            (lambda: client.call(SetBool, '/reflex_mixer/react', SetBool.Request(data=False)),
             lambda: client.call(SetBool, '/reflex_mixer/react', SetBool.Request(data=True)),
             0.6, None),
            (lambda: bringup.nodes['skin_bridge'].process.send_signal(signal.SIGSTOP),
             lambda: bringup.nodes['skin_bridge'].process.send_signal(signal.SIGCONT),
             0.6, None),
            (lambda: stick(5), lambda: stick(0), 1.2, 'stopped: units [5] send no proximity')):
        drive(0.3)
        task_passing(client, drive, task)
        assert moving() > 0.15, (client.latest[messages.JOINT_STATES].velocity, status())
        stop()
        try:
            drive(seconds)                    # the task goes on asking
            assert moving() < 0.01, (client.latest[messages.JOINT_STATES].velocity, status())
            assert says is None or status()['task'].startswith(says), status()
        finally:
            resume()
        client.spin_for(0.5)
    drive(0.5)
    task_passing(client, drive, task)
    assert moving() > 0.15, (client.latest[messages.JOINT_STATES].velocity, status())
    assert status()['task'] == 'passed', status()
    assert_the_arm_took_every_command(bringup, client)
