"""
Record a running session into a rosbag2 bag, and play a bag back, over DDS.

What ``ros2 bag record`` and ``ros2 bag play`` do, for an install without the ros2 CLI
(``python -m skin_reflex record`` and ``replay``). The recorder takes the messages as
CDR bytes from polled subscriptions (``skin_reflex.ros.polling``: the 1 kHz skin frames
cost no deserialization and no executor wake-up), with each topic's QoS adapted to its
publishers as rosbag2 does: transient local when they all are (the unit list, the
active tile), reliable when they all are; topics whose publishers appear later are
recorded from then on. Stamps are each message's receive time (system clock), as
rosbag2's. The player publishes the bytes again at the recorded pace, once discovery has
matched the subscribers that are there, and skips topics whose types are not installed.
"""

import importlib
import time

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from skin_reflex.ros import messages
from skin_reflex.ros.polling import PolledReader
from skin_reflex.wire.bag import BagError, BagReader, BagWriter, refuse_existing

# what a skin_reflex session is: the arm, the skin, the commands, the map's choice, and
# the explorer's progress and tiles, from which `map rebuild` computes the tiles again
# (the graph's names: a bag holds fully qualified topics)
SESSION_TOPICS = tuple('/' + topic.lstrip('/') for topic in (
    messages.JOINT_STATES, messages.SKIN_ACCEL, messages.SKIN_PROXIMITY,
    messages.SKIN_TEMPERATURE, messages.SKIN_UNITS, messages.COMMANDS,
    messages.ACTIVE_TILE, messages.ACTIVE_TILE_INFO, messages.CLOCK, messages.DIAGNOSTICS,
    messages.EXPLORER_PROGRESS, messages.NEW_TILE))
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
           progress=None):
    """
    Record topics of the graph a GraphClient sees into a new bag; return {topic: count}.

    Recording starts at once; a topic is subscribed as soon as a publisher of it appears,
    at any time of the recording (as ``ros2 bag record`` does), so the recorder may be
    started before what it records. Each message is stamped with its own receive time
    (DDS's reception timestamp, system clock), not the time of the poll that took it.
    Each topic's first message is said (from then on its publishers reach the bag: a
    subscription the graph shows may not be matched to them yet). Topics that never had
    a publisher are said at the end. The bag is closed, complete up to the last message
    taken, also when recording is interrupted (Ctrl-C).
    """
    say = progress or (lambda text: None)
    refuse_existing(out)   # before discovery, not after it
    topics = [client.node.resolve_topic_name(t) for t in topics]   # as the graph names them
    writer = BagWriter(out, storage)
    reader = PolledReader(client.node, 'recorder')
    subs, heard = {}, set()
    say(f'recording {topics} for {duration_s:g} s into {out}')
    start = time.monotonic()
    try:
        try:
            next_look = start
            while True:
                now = time.monotonic()
                if now >= next_look and len(subs) < len(topics):
                    next_look = now + LOOK_PERIOD_S
                    for topic, msgtype in new_publishers(client.node, topics, subs).items():
                        qos = recording_qos(client.node, topic)
                        writer.add_topic(topic, msgtype,
                                         qos.reliability == ReliabilityPolicy.RELIABLE,
                                         qos.durability == DurabilityPolicy.TRANSIENT_LOCAL)
                        subs[topic] = reader.subscribe(message_class(msgtype), topic, qos,
                                                       raw=True)
                        if now > start + LOOK_PERIOD_S:
                            say(f'{topic}: a publisher after {now - start:.1f} s: recording it')
                finished = now >= start + duration_s
                for topic in sorted(write_taken(writer, subs) - heard):
                    heard.add(topic)
                    say(f'{topic}: a first message after {time.monotonic() - start:.1f} s')
                if finished:
                    break
                time.sleep(0.005)
        except KeyboardInterrupt:
            # Ctrl-C ends the recording early: what was taken is written and closed
            say(f'stopped by Ctrl-C after {time.monotonic() - start:.1f} s')
    finally:
        reader.close()
        writer.close()
    missing = [t for t in topics if t not in subs]
    if missing:
        say(f'not recorded, no publisher in {time.monotonic() - start:.1f} s: {missing}')
    return dict(writer.counts)


# how often the recorder looks for publishers of the topics it has not subscribed yet
LOOK_PERIOD_S = 0.2


def new_publishers(node, topics, subscribed):
    """Return {topic: type} of the topics not subscribed yet that have a publisher now."""
    graph = dict(node.get_topic_names_and_types())
    return {t: graph[t][0] for t in topics if t not in subscribed and t in graph
            and node.get_publishers_info_by_topic(t)}


def write_taken(writer, subs):
    """Write the messages waiting in the subscriptions in the order they came; return topics."""
    taken = []
    for topic, sub in subs.items():
        message = sub.take_with_info()
        while message is not None:
            data, info = message
            taken.append((info.get('received_timestamp') or time.time_ns(), topic, data))
            message = sub.take_with_info()
    taken.sort(key=lambda m: m[0])
    for stamp_ns, topic, data in taken:
        writer.write(topic, stamp_ns, data)
    return {topic for _, topic, _ in taken}


