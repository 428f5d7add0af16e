"""
The skin bridge's procedure (core/frame_assembly.py), without ROS: datagrams into frames.

The same rules the skin_bridge node is tested for over UDP and DDS (test/node), here with
the clock in the test's hand.
"""

import types

import numpy as np
from skin_reflex.core.frame_assembly import DISCOVERY_ROUNDS, FrameAssembler
from skin_reflex.wire import datagram

UNITS = [3, 7, 11]
SETTINGS = types.SimpleNamespace(discovery_s=0.2, silence_timeout_s=0.05, freeze_samples=500,
                                 temperature_decimation=100)


class Quiet:
    def __init__(self):
        self.lines = []

    def warn(self, text):
        self.lines.append(text)

    info = warn


def assembler(su_ids=UNITS):
    frames, units = [], []
    frames_of = FrameAssembler(SETTINGS, Quiet(), units.append,
                               lambda a, p, t: frames.append((a, p, t)))
    if su_ids:
        frames_of.set_units(su_ids)
    return frames_of, frames, units


def send(assembly, unit, sequence, now, prox=30, accel=(0, 0, 256), stamp_us=None):
    data = datagram.encode_fields(unit, sequence, int(now * 1e6) if stamp_us is None
                                  else stamp_us, *accel, prox, 2500)
    fields = assembly.decode(data)
    if fields is not None:
        assembly.take(fields, now)
    return fields


def test_a_frame_goes_out_once_every_unit_has_sent_its_sample():
    assembly, frames, units = assembler()
    assert units == [UNITS]
    for k, unit in enumerate(UNITS):
        send(assembly, unit, 1, 1.0, prox=400 if unit == 7 else 30)
        assert len(frames) == (1 if k == 2 else 0)
    accel, prox, temp = frames[0]
    np.testing.assert_allclose(prox, [30, 400, 30])
    np.testing.assert_allclose(accel[:, 2], 256 * datagram.ACCEL_M_S2_PER_COUNT, rtol=1e-6)
    assert temp is None and assembly.counters['accepted'] == 3


def test_bad_late_and_unknown_datagrams_are_each_counted_once():
    assembly, frames, _ = assembler()
    for unit in UNITS:
        send(assembly, unit, 5, 1.0)
    assert assembly.decode(b'HS\x01garbage') is None               # short
    send(assembly, 99, 6, 1.001)                                    # unknown unit
    send(assembly, 3, 4, 1.001)                                     # late
    send(assembly, 7, 8, 1.001)                                     # 2 samples lost
    c = assembly.counters
    assert (c['short'], c['unknown_unit'], c['out_of_order'], c['missing']) == (1, 1, 1, 2)
    assert c['received'] == 7


def test_a_lone_jump_is_dropped_and_a_lasting_one_followed():
    assembly, frames, _ = assembler()
    for unit in UNITS:
        send(assembly, unit, 1, 1.0)
    send(assembly, 3, 100000, 1.001)                    # a corrupt counter, once
    assert assembly.counters['jump'] == 1
    for k in range(3):                                  # a restarted unit: it lasts
        send(assembly, 3, 500000 + k, 1.002 + k * 0.001)
    assert assembly.counters['jump'] == 3
    assert any('jumped' in line for line in assembly.logger.lines)


def test_a_silent_unit_is_dead_and_its_row_nan():
    assembly, frames, _ = assembler()
    for k in range(1, 100):
        for unit in UNITS[:2]:                          # unit 11 never speaks again
            send(assembly, unit, k, 1.0 + k * 0.001)
    _, prox, _ = frames[-1]
    assert np.isnan(prox[2]) and not np.isnan(prox[:2]).any()
    health = {unit: dead for unit, dead, _ in assembly.unit_health(1.1)}
    assert health == {3: False, 7: False, 11: True}


def test_units_are_discovered_from_the_first_datagrams():
    assembly, frames, units = assembler(su_ids=None)
    for k, unit in enumerate([11, 3, 7, 3]):
        send(assembly, unit, k + 1, 1.0 + 0.1 * k)
    assert units == []          # 0.3 s, but only one round of the three units
    rounds = DISCOVERY_ROUNDS * 3
    for k in range(rounds):
        send(assembly, UNITS[k % 3], 10 + k, 1.3 + 0.001 * k)
    assert units == [[3, 7, 11]]
    # every datagram counted once: as discovery until the list was fixed, then taken
    assert assembly.counters['discovery'] + assembly.counters['accepted'] == 4 + rounds


