"""The kuka_sim node over DDS: joint states, the velocity interface and its safety."""

import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from skin_reflex.nodes.kuka_sim import time_msg
from skin_reflex.ros import messages
from skin_reflex.ros.messages import stamp_to_s
from std_msgs.msg import Float64MultiArray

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


@pytest.mark.parametrize('t_s, expected', [
    (12.0 - 1e-10, (12, 0)), (11.9999999, (11, 999999900)), (0.0015, (0, 1500000))])
def test_sim_time_stamps_never_lose_a_second_to_rounding(t_s, expected):
    stamp = time_msg(t_s)
    assert (stamp.sec, stamp.nanosec) == expected
