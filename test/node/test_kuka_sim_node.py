"""The kuka_sim node over DDS: joint states, the velocity interface and its safety."""

import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from skin_reflex.bringup.processes import NodeProcess
from skin_reflex.nodes.kuka_sim import time_msg
from skin_reflex.ros import messages
from skin_reflex.ros.messages import stamp_to_s
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.sim

JOINT = 'lbr_iiwa_joint_1'


@pytest.fixture(scope='module')
def sim(graph, domain_id):
    bringup, client = graph
    bringup.start('kuka_sim', skin_port=40000 + domain_id, command_timeout_s=0.1)
    client.subscribe(JointState, messages.JOINT_STATES, messages.RELIABLE)
    client.subscribe(Clock, '/clock')
    publisher = client.node.create_publisher(Float64MultiArray, messages.COMMANDS,
                                             messages.RELIABLE)
    client.wait_for_message(messages.JOINT_STATES, 30.0)
    client.wait(lambda: publisher.get_subscription_count() > 0, 10.0, 'the sim to subscribe')
    return bringup, client, publisher


def sim_now(client):
    return stamp_to_s(client.latest[messages.JOINT_STATES].header.stamp)


def velocity(client, joint=JOINT):
    msg = client.latest[messages.JOINT_STATES]
    return msg.velocity[list(msg.name).index(joint)]


def command_for(client, publisher, values, sim_duration_s):
    """Publish a command at about 200 Hz (wall) for a span of sim time."""
    end = sim_now(client) + sim_duration_s
    while sim_now(client) < end:
        publisher.publish(Float64MultiArray(data=list(values)))
        client.spin_for(0.005)


def test_joint_states_carry_every_joint_by_name(sim):
    _, client, _ = sim
    msg = client.wait_for_message(messages.JOINT_STATES)
    assert list(msg.name) == [f'lbr_iiwa_joint_{i}' for i in range(1, 8)]
    assert len(msg.position) == len(msg.velocity) == len(msg.effort) == 7
    assert np.allclose(msg.position, [0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0], atol=0.02)
    before = stamp_to_s(client.wait_for_message('/clock').clock)
    client.spin_for(0.3)
    assert stamp_to_s(client.latest['/clock'].clock) > before


def test_command_moves_the_joint_and_a_timeout_stops_it(sim):
    _, client, publisher = sim
    command_for(client, publisher, [0.3, 0, 0, 0, 0, 0, 0], 0.3)
    assert velocity(client) == pytest.approx(0.3, abs=0.03)
    stopped_at = sim_now(client)
    # no command any more: after 100 ms of timeout and the 20 ms lag the joint is still
    client.wait(lambda: sim_now(client) > stopped_at + 0.3, 20.0, '0.3 s of sim time')
    assert abs(velocity(client)) < 0.01
    log = sim[0].nodes['kuka_sim'].output()
    assert 'no command for 0.1 s: stopping the arm' in log
    # and the same command again moves it again (the sim takes each command once)
    command_for(client, publisher, [0.3, 0, 0, 0, 0, 0, 0], 0.3)
    assert velocity(client) == pytest.approx(0.3, abs=0.03)


def test_a_wrong_length_or_nan_command_is_rejected_and_the_arm_stays_safe(sim):
    bringup, client, publisher = sim
    command_for(client, publisher, [0.0] * 7, 0.2)
    start = sim_now(client)
    position = client.latest[messages.JOINT_STATES].position[0]
    while sim_now(client) < start + 0.3:
        publisher.publish(Float64MultiArray(data=[1.0, 1.0, 1.0]))
        publisher.publish(Float64MultiArray(data=[float('nan')] + [1.0] * 6))
        client.spin_for(0.005)
    msg = client.latest[messages.JOINT_STATES]
    assert abs(msg.velocity[0]) < 0.01
    assert msg.position[0] == pytest.approx(position, abs=0.005)
    log = bringup.nodes['kuka_sim'].output()
    assert 'command of 3 values rejected: expected 7' in log
    assert 'command with NaN or infinity rejected' in log
    bringup.check_alive()


def test_a_huge_command_is_clamped_with_a_warning_and_no_joint_passes_its_limit(sim):
    bringup, client, publisher = sim
    limits = np.array([1.71, 1.71, 1.75, 2.27, 2.44, 3.14, 3.14])   # the URDF's
    fastest = np.zeros(7)
    end = sim_now(client) + 0.3
    sign = 1.0
    while sim_now(client) < end:
        publisher.publish(Float64MultiArray(data=[sign * 1e9] * 7))
        client.spin_for(0.005)
        fastest = np.maximum(fastest, np.abs(client.latest[messages.JOINT_STATES].velocity))
    command_for(client, publisher, [0.0] * 7, 0.3)   # and back to rest
    assert np.all(fastest <= limits + 1e-6), fastest
    assert 'beyond their velocity limits' in bringup.nodes['kuka_sim'].output()


def test_two_sources_commanding_at_once_are_reported(sim):
    bringup, client, publisher = sim
    second = client.node.create_publisher(Float64MultiArray, messages.COMMANDS,
                                          messages.RELIABLE)
    client.wait(lambda: second.get_subscription_count() > 0, 10.0, 'the sim to match')
    end = sim_now(client) + 0.3
    while sim_now(client) < end:
        publisher.publish(Float64MultiArray(data=[0.3] + [0.0] * 6))
        second.publish(Float64MultiArray(data=[-0.3] + [0.0] * 6))
        client.spin_for(0.005)
    client.node.destroy_publisher(second)
    command_for(client, publisher, [0.0] * 7, 0.2)
    assert 'commands from two at once' in bringup.nodes['kuka_sim'].output()


