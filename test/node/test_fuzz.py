"""
Seeded fuzzing of every input, into the running nodes over real UDP and DDS.

Thousands of random, truncated and mutated datagrams and messages each: the node stays
up, its counters account for every one, and the real data keeps flowing. The seed is
fixed: a failure comes back when the test runs again.
"""

import random
import socket
import time

from chain_arm import ARM, publish_joint_states
from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from skin_reflex.core.frame_assembly import BAD
from skin_reflex.ros import messages
from skin_reflex.ros.messages import datagram_counters
from skin_reflex.ros.messages import to_multiarray
from skin_reflex.wire import datagram
from skin_reflex.wire.tile_message import tile_identity
from std_msgs.msg import (Float32MultiArray, Float64MultiArray, MultiArrayDimension, String,
                          UInt16MultiArray)
import yaml

pytestmark = pytest.mark.sim

SEED = 20261213


def mutations(rng, good, count):
    """Yield count byte strings: random, truncated, bit-flipped, and good-CRC nonsense."""
    for n in range(count):
        kind = n % 4
        if kind == 0:
            yield bytes(rng.getrandbits(8) for _ in range(rng.randrange(0, 64)))
        elif kind == 1:
            yield good[:rng.randrange(0, len(good))]
        elif kind == 2:
            data = bytearray(good)
            for _ in range(rng.randrange(1, 4)):
                data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
            yield bytes(data)
        else:
            body = datagram._BODY.pack(
                datagram.MAGIC, rng.choice((1, 1, 2)), rng.choice((3, 7, 11, 99)),
                rng.getrandbits(32), rng.getrandbits(64), *(rng.randrange(-32768, 32768)
                                                            for _ in range(3)),
                rng.getrandbits(16), rng.randrange(-32768, 32768))
            yield body + datagram._CRC.pack(datagram._crc(body))


def section_mutations(rng, good, count):
    """Yield count section datagrams: mutated as mutations() does, and good-CRC nonsense."""
    for n, data in enumerate(mutations(rng, good, count)):
        if n % 4 != 3:
            yield data
            continue
        # a readable header with nonsense in it: N, ids (twice, unknown), values
        units = rng.randrange(0, 40)
        header = (datagram.MAGIC + bytes([rng.choice((2, 2, 3)), 0])
                  + rng.getrandbits(16).to_bytes(2, 'little')
                  + rng.getrandbits(32).to_bytes(4, 'little')
                  + rng.getrandbits(64).to_bytes(8, 'little')
                  + rng.choice((units, units, rng.getrandbits(16))).to_bytes(2, 'little'))
        samples = b''.join(
            rng.choice((3, 7, 11, 99, 7)).to_bytes(2, 'little')
            + bytes(rng.getrandbits(8) for _ in range(10)) for _ in range(units))
        yield header + samples + datagram._CRC.pack(datagram._crc(header + samples))


def bridge_counters(client, timeout_s=5.0):
    """Return the bridge's counters of its next /diagnostics (kuka_sim publishes there too)."""
    deadline = time.monotonic() + timeout_s
    while True:
        counters = datagram_counters(client.wait_for_message(messages.DIAGNOSTICS, timeout_s))
        if 'skin_bridge' in counters or time.monotonic() > deadline:
            return counters['skin_bridge']


def test_fuzzed_datagrams_are_each_counted_and_the_real_units_keep_coming(graph, domain_id):
    bringup, client = graph
    port = 39000 + domain_id
    # datagrams from any port of this host: the fuzzer's are decoded, not dropped unread
    bringup.start('kuka_sim', skin_port=port)
    bringup.start('skin_bridge', listen_port=port, sender_address='127.0.0.1')
    client.subscribe(DiagnosticArray, messages.DIAGNOSTICS)
    client.subscribe(Float32MultiArray, messages.SKIN_PROXIMITY, messages.RELIABLE)
    client.wait(lambda: messages.DIAGNOSTICS in client.latest and datagram_counters(
        client.latest[messages.DIAGNOSTICS]).get('skin_bridge', {}).get('frames', 0) > 500,
        60.0, 'the real units')
    rng = random.Random(SEED)
    good = datagram.encode_fields(7, 1, 10**6, 10, -20, 256, 400, 2512)
    good_section = datagram.encode_section(0, 1, 10**6, [3, 7, 11],
                                           np.tile([10, -20, 256], (3, 1)),
                                           np.array([30, 400, 30]), np.full(3, 2512))
    fuzzer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent = 0
    try:
        # both versions, one after the other, as a skin of both kinds would send them
        for data in (d for pair in zip(mutations(rng, good, 4000),
                                       section_mutations(rng, good_section, 4000))
                     for d in pair):
            fuzzer.sendto(data, ('127.0.0.1', port))
            sent += 1
            if sent % 200 == 0:
                client.spin(0.001)   # a pace the kernel's buffer takes without loss
    finally:
        fuzzer.close()
    frames = client.counts[messages.SKIN_PROXIMITY]
    client.spin_for(2.0)
    counters = bridge_counters(client)
    bad = sum(counters[k] for k in BAD)
    # each unit sample counted once: the sim's and the fuzzer's together
    assert counters['received'] == counters['accepted'] + counters['discovery'] + bad
    assert bad >= 0.95 * sent, (bad, sent, counters)
    assert counters['section_datagrams'] > 4000           # the sim's and the fuzzer's
    # real frames go on (at the sim's pace: a busy machine's is slower)
    client.wait(lambda: client.counts[messages.SKIN_PROXIMITY] > frames + 500, 30.0,
                '500 real frames after the fuzzing')
    prox = messages.from_multiarray(client.latest[messages.SKIN_PROXIMITY], ('unit',))
    assert prox.shape == (15,)
    bringup.check_alive()
    bringup.nodes.pop('skin_bridge').stop()
    bringup.nodes.pop('kuka_sim').stop()


