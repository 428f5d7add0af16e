"""
The skin_bridge node over DDS, fed with datagrams from this test through real UDP.

No sim: the test is the skin, so it knows every value the bridge must decode.
"""

import socket
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from skin_reflex.bringup.processes import NodeProcess
from skin_reflex.core.frame_assembly import SECTION_TIMEOUT_S
from skin_reflex.ros import messages
from skin_reflex.ros.messages import datagram_counters
from skin_reflex.ros.messages import from_multiarray
from skin_reflex.wire import datagram
from skin_reflex.wire.datagram import SkinSample
from std_msgs.msg import Float32MultiArray, UInt16MultiArray

UNITS = [3, 7, 11]


def rmem_max():
    """Return the kernel's cap of a socket's receive buffer (net.core.rmem_max)."""
    with open('/proc/sys/net/core/rmem_max', encoding='ascii') as stream:
        return int(stream.read())


@pytest.fixture(scope='module')
def bridge(graph, domain_id):
    bringup, client = graph
    port = 41000 + domain_id
    # wall time: there is no sim, hence no /clock
    bringup.nodes['skin_bridge'] = NodeProcess(
        'skin_bridge', {'listen_port': port, 'su_ids': UNITS, 'freeze_samples': 30,
                        'temperature_decimation': 1, 'silence_timeout_s': 0.05,
                        # more than the kernel grants: the shortfall is said at start
                        'receive_buffer_bytes': rmem_max() + 1024 * 1024},
        bringup.env, bringup.log_dir, use_sim_time=False)
    for topic in (messages.SKIN_ACCEL, messages.SKIN_PROXIMITY, messages.SKIN_TEMPERATURE):
        client.subscribe(Float32MultiArray, topic, messages.RELIABLE)
    client.subscribe(UInt16MultiArray, messages.SKIN_UNITS, messages.LATCHED)
    client.subscribe(DiagnosticArray, '/diagnostics')
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.wait_for_message(messages.SKIN_UNITS, 30.0)
    skin = Skin(bringup, client, sender, port)
    # a frame the bridge publishes before its writer has matched this test's reader is
    # lost, and a test sends one. Our readers seeing its writers does not say its writers
    # see our readers: under load they did not yet (CI, twice: a 10 s timeout). Only
    # frames arriving say it: the skin sends until every frame topic has one
    skin.send_until_frames_arrive(30.0)
    yield skin
    sender.close()


class Skin:
    """The test's side of the wire: sends samples, reads what the bridge made of them."""

    def __init__(self, bringup, client, sender, port):
        self.bringup, self.client, self.sender, self.port = bringup, client, sender, port
        self.sequence = dict.fromkeys(UNITS + [99], 0)

    def sample(self, unit, accel=(10, -20, 256), prox=400, temp=2512, sequence=None):
        if sequence is None:
            self.sequence[unit] += 1
            sequence = self.sequence[unit]
        # stamped like a real skin: microseconds of its own clock
        return datagram.encode(SkinSample(unit, sequence % 2**32, int(time.monotonic() * 1e6),
                                          accel, prox, temp))

    def send(self, data):
        self.sender.sendto(data, ('127.0.0.1', self.port))

    def send_samples(self, units=UNITS, **fields):
        """Send one sample of each unit, its values varying from one sample to the next."""
        for unit in units:
            jitter = self.sequence[unit] % 5
            values = {'accel': (10 + jitter, -20, 256), 'prox': 400 + unit, **fields}
            self.send(self.sample(unit, **values))

    def frame(self, units=UNITS, **fields):
        """Send one sample of each unit (varying values) and return the next frame."""
        count = self.client.counts[messages.SKIN_PROXIMITY]
        self.send_samples(units, **fields)
        self.client.wait_for_message(messages.SKIN_PROXIMITY, 10.0, after=count)
        self.client.spin_for(0.05)   # frames still on their way
        return (from_multiarray(self.client.latest[messages.SKIN_ACCEL], ('unit', 'axis')),
                from_multiarray(self.client.latest[messages.SKIN_PROXIMITY], ('unit',)))

    def send_until_frames_arrive(self, timeout_s):
        """Send samples until a frame has come on every frame topic since the first."""
        topics = (messages.SKIN_ACCEL, messages.SKIN_PROXIMITY, messages.SKIN_TEMPERATURE)
        start = {topic: self.client.counts[topic] for topic in topics}
        deadline = time.monotonic() + timeout_s
        while not all(self.client.counts[topic] > start[topic] for topic in topics):
            if time.monotonic() > deadline:
                raise TimeoutError(f'no frame on every one of {topics} in {timeout_s:g} s')
            self.send_samples()
            self.client.spin_for(0.2)

    def goes_on_working(self):
        """Assert the bridge is alive and its next frames are whole again."""
        self.bringup.check_alive()
        # the first frame may still show the pause as NaN rows
        self.frame()
        _, prox = self.frame()
        assert np.all(np.isfinite(prox)), prox

    def diagnostics(self):
        """Return ({counter: value}, {unit status name: message}) of the next diagnostics."""
        msg = self.client.wait_for_message('/diagnostics', 5.0)
        while 'skin_bridge' not in datagram_counters(msg):    # another node's (the sim's)
            msg = self.client.wait_for_message('/diagnostics', 5.0)
        units = {s.name: s.message for s in msg.status if 'unit' in s.name}
        return datagram_counters(msg)['skin_bridge'], units