# before playing: at least this long for discovery, and until the matched subscribers
# have not changed for SETTLE_S, at most discovery_s (replay's argument)
MIN_DISCOVERY_S = 2.0
SETTLE_S = 0.5
# after playing: how long reliable subscribers may take to acknowledge the last messages
ACK_TIMEOUT_S = 5.0


def replay(client, path, topics=None, rate=1.0, progress=None, wait_for_subscribers=0,
           discovery_s=10.0, delay_s=0.0):
    """
    Publish a bag's messages again at their recorded pace (times rate); return the count.

    Topics recorded from transient-local publishers are published transient local. A
    topic whose message type is not installed is left out, said once with the others
    (as ``ros2 bag play`` does). Before the first message the player waits until every
    subscriber the graph shows on the played topics is matched (no message lost to
    discovery), and with wait_for_subscribers until each played topic has that many,
    up to discovery_s; then delay_s more. In the end, reliable subscribers get
    ACK_TIMEOUT_S to acknowledge every message, and progress says how many subscribers
    each topic had, and which joined after its first message. A bag that cannot be read,
    or whose storage disagrees with its metadata, raises BagError (after what could be
    read was played).
    """
    if not rate > 0.0:
        raise BagError(f'rate must be positive, got {rate}')
    say = progress or (lambda text: None)
    with BagReader(path) as bag:
        known = bag.topics()
        chosen = [client.node.resolve_topic_name(t) for t in topics] if topics \
            else sorted(known)
        bag.check_topics(chosen)
        classes, skipped = {}, {}
        for topic in chosen:
            try:
                classes[topic] = message_class(known[topic][0])
            except BagError:
                skipped[topic] = known[topic][0]
        if skipped:
            say('not played, message type not installed: '
                + ', '.join(f'{t} ({m})' for t, m in sorted(skipped.items())))
        if not classes:
            raise BagError(f'no topic of {path} can be played: the message types of '
                           f'{sorted(skipped)} are not installed')
        publishers = {}
        for topic, msg_class in classes.items():
            latched = bag.latched(topic)
            qos = QoSProfile(depth=1 if latched else 1000,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                             else DurabilityPolicy.VOLATILE)
            publishers[topic] = client.node.create_publisher(msg_class, topic, qos)
        count = 0
        counts = dict.fromkeys(publishers, 0)
        at_first = {}
        start_wall = start_bag = None
        try:
            # Ctrl-C while it waits for the subscribers ends it as one while it plays
            wait_for_matches(client.node, publishers, wait_for_subscribers, discovery_s, say)
            if delay_s > 0.0:
                time.sleep(delay_s)
            say(f'playing {sum(known[t][1] for t in publishers)} messages on '
                f'{sorted(publishers)} from {path} ({bag.duration_s():.1f} s) at rate {rate:g}')
            for topic, _, stamp_ns, data in bag.messages(list(publishers)):
                if start_bag is None:
                    start_wall, start_bag = time.monotonic(), stamp_ns
                ahead = start_wall + (stamp_ns - start_bag) * 1e-9 / rate - time.monotonic()
                if ahead > 0.0:
                    time.sleep(ahead)
                publisher = publishers[topic]
                if topic not in at_first:
                    at_first[topic] = publisher.get_subscription_count()
                publisher.publish(bytes(data))
                counts[topic] += 1
                count += 1
            for publisher in publishers.values():      # the last messages arrive
                publisher.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))
        except KeyboardInterrupt:
            say(f'stopped by Ctrl-C after {count} messages')
        for topic, publisher in sorted(publishers.items()):
            now = publisher.get_subscription_count()
            late = now - at_first.get(topic, now)
            say(f'  {topic}: {counts[topic]} messages, {now} subscribers'
                + (f' ({late} matched after its first message: they missed what came '
                   'before)' if late > 0 else ''))
    return count


def wait_for_matches(node, publishers, wanted, timeout_s, say):
    """
    Wait until the publishers are matched to every subscriber the graph shows.

    And to at least ``wanted`` each, the matches and the graph's nodes unchanged for
    SETTLE_S, at least MIN_DISCOVERY_S; at most timeout_s, then say what is missing. A
    subscriber whose participant is not discovered in that time can still miss the
    start: ``wanted`` is the sure way, and the summary names a late one.
    """
    start = time.monotonic()
    last, changed = None, start
    while True:
        now = time.monotonic()
        matched = {t: p.get_subscription_count() for t, p in publishers.items()}
        # the graph's subscribers, less none of ours: the player subscribes to nothing
        seen = {t: node.count_subscribers(t) for t in publishers}
        # and the graph's nodes: one more may bring subscribers the graph does not show yet
        state = (matched, sorted(node.get_node_names_and_namespaces()))
        if state != last:
            last, changed = state, now
        complete = all(matched[t] >= max(seen[t], wanted) for t in publishers)
        if complete and now - start >= MIN_DISCOVERY_S and now - changed >= SETTLE_S:
            return
        if now - start >= timeout_s:
            short = {t: f'{matched[t]} of {max(seen[t], wanted)}' for t in publishers
                     if matched[t] < max(seen[t], wanted)}
            say(f'playing after {timeout_s:g} s of discovery with subscribers still '
                f'missing: {short}')
            return
        time.sleep(0.02)