def random_text(rng):
    """Return a random YAML-ish text: structures, truncations, garbage, deep nests."""
    good = yaml.safe_dump({'id': 'x', 'su_ids': [1, 2], 'dof_names': ['j1', 'j2'],
                           'pose': [0.1, 0.2], 'lateral': [[0.1, 0.2], [0.3, 0.4]]})
    kind = rng.randrange(6)
    if kind == 0:
        return good[:rng.randrange(len(good))]
    if kind == 1:
        chars = list(good)
        for _ in range(rng.randrange(1, 6)):
            chars[rng.randrange(len(chars))] = rng.choice('[]{}:,-&*!|>\'"\n .0e9')
        return ''.join(chars)
    if kind == 2:
        return ''.join(rng.choice('[]{}:,- abc019.\n&*') for _ in range(rng.randrange(80)))
    if kind == 3:
        depth = rng.randrange(10, 3000)
        return '[' * depth + ']' * depth
    if kind == 4:
        value = rng.choice([None, 1e308, -1, 'x', [], {}, [[1]], float('nan'), True])
        key = rng.choice(['su_ids', 'dof_names', 'pose', 'lateral', 'id', 'duration_s'])
        data = yaml.safe_load(good)
        data[key] = value
        return yaml.safe_dump(data)
    return yaml.safe_dump(rng.choice([[1, 2], 'text', 3, {'a': {'b': {'c': [1]}}}]))


def test_fuzzed_tile_messages_are_each_answered_and_the_server_stays_up(graph, tmp_path):
    bringup, client = graph
    server = bringup.start('map_server', use_sim_time=False,
                           map_file=str(tmp_path / 'map.yaml'))
    answers = []
    client.subscribe(String, messages.TILE_RESULT, on_message=answers.append)
    # as the explorer: the map server stores tiles from that node only
    publisher = client.named_node('pose_explorer').create_publisher(String, messages.NEW_TILE,
                                                                    messages.RELIABLE)
    client.wait(lambda: publisher.get_subscription_count() > 0
                and client.node.count_publishers(messages.TILE_RESULT) > 0, 30.0,
                'the map server')
    client.spin_for(0.5)
    rng = random.Random(SEED)
    sent = 0
    for _ in range(250):
        for _ in range(8):      # within both ends' queue depth of 10: none is lost
            publisher.publish(String(data=random_text(rng)))
            sent += 1
        client.wait(lambda: len(answers) == sent, 10.0, f'the answers to {sent} messages')
    assert all(isinstance(yaml.safe_load(a.data)['stored'], bool) for a in answers)
    assert server.alive()
    bringup.nodes.pop('map_server').stop()


def random_multiarray(rng, msg_type=Float32MultiArray):
    """Return a MultiArray with random labels, sizes, strides and data."""
    msg = msg_type()
    for _ in range(rng.randrange(0, 4)):
        msg.layout.dim.append(MultiArrayDimension(
            label=rng.choice(['unit', 'axis', 'dof', '', 'x']), size=rng.randrange(0, 20),
            stride=rng.randrange(0, 100)))
    values = [rng.choice([0.0, 400.0, -1.0, float('nan'), float('inf'), 1e30, 1023.0])
              for _ in range(rng.randrange(0, 60))]
    msg.data = values if msg_type is not UInt16MultiArray else [
        int(abs(v)) % 65536 if np.isfinite(v) else 0 for v in values]
    return msg


