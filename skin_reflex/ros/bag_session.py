"""
Record a running session into a rosbag2 bag, and play a bag back, over DDS.

What ``ros2 bag record`` and ``ros2 bag play`` do, for an install without the ros2 CLI
(``python -m skin_reflex record`` and ``replay``). The recorder takes the messages as
CDR bytes from polled subscriptions (``skin_reflex.ros.polling``: the 1 kHz skin frames
cost no deserialization and no executor wake-up), with each topic's QoS adapted to its
publishers as rosbag2 does: transient local when they all are (the unit list, the
active tile), reliable when they all are. Stamps are the receive times (system clock),
as rosbag2's. The player publishes the bytes again at the recorded pace.
"""

import importlib
import time

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from skin_reflex.bag import BagError, BagReader, BagWriter, refuse_existing
from skin_reflex.ros import messages
from skin_reflex.ros.polling import PolledReader

# what a skin_reflex session is: the arm, the skin, the commands, the map's choice (the
# graph's names: a bag holds fully qualified topics)
SESSION_TOPICS = tuple('/' + topic.lstrip('/') for topic in (
    messages.JOINT_STATES, messages.SKIN_ACCEL, messages.SKIN_PROXIMITY,
    messages.SKIN_TEMPERATURE, messages.SKIN_UNITS, messages.COMMANDS,
    messages.ACTIVE_TILE, messages.ACTIVE_TILE_INFO, messages.CLOCK, messages.DIAGNOSTICS))
RECORDING_DEPTH = 5000   # 5 s of a 1 kHz topic between two polls would still fit


def message_class(msgtype):
    """Return the rclpy message class of 'pkg/msg/Name', or raise BagError."""
    package, _, name = msgtype.partition('/msg/')
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError, ValueError):
        raise BagError(f'message type {msgtype} is not installed') from None


def recording_qos(node, topic):
    """Return the QoS to record a topic with, adapted to its publishers."""
    publishers = node.get_publishers_info_by_topic(topic)
    latched = bool(publishers) and all(
        p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers)
    reliable = bool(publishers) and all(
        p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in publishers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=RECORDING_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
        else DurabilityPolicy.VOLATILE)


def record(client, out, topics=SESSION_TOPICS, duration_s=10.0, storage='mcap',
           discovery_s=5.0, progress=None):
    """
    Record topics of the graph a GraphClient sees into a new bag; return {topic: count}.

    Topics that have no publisher within discovery_s are left out (progress says so);
    none at all is a BagError. The bag is closed, complete up to the last message taken,
    also when recording is interrupted (Ctrl-C).
    """
    say = progress or (lambda text: None)
    refuse_existing(out)   # before discovery, not after it
    topics = [client.node.resolve_topic_name(t) for t in topics]   # as the graph names them
    types = {}
    deadline = time.monotonic() + discovery_s
    while time.monotonic() < deadline and len(types) < len(topics):
        client.spin(0.05)
        graph = dict(client.node.get_topic_names_and_types())
        types = {t: graph[t][0] for t in topics if t in graph
                 and client.node.get_publishers_info_by_topic(t)}
    missing = [t for t in topics if t not in types]
    if not types:
        raise BagError(f'none of the topics {list(topics)} has a publisher')
    if missing:
        say(f'not recorded, no publisher: {missing}')
    writer = BagWriter(out, storage)
    reader = PolledReader(client.node, 'recorder')
    try:
        subs = {}
        for topic, msgtype in types.items():
            qos = recording_qos(client.node, topic)
            writer.add_topic(topic, msgtype, qos.reliability == ReliabilityPolicy.RELIABLE,
                             qos.durability == DurabilityPolicy.TRANSIENT_LOCAL)
            subs[topic] = reader.subscribe(message_class(msgtype), topic, qos, raw=True)
        say(f'recording {sorted(subs)} for {duration_s:g} s into {out}')
        start = time.monotonic()
        end = start + duration_s
        try:
            while True:
                finished = time.monotonic() >= end
                for topic, sub in subs.items():
                    for data in sub.take_all():
                        writer.write(topic, time.time_ns(), data)
                if finished:
                    break
                time.sleep(0.005)
        except KeyboardInterrupt:
            # Ctrl-C ends the recording early: what was taken is written and closed
            say(f'stopped by Ctrl-C after {time.monotonic() - start:.1f} s')
    finally:
        reader.close()
        writer.close()
    return dict(writer.counts)


def replay(client, path, topics=None, rate=1.0, progress=None):
    """
    Publish a bag's messages again at their recorded pace (times rate); return the count.

    Topics recorded from transient-local publishers are published transient local.
    A bag that cannot be read, or whose storage disagrees with its metadata, raises
    BagError (after what could be read was played).
    """
    if not rate > 0.0:
        raise BagError(f'rate must be positive, got {rate}')
    say = progress or (lambda text: None)
    with BagReader(path) as bag:
        known = bag.topics()
        chosen = [client.node.resolve_topic_name(t) for t in topics] if topics \
            else sorted(known)
        bag.check_topics(chosen)
        publishers = {}
        for topic in chosen:
            latched = bag.latched(topic)
            qos = QoSProfile(depth=1 if latched else 1000,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                             else DurabilityPolicy.VOLATILE)
            publishers[topic] = client.node.create_publisher(
                message_class(known[topic][0]), topic, qos)
        say(f'playing {sum(known[t][1] for t in chosen)} messages on {chosen} from {path} '
            f'({bag.duration_s():.1f} s) at rate {rate:g}')
        client.spin_for(0.5)   # discovery: let the subscribers match
        count = 0
        start_wall = start_bag = None
        try:
            for topic, _, stamp_ns, data in bag.messages(chosen):
                if start_bag is None:
                    start_wall, start_bag = time.monotonic(), stamp_ns
                ahead = start_wall + (stamp_ns - start_bag) * 1e-9 / rate - time.monotonic()
                if ahead > 0.0:
                    time.sleep(ahead)
                publishers[topic].publish(bytes(data))
                count += 1
            client.spin_for(0.2)   # the last messages leave
        except KeyboardInterrupt:
            say(f'stopped by Ctrl-C after {count} messages')
    return count