def test_a_deeply_nested_touch_is_refused_and_the_sim_goes_on(sim):
    from std_msgs.msg import String
    bringup, client, _ = sim
    touch = client.node.create_publisher(String, '/kuka_sim/touch', 10)
    client.wait(lambda: touch.get_subscription_count() > 0, 10.0, 'the sim to match')
    touch.publish(String(data='[' * 2000 + ']' * 2000))
    touch.publish(String(data='{units: [11], at_s: &a 1.0, duration_s: *a}'))
    log = bringup.nodes['kuka_sim'].output
    client.wait(lambda: 'nests deeper than' in log() and 'aliases' in log(), 10.0,
                'the refusals')
    before = sim_now(client)
    client.spin_for(0.3)
    assert sim_now(client) > before
    bringup.check_alive()


def test_a_touch_of_a_unit_the_robot_lacks_is_answered_on_touch_result(sim):
    import yaml
    from std_msgs.msg import String
    bringup, client, _ = sim
    touch = client.node.create_publisher(String, '/kuka_sim/touch', 10)
    client.subscribe(String, '/kuka_sim/touch_result', messages.LATCHED)
    client.wait(lambda: touch.get_subscription_count() > 0, 10.0, 'the sim to match')
    touch.publish(String(data='{units: [99], distance_mm: 1.0, duration_s: 2.0}'))

    def result():
        latest = client.latest.get('/kuka_sim/touch_result')
        return None if latest is None else yaml.safe_load(latest.data)
    # the latched result of an earlier touch (another test's) may come first
    client.wait(lambda: result() is not None and '[99]' in str(result()['error']), 10.0,
                'the answer to this touch')
    result = result()
    units = list(range(1, 16))
    assert result == {'accepted': False, 'touches': 0, 'robot_units': units,
                      'error': 'touch rejected: touch 0: names units [99] the robot does not '
                               f'have (its units: {units})'}
    assert result['error'] in bringup.nodes['kuka_sim'].output()
    touch.publish(String(data='{units: [11], distance_mm: 20.0, duration_s: 0.01}'))
    client.wait(lambda: yaml.safe_load(client.latest['/kuka_sim/touch_result'].data)[
        'accepted'], 10.0, 'the touch taken')


def test_a_stuck_unit_the_robot_lacks_is_refused_and_one_it_has_is_said(sim):
    bringup, client, _ = sim
    node = bringup.nodes['kuka_sim']
    refused = client.set_parameters('kuka_sim', stuck_unit=99)[0]
    assert not refused.successful and 'stuck_unit 99 is no unit of this skin' in refused.reason
    # each said once the sim's loop has taken it (a step after the parameter is set)
    assert client.set_parameters('kuka_sim', stuck_unit=11)[0].successful
    client.wait(lambda: 'the sensors of unit 11 are stuck' in node.output(), 10.0,
                'the stuck unit said')
    assert client.set_parameters('kuka_sim', stuck_unit=0)[0].successful
    client.wait(lambda: 'no sensor is stuck' in node.output(), 10.0, 'the release said')


@pytest.mark.parametrize('t_s, expected', [
    (12.0 - 1e-10, (12, 0)), (11.9999999, (11, 999999900)), (0.0015, (0, 1500000))])
def test_sim_time_stamps_never_lose_a_second_to_rounding(t_s, expected):
    stamp = time_msg(t_s)
    assert (stamp.sec, stamp.nanosec) == expected


def test_in_lockstep_the_sim_steps_once_per_answer_and_waits_for_it(graph, domain_id):
    """
    lockstep: after each joint state the sim waits for the commander's answer.

    A busy machine that delays the explorer then delays the sim too, instead of letting
    the command time out mid-pattern (issue #9). Without a commander it runs free.
    """
    bringup, client = graph
    ns = '/lockstep'
    bringup.nodes['lockstep_sim'] = NodeProcess(
        'kuka_sim', {'skin_port': 40500 + domain_id, 'lockstep': True,
                     'lockstep_timeout_s': 5.0, 'command_timeout_s': 0.1},
        bringup.env, bringup.log_dir, name='lockstep_sim', namespace=ns)
    states = []
    client.subscribe(JointState, f'{ns}/{messages.JOINT_STATES}', messages.RECORDING,
                     on_message=states.append)
    publisher = client.node.create_publisher(Float64MultiArray, f'{ns}/{messages.COMMANDS}',
                                             messages.RELIABLE)
    client.wait(lambda: states and publisher.get_subscription_count() > 0, 30.0,
                'the lockstep sim')
    # free-running until it is commanded; then it waits, and each answer gives one step
    publisher.publish(Float64MultiArray(data=[0.1] + [0.0] * 6))
    client.spin_for(1.0)     # the free-running states reach this (busy) client meanwhile
    new_states = []
    for _ in range(20):
        count = len(states)
        publisher.publish(Float64MultiArray(data=[0.1] + [0.0] * 6))
        client.wait(lambda: len(states) > count, 10.0, 'the next joint state')
        client.spin_for(0.002)
        new_states.append(len(states) - count)
    assert new_states == [1] * 20
    steps = np.round(np.diff([stamp_to_s(s.header.stamp) for s in states[-20:]]) * 1000)
    assert steps.tolist() == [1] * 19
    # no answer: the sim waits (here up to lockstep_timeout_s, 5 s of wall time)
    waited_at = stamp_to_s(states[-1].header.stamp)
    client.spin_for(1.0)
    assert stamp_to_s(states[-1].header.stamp) - waited_at <= 0.0015
    # still none after lockstep_timeout_s: the commander is gone, the sim runs free
    client.wait(lambda: stamp_to_s(states[-1].header.stamp) - waited_at > 0.5, 30.0,
                'the sim to run free')
    assert 'lockstep: no command for 5 s of wall time' in \
        bringup.nodes['lockstep_sim'].output()