def test_fuzzed_skin_and_tile_messages_leave_the_mixers_commands_safe(graph):
    bringup, client = graph
    mixer = bringup.start('reflex_mixer', **ARM, use_sim_time=False, joints=['j1', 'j2'],
                          stale_timeout_s=0.5, max_velocity_rad_s=0.5)
    arm = publish_joint_states(client)
    node, map_server = client.node, client.named_node('map_server')
    pubs = {
        'prox': node.create_publisher(Float32MultiArray, messages.SKIN_PROXIMITY,
                                      messages.RELIABLE),
        'accel': node.create_publisher(Float32MultiArray, messages.SKIN_ACCEL,
                                       messages.RELIABLE),
        'tile': map_server.create_publisher(Float32MultiArray, messages.ACTIVE_TILE,
                                            messages.LATCHED),
        'info': map_server.create_publisher(String, messages.ACTIVE_TILE_INFO,
                                            messages.LATCHED),
        'units': node.create_publisher(UInt16MultiArray, messages.SKIN_UNITS,
                                       messages.LATCHED),
        # bytes that are no JointState's CDR, beside the arm's own joint states
        'joint_states': node.create_publisher(JointState, messages.JOINT_STATES,
                                              messages.RELIABLE)}
    commands = []
    client.subscribe(Float64MultiArray, messages.COMMANDS, messages.RELIABLE,
                     on_message=lambda m: commands.append(list(m.data)))
    client.wait(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 30.0,
                'the mixer')
    rng = random.Random(SEED)
    info = {'index': 0, 'distance': 0.0, 'su_ids': [1, 2, 3], 'dof_names': ['j1', 'j2']}
    good = np.zeros((3, 2))
    for n in range(3000):
        kind = n % 5
        if kind == 0:
            pubs['units'].publish(to_multiarray(np.array(rng.choice([[1, 2, 3], [1, 2], []]),
                                                         dtype=np.uint16), ('unit',),
                                                UInt16MultiArray))
        elif kind == 1:
            good = np.clip(np.array([[rng.uniform(-1, 1)] * 2] * 3), -1, 1)
            pubs['tile'].publish(rng.choice([random_multiarray(rng),
                                             to_multiarray(good, ('unit', 'dof'))]))
        elif kind == 2:
            # an info of the last good table, or of none
            pubs['info'].publish(String(data=rng.choice([random_text(rng), yaml.safe_dump(
                dict(info, **tile_identity(good)))])))
        elif kind == 3:
            pubs['accel'].publish(random_multiarray(rng))
        else:
            pubs['prox'].publish(rng.choice([random_multiarray(rng), to_multiarray(
                np.array([rng.choice([0.0, 400.0, 1000.0]) for _ in range(3)]), ('unit',))]))
        if n % 50 == 0:
            pubs['joint_states'].publish(bytes(rng.randrange(256)
                                               for _ in range(rng.randrange(0, 120))))
            client.spin(0.001)
    client.spin_for(1.0)
    assert mixer.alive(), mixer.output()[-3000:]
    assert 'reaction failed' not in mixer.output()
    assert '/joint_states ignored: ' in mixer.output()
    assert commands, 'the mixer commanded nothing at all'
    for command in commands:
        assert len(command) == 2 and np.all(np.isfinite(command)), command
        assert np.max(np.abs(command)) <= 0.5 + 1e-9, command
    bringup.nodes.pop('reflex_mixer').stop()
    arm.set()      # the next tests' /joint_states are the sim's


def test_fuzzed_commands_and_touches_leave_the_arm_within_its_limits(graph, domain_id):
    from sensor_msgs.msg import JointState
    bringup, client = graph
    sim = bringup.start('kuka_sim', skin_port=38000 + domain_id)
    client.subscribe(JointState, messages.JOINT_STATES, messages.RELIABLE)
    command_pub = client.node.create_publisher(Float64MultiArray, messages.COMMANDS,
                                               messages.RELIABLE)
    touch_pub = client.node.create_publisher(String, '/kuka_sim/touch', 10)
    client.wait(lambda: command_pub.get_subscription_count() > 0
                and touch_pub.get_subscription_count() > 0, 60.0, 'the sim')
    limits = np.array([1.71, 1.71, 1.75, 2.27, 2.44, 3.14, 3.14])
    rng = random.Random(SEED)
    fastest = np.zeros(7)
    for n in range(3000):
        size = rng.choice([7, 7, 7, 0, 3, 8, 100])
        values = [rng.choice([0.0, 0.2, -0.2, 1e9, -1e308, float('nan'), float('inf')])
                  for _ in range(size)]
        command_pub.publish(Float64MultiArray(data=values))
        if n % 10 == 0:
            touch_pub.publish(String(data=random_text(rng)))
        if n % 20 == 0:
            client.spin(0.002)
            if messages.JOINT_STATES in client.latest:
                fastest = np.maximum(fastest, np.abs(
                    client.latest[messages.JOINT_STATES].velocity))
    client.spin_for(1.0)
    assert sim.alive(), sim.output()[-3000:]
    assert np.all(fastest <= limits + 1e-6), fastest
    before = client.counts[messages.JOINT_STATES]
    client.spin_for(0.5)
    assert client.counts[messages.JOINT_STATES] > before    # the sim goes on
    bringup.nodes.pop('kuka_sim').stop()
