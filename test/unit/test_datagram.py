"""The skin datagram codec."""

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