def test_a_receive_buffer_the_kernel_caps_is_said_at_start_with_the_cure(bridge):
    output = bridge.bringup.nodes['skin_bridge'].output()
    asked = rmem_max() + 1024 * 1024
    assert (f'the skin socket has a receive buffer of {rmem_max()} bytes, not the {asked} '
            'asked') in output, output
    assert f'sudo sysctl -w net.core.rmem_max={asked}' in output
    assert output.count('receive buffer of') == 1, output


def test_every_field_of_a_datagram_arrives_decoded(bridge):
    assert list(bridge.client.latest[messages.SKIN_UNITS].data) == UNITS
    accel, prox = bridge.frame(accel=(-512, 100, 511), prox=1023, temp=-1234)
    scale = 2 * 9.80665 / 512
    assert np.allclose(accel, [[-512 * scale, 100 * scale, 511 * scale]] * 3, atol=1e-4)
    assert prox.tolist() == [1023.0] * 3
    bridge.client.wait(lambda: bridge.client.latest.get(messages.SKIN_TEMPERATURE) is not None,
                       5.0, 'a temperature frame')
    temp = from_multiarray(bridge.client.latest[messages.SKIN_TEMPERATURE], ('unit',))
    assert np.allclose(temp, -12.34, atol=1e-3)
    layout = bridge.client.latest[messages.SKIN_ACCEL].layout
    assert [(d.label, d.size, d.stride) for d in layout.dim] == [('unit', 3, 9), ('axis', 3, 3)]


def test_rows_follow_the_unit_order(bridge):
    _, prox = bridge.frame()
    assert prox.tolist() == [403.0, 407.0, 411.0]


def test_each_kind_of_bad_datagram_is_counted_and_dropped(bridge):
    before, _ = bridge.diagnostics()
    good = bridge.sample(7)
    corrupt = bytearray(good)
    corrupt[20] ^= 0xFF
    bridge.send(good[:-3])                                   # short
    bridge.send(good + b'\x00')                              # long
    bridge.send(bytes(corrupt))                              # checksum
    bridge.send(bridge.sample(99))                           # unknown unit
    bridge.send(good)
    bridge.send(bridge.sample(7, sequence=bridge.sequence[7] - 5))   # out of order
    bridge.send(b'\x00' * 29)                                # checksum of garbage
    bridge.client.spin_for(0.2)

    def counted():
        after, _ = bridge.diagnostics()
        return all(after[k] - before[k] >= n for k, n in (
            ('short', 1), ('long', 1), ('checksum', 2), ('unknown_unit', 1),
            ('out_of_order', 1)))
    bridge.client.wait(counted, 10.0, 'the bad datagrams to be counted')
    bridge.goes_on_working()


def test_samples_lost_on_the_way_are_counted_from_sequence_gaps(bridge):
    bridge.frame()
    before, _ = bridge.diagnostics()
    bridge.sequence[3] += 3          # three samples of unit 3 never sent
    bridge.frame()
    bridge.client.wait(lambda: bridge.diagnostics()[0]['missing'] - before['missing'] == 3,
                       5.0, 'three missing samples counted')


