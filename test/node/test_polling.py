"""PolledReader and PolledSubscription over real DDS: a publisher and a polled reader."""

import time

import pytest
from skin_reflex.clients.graph_client import GraphClient, wait_until
from skin_reflex.ros import messages
from skin_reflex.ros.polling import PolledReader
from std_msgs.msg import Int32

TOPIC = '/polling_test'


@pytest.fixture(scope='module')
def pair(domain_id):
    client = GraphClient(env_domain_id=domain_id)
    reader = PolledReader(client.node, 'polled_reader')
    publisher = client.node.create_publisher(Int32, TOPIC, messages.RECORDING)
    sub = reader.subscribe(Int32, TOPIC, messages.RECORDING)
    wait_until(lambda: publisher.get_subscription_count() == 1, 20.0, client.spin,
               'the polled reader to match')
    yield publisher, sub
    reader.close()
    client.close()


def publish(publisher, values):
    for v in values:
        publisher.publish(Int32(data=v))


def take_until(sub, count, timeout_s=10.0):
    taken = []
    deadline = time.monotonic() + timeout_s
    while len(taken) < count and time.monotonic() < deadline:
        sub.wait(0.1)
        taken += sub.take_all()
    return [m.data for m in taken]


def test_nothing_published_nothing_taken(pair):
    _, sub = pair
    assert sub.take() is None
    assert sub.take_all() == []
    assert sub.newest() is None
    started = time.monotonic()
    assert sub.wait(0.2) is False
    assert time.monotonic() - started >= 0.15


def test_take_all_returns_every_message_in_order(pair):
    publisher, sub = pair
    publish(publisher, range(100))
    assert take_until(sub, 100) == list(range(100))
    assert sub.take() is None


def test_newest_drops_the_older_messages(pair):
    publisher, sub = pair
    publish(publisher, [1, 2, 3])
    wait_until(lambda: sub.wait(0.1), 10.0, lambda: None, 'a message')
    time.sleep(0.2)   # all three delivered
    assert sub.newest().data == 3
    assert sub.take() is None


def test_wait_reports_a_ready_message_without_taking_it(pair):
    publisher, sub = pair
    publish(publisher, [7])
    wait_until(lambda: sub.wait(0.1), 10.0, lambda: None, 'a message')
    assert sub.wait(0.0) is True   # still there
    assert sub.take().data == 7
    assert sub.wait(0.0) is False


def test_a_message_is_taken_with_its_publishers_gid_as_the_graph_names_it(domain_id):
    # rcl_take_serialized_message through ctypes (polling._RclTake): should rclpy or rmw
    # change the message info's layout, the gid would not be the graph's
    from rclpy.serialization import deserialize_message
    client = GraphClient('gid_client', env_domain_id=domain_id)
    reader = PolledReader(client.node, 'sourced_reader')
    try:
        sub = reader.subscribe(Int32, '/sourced_test', messages.RECORDING)
        talker = client.named_node('sourced_talker')
        publisher = talker.create_publisher(Int32, '/sourced_test', messages.RECORDING)
        wait_until(lambda: publisher.get_subscription_count() == 1, 20.0, client.spin,
                   'the polled reader to match')
        publisher.publish(Int32(data=42))
        wait_until(lambda: sub.wait(0.1), 10.0, lambda: None, 'a message')
        raw, gid = sub.take_sourced()
        assert deserialize_message(raw, Int32).data == 42
        graph = {bytes(info.endpoint_gid): info.node_name
                 for info in client.node.get_publishers_info_by_topic('/sourced_test')}
        assert graph.get(gid) == 'sourced_talker', (gid.hex(), graph)
        assert sub.take_sourced() is None
    finally:
        reader.close()
        client.close()
