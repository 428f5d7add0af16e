"""
PolledTimeSource over real DDS: a node on sim time follows /clock without its executor.

A publisher of /clock in one GraphClient, a node with ``use_sim_time_by_default`` in
another context: its clock, timers and jump callbacks follow the published time, its
executor holds no /clock subscription (rclpy's TimeSource would put one there, woken
at /clock's rate), and ``use_sim_time`` switches the thread on and off.
"""

import threading

from builtin_interfaces.msg import Time
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from skin_reflex.clients.graph_client import GraphClient, wait_until
from skin_reflex.ros import messages
from skin_reflex.ros.node_main import use_sim_time_by_default
from skin_reflex.ros.sim_clock import close_clock, PolledTimeSource


@pytest.fixture
def pair(domain_id):
    """Yield (clock publisher's client, the sim-time node, its executor)."""
    client = GraphClient(env_domain_id=domain_id)
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = Node('clock_follower', context=context)
    source = use_sim_time_by_default(node)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        yield client, node, source
    finally:
        executor.shutdown(timeout_sec=1.0)
        close_clock(node)
        node.destroy_node()
        rclpy.shutdown(context=context)
        client.close()


def publish_until(client, node, seconds, condition=None, what='the node to follow /clock'):
    """Publish /clock at ``seconds`` until condition() (default: the node's clock there)."""
    publisher = client.node.create_publisher(Clock, '/clock', 10)
    msg = Clock(clock=Time(sec=int(seconds), nanosec=int(round(seconds % 1 * 1e9))))
    condition = condition or (lambda: abs(messages.clock_s(node) - seconds) < 1e-9)

    def spin():
        publisher.publish(msg)
        client.spin(0.02)
    wait_until(condition, 20.0, spin, what)
    client.node.destroy_publisher(publisher)


def test_the_clock_follows_clock_without_a_subscription_of_the_executor(pair):
    client, node, source = pair
    assert isinstance(source, PolledTimeSource)
    assert node.get_parameter('use_sim_time').value is True
    # what an executor would wake up for: none of the node's own subscriptions is /clock
    assert all(sub.topic_name != '/clock' for sub in node.subscriptions)
    publish_until(client, node, 12.5)
    publish_until(client, node, 13.25)
    assert source.ros_time_is_active


def test_timers_and_jump_callbacks_run_on_the_polled_time(pair):
    client, node, _ = pair
    publish_until(client, node, 100.0)
    fired, jumps = [], []
    node.create_timer(1.0, lambda: fired.append(messages.clock_s(node)))
    keep = messages.on_time_jump_back(node, jumps.append)
    publish_until(client, node, 101.5, lambda: fired, 'the sim-time timer')
    assert fired[0] == pytest.approx(101.5)
    publish_until(client, node, 40.0, lambda: jumps, 'the jump callback')
    assert jumps[0] == pytest.approx(61.5)
    del keep


def test_use_sim_time_switches_the_thread_off_and_on(pair):
    client, node, source = pair
    publish_until(client, node, 7.0)
    node.set_parameters([Parameter('use_sim_time', value=False)])
    assert not source.ros_time_is_active
    assert messages.clock_s(node) > 1e9        # wall time again (seconds since 1970)
    assert source._thread is None and source._reader is None   # thread and helper gone
    node.set_parameters([Parameter('use_sim_time', value=True)])
    publish_until(client, node, 8.0)
    assert all(sub.topic_name != '/clock' for sub in node.subscriptions)