def test_a_backlog_read_late_is_discovered_whole_not_from_its_first_datagrams():
    # a busy machine: the bridge reads two datagrams, then nothing for longer than
    # discovery_s, then the backlog of every unit
    assembly, frames, units = assembler(su_ids=None)
    all_units = list(range(1, 16))
    send(assembly, 1, 1, 1.0)
    send(assembly, 2, 1, 1.0)
    for k in range(10 * len(all_units)):
        send(assembly, all_units[k % 15], 2 + k // 15, 1.5)
    assert units == [all_units]


# --- version 2: section datagrams -----------------------------------------------------------

def section(number, sequence, now, units, prox=None, accel=None, temp=None, stamp_us=None):
    """Return a section datagram of units (ids), every unit's sample as given or at rest."""
    n = len(units)
    return datagram.encode_section(
        number, sequence, int(now * 1e6) if stamp_us is None else stamp_us, units,
        np.tile([0, 0, 256], (n, 1)) if accel is None else np.asarray(accel),
        np.full(n, 30) if prox is None else np.asarray(prox),
        np.full(n, 2500) if temp is None else np.asarray(temp))


def test_a_section_datagram_is_a_frame_of_its_units_counted_as_unit_samples():
    assembly, frames, _ = assembler()
    for k in range(1, 4):
        assert assembly.take_datagrams([section(0, k, 1.0 + k * 1e-3, [11, 3, 7],
                                                prox=[30, 30, 400])], 1.0 + k * 1e-3) == 1
    assert len(frames) == 3
    np.testing.assert_allclose(frames[-1][1], [30, 400, 30])      # rows in unit order
    c = assembly.counters
    assert (c['received'], c['accepted'], c['section_datagrams'], c['missing']) == (9, 9, 3, 0)


def test_both_versions_on_one_port_make_one_frame():
    assembly, frames, _ = assembler()
    for k in range(1, 4):
        now = 1.0 + k * 1e-3
        v1 = datagram.encode_fields(11, k, int(now * 1e6), 0, 0, 256, 500, 2500)
        assembly.take_datagrams([section(4, k, now, [3, 7]), v1], now)
    assert len(frames) == 3 and frames[-1][1].tolist() == [30, 30, 500]
    assert assembly.counters['accepted'] == 9 and assembly.counters['received'] == 9


def test_what_is_wrong_with_one_unit_costs_that_units_sample_alone():
    assembly, frames, _ = assembler()
    assembly.take_datagrams([section(0, 1, 1.0, [3, 7, 11])], 1.0)
    c = assembly.counters
    # 7 beyond its proximity range, 99 unknown: 3 and 11 still taken
    assembly.take_datagrams([section(0, 2, 1.001, [3, 7, 11, 99], prox=[30, 2000, 30, 30])],
                            1.001)
    assert (c['out_of_range'], c['unknown_unit'], c['accepted']) == (1, 1, 5)
    # 3 twice: neither sample is trusted
    assembly.take_datagrams([section(0, 3, 1.002, [3, 7, 3, 11])], 1.002)
    assert c['duplicate_unit'] == 2 and c['accepted'] == 7
    assembly.take_datagrams([section(0, 4, 1.003, [3, 7, 11])], 1.003)
    # (7's sample of datagram 2, beyond its range, and 3's of datagram 3, twice, as in
    # version 1: a dropped sample is one the unit's sequence then misses)
    assert c['missing'] == 2
    assert c['received'] == 3 + 4 + 4 + 3 == c['accepted'] + c['out_of_range'] + \
        c['unknown_unit'] + c['duplicate_unit']
    # a datagram that cannot be read whole: its 3 units' samples lost, counted as such
    bad = bytearray(section(0, 5, 1.004, [3, 7, 11]))
    bad[25] ^= 0x10
    assert assembly.take_datagrams([bytes(bad)], 1.004) == 0
    assert c['checksum'] == 3 and c['received'] == 17


def test_a_unit_of_another_section_is_dropped_while_its_own_sends_and_followed_after():
    assembly, frames, quiet = assembler()
    logger = assembly.logger
    assembly.take_datagrams([section(0, 1, 1.0, [3, 7]), section(1, 1, 1.0, [11])], 1.0)
    assembly.take_datagrams([section(0, 2, 1.001, [3, 7]), section(1, 2, 1.001, [11, 7])],
                            1.001)
    assert assembly.counters['other_section'] == 1 and not logger.lines
    # section 0 loses unit 7 for good (its TSU rewired): section 1's is followed once it was
    # quiet in section 0 for SECTION_TIMEOUT_S
    for k in range(3, 700):
        now = 1.0 + k * 1e-3
        assembly.take_datagrams([section(0, k, now, [3], prox=[30 + k % 2]),
                                 section(1, k, now, [11, 7], prox=[30 + k % 2, 600 + k % 2])],
                                now)
    assert any('units [7] now come in section 1 (were in section 0' in line
               for line in logger.lines)
    # one tick, its new section's datagram whole in the frame
    assert frames[-1][1].tolist() == [31, 601, 31]


def test_a_silent_section_makes_its_units_rows_nan():
    assembly, frames, _ = assembler()
    for k in range(1, 200):
        now = 1.0 + k * 1e-3
        datagrams = [section(0, k, now, [3, 11])]
        if k < 50:
            datagrams.append(section(1, k, now, [7]))
        assembly.take_datagrams(datagrams, now)
    _, prox, _ = frames[-1]
    assert np.isnan(prox[1]) and not np.isnan(prox[[0, 2]]).any()
    health = {unit: dead for unit, dead, _ in assembly.unit_health(1.2)}
    assert health == {3: False, 7: True, 11: False}


def test_units_are_discovered_from_section_datagrams_too():
    assembly, frames, units = assembler(su_ids=None)
    for k in range(1, 20):
        now = 1.0 + 0.02 * k
        assembly.take_datagrams([section(0, k, now, [11, 3]), section(1, k, now, [7])], now)
    assert units == [[3, 7, 11]] and frames
    assert assembly.counters['discovery'] + assembly.counters['accepted'] == 3 * 19


def ticks_of(frames):
    """Return the tick each frame's units' samples came from (proximity = tick), or raise."""
    ticks = []
    for _, prox, _ in frames:
        assert len(set(prox.tolist())) == 1, f'a frame of several ticks: {prox.tolist()}'
        ticks.append(int(prox[0]))
    return ticks


def sections_at(k, lost=(), bad_first=False):
    """Tick k of a skin of two sections (units 3 and 7, then 11), proximity = k."""
    first = [k, k] if not bad_first else [datagram.PROXIMITY_MAX_TICKS + 1, k]
    return [data for number, data in ((0, section(0, k, 1.0 + k * 1e-3, [3, 7], prox=first)),
                                      (1, section(1, k, 1.0 + k * 1e-3, [11], prox=[k])))
            if number not in lost]


def test_a_frame_is_one_tick_of_every_section_after_discovery_a_loss_and_a_bad_unit():
    # discovery ends within a section's datagram (its first sample, after discovery_s):
    # the rest of it had begun a frame, and each frame since held the tick before's
    assembly, frames, units = assembler(su_ids=None)
    for k in range(1, 400):
        # tick 300 loses section 0's datagram, tick 350 has unit 3 out of range
        assembly.take_datagrams(sections_at(k, lost=(0,) if k == 300 else (),
                                            bad_first=k == 350), 1.0 + k * 1e-3)
    assert units == [[3, 7, 11]]
    # every frame holds one tick whole, tick after tick, from the tick that ended
    # discovery on, but for the two that lack a unit's sample (a lost datagram, a bad
    # value): its row holds its sample of the tick before
    whole = [f for f in frames if not {300, 350} & set(f[1].tolist())]
    ticks = ticks_of(whole)
    assert ticks == [k for k in range(ticks[0], 400) if k not in (300, 350)]
    assert ticks[0] < 250
    for tick, rows in ((300, [299, 299, 300]), (350, [349, 350, 350])):
        assert [f[1].tolist() for f in frames if tick in f[1].tolist()] == [rows], tick
    assert assembly.counters['out_of_range'] == 1


def test_version_1_frames_are_one_tick_each_from_the_end_of_discovery():
    # discovery ends on a read's first datagram: left out of the frame, it had made each
    # frame since hold unit 3's new sample and the others' of the tick before
    assembly, frames, units = assembler(su_ids=None)
    for k in range(1, 400):
        now = 1.0 + k * 1e-3
        assembly.take_datagrams([datagram.encode_fields(u, k, int(now * 1e6), 0, 0, 256, k,
                                                        2500) for u in (3, 7, 11)], now)
    assert units == [[3, 7, 11]]
    ticks = ticks_of(frames)
    assert ticks == list(range(ticks[0], 400)) and ticks[0] < 250
    assert assembly.counters['discovery'] + assembly.counters['accepted'] == 3 * 399
