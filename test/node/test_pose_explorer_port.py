"""The explorer's ExplorationPort over real DDS: what a record keeps of /joint_states."""

import subprocess
import sys
import threading
import time

import pytest
from rclpy.node import Node
from sensor_msgs.msg import JointState
from skin_reflex.clients.graph_client import GraphClient, wait_until
from skin_reflex.nodes.pose_explorer_port import ExplorationPort
from skin_reflex.ros import messages
from skin_reflex.ros.skin_branches import SkinBranches
from std_msgs.msg import Float64MultiArray

JOINTS = ['j1', 'j2']


@pytest.fixture(scope='module')
def arm(domain_id):
    """Yield (a /joint_states publisher as the sim's, the port of an explorer-like node)."""
    client = GraphClient(env_domain_id=domain_id)
    owner = Node('port_owner', context=client.context)
    owner.command_pub = owner.create_publisher(Float64MultiArray,
                                               messages.COMMANDS, messages.RELIABLE)
    port = ExplorationPort(owner, SkinBranches(), threading.Lock(), keep_alive=lambda: None)
    publisher = client.node.create_publisher(JointState, messages.JOINT_STATES,
                                             messages.RELIABLE)
    wait_until(lambda: publisher.get_subscription_count() == 1, 20.0, client.spin,
               'the port to match /joint_states')
    yield publisher, port
    port.close()
    owner.destroy_node()
    client.close()


def publish(publisher, stamps_s, names=JOINTS):
    for t in stamps_s:
        msg = JointState(name=names, position=[t, -t][:len(names)])
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), round(t % 1 * 1e9)
        publisher.publish(msg)


def tick_until(port, last_s):
    """Tick until the joint state stamped ``last_s`` is taken; return the ticks' stamps."""
    stamps = [port.next_tick()[0]]
    while stamps[-1] < last_s - 1e-6:
        stamps.append(port.next_tick()[0])
    return stamps


def test_a_record_keeps_every_joint_state_that_came_between_two_ticks(arm):
    """A starved explorer ticks on the newest; the record still holds all (the regression)."""
    publisher, port = arm
    publish(publisher, [0.5 + 0.001 * k for k in range(5)])
    time.sleep(0.5)                 # all of them delivered: the next tick takes them at once
    assert port.next_tick()[0] == pytest.approx(0.504)
    publish(publisher, [0.9, 0.901])
    time.sleep(0.5)
    port.begin_record()             # what came before the record is not part of it
    stamps = [1.0 + 0.001 * k for k in range(30)]
    publish(publisher, stamps[:10])
    publish(publisher, [1.0095], names=['j1', 'j1'])     # malformed: skipped, said
    publish(publisher, stamps[10:])
    time.sleep(0.5)
    ticks = tick_until(port, stamps[-1])
    record = port.end_record(0)
    assert ticks[0] == pytest.approx(stamps[-1])    # the tick is the newest
    assert [t for t, _, _ in record['js']] == pytest.approx(stamps)
    assert all(names == JOINTS for _, names, _ in record['js'])
    assert record['js'][3][2] == pytest.approx([1.003, -1.003])


def test_outside_a_record_a_tick_takes_the_newest_good_joint_state(arm):
    publisher, port = arm
    publish(publisher, [2.0, 2.001])
    publish(publisher, [2.002], names=['j1'] * 2)        # the newest, malformed
    time.sleep(0.5)
    t, positions = port.next_tick()
    assert t == pytest.approx(2.001) and positions == {'j1': 2.001, 'j2': -2.001}


def test_the_explorer_has_the_mathematics_of_its_tiles_loaded_before_it_explores():
    """
    scipy.signal (eq. 6's filter, the regression's smoothing) comes with the explorer.

    Imported at the first tile instead (41fd261), it held the exploration for a second of
    CPU and more while the arm waited at the pose: the mixer's quiet lease ran out, and
    the mixer reacted again in the middle of the exploration (seen in test_skin_branches:
    "quiet lease lapsed", once a run).
    """
    code = 'import sys, skin_reflex.nodes.pose_explorer; print("scipy.signal" in sys.modules)'
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=120)
    assert result.stdout.strip().splitlines()[-1] == 'True', result.stdout + result.stderr
