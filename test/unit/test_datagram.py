"""The skin datagram codec."""

import binascii
import struct

import numpy as np
import pytest

from skin_reflex.wire import datagram
from skin_reflex.wire.datagram import PacketError, SkinSample


def sample(**kw):
    base = {'unit_id': 11, 'sequence': 4_000_000_000, 'timestamp_us': 123_456_789_012,
            'accel_counts': (-512, 0, 511), 'proximity_ticks': 1023, 'temperature_counts': -1234}
    base.update(kw)
    return SkinSample(**base)


def test_every_field_survives_a_round_trip():
    data = datagram.encode(sample())
    assert len(data) == datagram.SIZE == 29
    assert datagram.decode(data) == sample()
    assert datagram.decode(data).temperature_c() == pytest.approx(-12.34)
    assert datagram.decode(data).accel_m_s2()[2] == pytest.approx(511 * 2 * 9.80665 / 512)


def test_bad_datagrams_say_what_is_wrong():
    data = datagram.encode(sample())
    with pytest.raises(PacketError, match='28 bytes, expected 29') as err:
        datagram.decode(data[:-1])
    assert err.value.kind == 'short'
    corrupt = bytearray(data)
    corrupt[10] ^= 0x40
    with pytest.raises(PacketError, match='checksum') as err:
        datagram.decode(bytes(corrupt))
    assert err.value.kind == 'checksum'


def test_accelerometer_saturates_at_two_g():
    assert datagram.accel_to_counts((0.0, 100.0, -100.0)) == (0, 511, -512)
    assert datagram.accel_to_counts((9.80665, 0.0, 0.0)) == (256, 0, 0)


def test_sequence_order_wraps():
    assert datagram.sequence_is_newer(1, 0)
    assert datagram.sequence_is_newer(0, 2**32 - 1)
    assert not datagram.sequence_is_newer(5, 5) and not datagram.sequence_is_newer(4, 5)


# --- version 2: the section datagram ---------------------------------------------------------

def reference_section(section, sequence, stamp_us, units, count=None, version=2):
    """doc/datagram.md's table, field by field: the section datagram's bytes."""
    body = struct.pack('<2sBBHIQH', b'HS', version, 0, section, sequence, stamp_us,
                       len(units) if count is None else count)
    for unit_id, (ax, ay, az), prox, temp in units:
        body += struct.pack('<HhhhHh', unit_id, ax, ay, az, prox, temp)
    return body + struct.pack('<H', binascii.crc_hqx(body, 0xFFFF))


UNITS = [(11, (-512, 0, 511), 1023, -1234), (65535, (1, -2, 3), 0, 12500),
         (7, (0, 0, 256), 30, 2500)]


def test_a_section_datagram_is_the_documented_bytes_and_decodes_field_by_field():
    data = reference_section(513, 4_000_000_000, 2**63 + 5, UNITS)
    assert len(data) == datagram.section_size(3) == 20 + 12 * 3 + 2
    assert datagram.encode_section(
        513, 4_000_000_000, 2**63 + 5, [u[0] for u in UNITS], np.array([u[1] for u in UNITS]),
        np.array([u[2] for u in UNITS]), np.array([u[3] for u in UNITS])) == data
    section = datagram.decode_section(data)
    assert (section.section, section.sequence, section.stamp_us) == (513, 4_000_000_000,
                                                                     2**63 + 5)
    assert section.units['unit'].tolist() == [11, 65535, 7]
    assert section.units['accel'].tolist() == [list(u[1]) for u in UNITS]
    assert section.units['proximity'].tolist() == [1023, 0, 30]
    assert section.units['temperature'].tolist() == [-1234, 12500, 2500]
    # the largest section fits one UDP datagram
    big = [(k, (0, 0, 0), 30, 0) for k in range(datagram.SECTION_MAX_UNITS)]
    assert len(datagram.decode_section(reference_section(0, 0, 0, big)).units) == 4000


def test_a_section_datagram_that_cannot_be_read_whole_says_why():
    data = reference_section(1, 2, 3, UNITS)
    corrupt = bytearray(data)
    corrupt[30] ^= 0x01
    for bad, kind in ((data[:21], 'short'), (data[:-1], 'short'), (data + b'\0', 'long'),
                      (bytes(corrupt), 'checksum'),
                      (reference_section(1, 2, 3, [], count=0), 'count'),
                      (reference_section(1, 2, 3, UNITS, count=4001), 'count'),
                      (b'XY' + reference_section(1, 2, 3, UNITS)[2:-2], None),
                      (reference_section(1, 2, 3, UNITS, version=2)[:2] + b'\x03'
                       + data[3:], 'checksum')):
        if kind is None:          # a foreign magic with a right CRC
            body = bad
            bad, kind = body + struct.pack('<H', binascii.crc_hqx(body, 0xFFFF)), 'magic'
        with pytest.raises(PacketError) as err:
            datagram.decode_section(bad)
        assert err.value.kind == kind, (kind, err.value)