def test_a_silent_unit_is_reported_dead_and_its_rows_are_nan(bridge):
    bridge.frame()
    # units 3 and 7 go on at about 100 Hz, unit 11 falls silent; a unit's second sample
    # closes a frame without waiting for the silent one
    count = bridge.client.counts[messages.SKIN_PROXIMITY]
    for _ in range(20):
        for unit in (3, 7):
            bridge.send(bridge.sample(unit, accel=(bridge.sequence[unit] % 7, 0, 256)))
        bridge.client.spin_for(0.01)
    bridge.client.wait(lambda: bridge.client.counts[messages.SKIN_PROXIMITY] > count + 10,
                       10.0, 'frames without unit 11')
    prox = from_multiarray(bridge.client.latest[messages.SKIN_PROXIMITY], ('unit',))
    assert np.isfinite(prox[0]) and np.isfinite(prox[1]) and np.isnan(prox[2]), prox
    bridge.client.wait(lambda: bridge.diagnostics()[1]['skin_bridge: unit 11']
                       .startswith('dead: silent'), 5.0, 'unit 11 reported dead')


def test_a_unit_whose_values_freeze_is_reported_dead(bridge):
    for _ in range(40):
        count = bridge.client.counts[messages.SKIN_PROXIMITY]
        bridge.send(bridge.sample(3, accel=(1, 2, 3), prox=500))
        for unit in (7, 11):
            bridge.send(bridge.sample(unit, accel=(bridge.sequence[unit] % 7, 0, 256)))
        bridge.client.wait_for_message(messages.SKIN_PROXIMITY, 10.0, after=count)
    prox = from_multiarray(bridge.client.latest[messages.SKIN_PROXIMITY], ('unit',))
    assert np.isnan(prox[0]) and np.isfinite(prox[1])
    bridge.client.wait(lambda: bridge.diagnostics()[1]['skin_bridge: unit 3']
                       == 'dead: values frozen', 5.0, 'unit 3 reported frozen')


def test_a_second_sender_is_counted_and_dropped_while_the_skin_sends(bridge):
    """Another system's sim on the same port (or a stray device) cannot feed the frames."""
    before, _ = bridge.diagnostics()
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        bridge.frame()   # the skin has just sent: a stranger is not taken for it (the
        bridge.frame()   # first frames after a pause may show it as NaN rows)
        for _ in range(5):
            stranger.sendto(bridge.sample(3, prox=1000), ('127.0.0.1', bridge.port))
            _, prox = bridge.frame()    # the skin goes on sending: its values, not theirs
            assert prox[0] == 403.0, prox
        bridge.client.wait(lambda: bridge.diagnostics()[0]['foreign_sender']
                           - before['foreign_sender'] == 5, 5.0, 'five foreign datagrams')
    finally:
        stranger.close()
    after, _ = bridge.diagnostics()
    assert after['out_of_order'] == before['out_of_order']
    assert 'dropped: the skin sends from 127.0.0.1:' in bridge.bringup.nodes[
        'skin_bridge'].output()
    bridge.bringup.check_alive()


def raw_sample(unit, sequence, stamp_us, accel=(10, -20, 256), prox=400, temp=2512,
               version=datagram.VERSION):
    """Return a datagram with any field, good CRC: what a faulty unit could send."""
    body = datagram._BODY.pack(datagram.MAGIC, version, unit, sequence % 2**32, stamp_us,
                               *accel, prox, temp)
    return body + datagram._CRC.pack(datagram._crc(body))


def test_a_timestamp_beyond_2_to_the_63_is_dropped_as_a_jump_and_crashes_nothing(bridge):
    bridge.frame()
    before, _ = bridge.diagnostics()
    bridge.sequence[7] += 1
    bridge.send(raw_sample(7, bridge.sequence[7], 2**64 - 1))
    bridge.frame()
    bridge.client.wait(lambda: bridge.diagnostics()[0]['jump'] - before['jump'] >= 1, 5.0,
                       'the jump counted')
    bridge.goes_on_working()


def test_a_lone_jump_in_time_or_sequence_is_dropped_and_blinds_nobody(bridge):
    bridge.frame()
    before, _ = bridge.diagnostics()
    now_us = int(time.monotonic() * 1e6)
    bridge.sequence[11] += 1
    bridge.send(raw_sample(11, bridge.sequence[11], now_us + 3_600_000_000))   # an hour on
    bridge.send(raw_sample(7, bridge.sequence[7] + 1_000_000, now_us))         # far ahead
    for _ in range(5):
        _, prox = bridge.frame()
    assert prox.tolist() == [403.0, 407.0, 411.0]     # nobody judged silent
    after, _ = bridge.diagnostics()
    assert after['jump'] - before['jump'] == 2
    assert after['missing'] - before['missing'] < 10     # not 999,999
    assert after['out_of_order'] == before['out_of_order']


def test_a_lasting_jump_is_followed_with_a_log_line(bridge):
    bridge.frame()
    bridge.sequence[3] = 5_000_000          # unit 3 restarted with other counters
    # while its new counters are judged, unit 3's samples are dropped, and a frame that
    # lacks one ends at the next tick (unit 7's next sample): these ticks are sent, not
    # each waited on (a frame a tick waited on for 10 s, one run in four beside a busy loop)
    for _ in range(6):
        bridge.send_samples()
        bridge.client.spin_for(0.01)
    bridge.frame()
    _, prox = bridge.frame()
    assert prox[0] == 403.0
    assert 'unit 3 jumped from sequence' in bridge.bringup.nodes['skin_bridge'].output()


def test_values_outside_the_sensors_range_and_other_versions_are_counted(bridge):
    bridge.frame()
    before, _ = bridge.diagnostics()
    stamp = int(time.monotonic() * 1e6)
    bridge.send(raw_sample(7, bridge.sequence[7] + 1, stamp, accel=(2000, 0, 0)))
    bridge.send(raw_sample(7, bridge.sequence[7] + 1, stamp, prox=65535))
    bridge.send(raw_sample(7, bridge.sequence[7] + 1, stamp, version=3))   # 2 is a section's
    bridge.client.wait(lambda: bridge.diagnostics()[0]['out_of_range']
                       - before['out_of_range'] == 2, 5.0, 'two out of range')
    after, _ = bridge.diagnostics()
    assert after['version'] - before['version'] == 1 and after['magic'] == before['magic']


def test_a_section_datagram_and_version_1_on_one_port_make_one_frame_and_bad_ones_are_counted(
        bridge):
    # units 3 and 11 have sent version 1 so far: a section is followed once that has been
    # quiet for SECTION_TIMEOUT_S (before, their samples in it are another section's)
    bridge.client.spin_for(SECTION_TIMEOUT_S + 0.1)
    before, _ = bridge.diagnostics()
    count = bridge.client.counts[messages.SKIN_PROXIMITY]
    start = max(bridge.sequence[3], bridge.sequence[11])
    for k in range(1, 4):
        sequence = start + k
        # units 3 and 11 in section 5's datagram, 7 in its own, one after the other
        section = datagram.encode_section(
            5, sequence, int(time.monotonic() * 1e6), [3, 11],
            np.array([[10 + k, -20, 256], [11, -20, 256 - k]]), np.array([600 + k, 700]),
            np.array([2512, 2500]))
        bridge.send(section)
        bridge.send(bridge.sample(7, accel=(12 + k, -20, 256), prox=650))
    bridge.client.wait_for_message(messages.SKIN_PROXIMITY, 10.0, after=count)
    bridge.client.spin_for(0.1)
    prox = from_multiarray(bridge.client.latest[messages.SKIN_PROXIMITY], ('unit',))
    assert prox.tolist() == [603, 650, 700]           # rows 3, 7, 11
    # a section datagram with a bad CRC: its 2 units' samples dropped as checksum
    corrupt = bytearray(datagram.encode_section(5, 99, 0, [3, 11], np.zeros((2, 3)),
                                                np.array([30, 30]), np.array([2500, 2500])))
    corrupt[21] ^= 0x01
    bridge.send(bytes(corrupt))
    bridge.client.spin_for(0.2)
    bridge.client.wait(lambda: bridge.diagnostics()[0]['checksum'] - before['checksum'] == 2,
                       5.0, 'the two samples counted')
    after, _ = bridge.diagnostics()
    assert after['section_datagrams'] - before['section_datagrams'] == 4
    changed = {k: after[k] - before[k] for k in after if after[k] != before[k]}
    # (the first section's two samples may be a jump from what the tests above left of
    # units 3 and 11: a clock and a counter of their own)
    assert changed['accepted'] >= 7 and 'other_section' not in changed, str(changed)
    assert changed['received'] == 3 * 2 + 3 + 2, str(changed)     # in unit samples
    assert 'units [3, 11] now come in section 5 (were in version 1 datagrams' in \
        bridge.bringup.nodes['skin_bridge'].output()
    # and back to version 1, once section 5 has been quiet as long
    bridge.sequence[3] = bridge.sequence[11] = start + 3
    bridge.client.spin_for(SECTION_TIMEOUT_S + 0.1)
    bridge.goes_on_working()
