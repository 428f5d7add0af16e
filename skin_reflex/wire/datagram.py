"""
The skin datagram: one UDP packet per sensor unit sample, as HEX-O-SKIN sends them.

Little-endian, 29 bytes (the README has the table)::

    offset size type    field
     0     2    char[2] magic b'HS'
     2     1    uint8   version (1)
     3     2    uint16  unit id
     5     4    uint32  sequence number (per unit, wraps)
     9     8    uint64  timestamp, microseconds
    17     6    int16x3 accelerometer x, y, z, raw counts (10 bit, +-2 g: 3.91 mg each)
    23     2    uint16  proximity, raw ticks
    25     2    int16   temperature, 1/100 deg C
    27     2    uint16  CRC-16/CCITT (binascii.crc_hqx, start 0xFFFF) of bytes 0-26
"""

import binascii
from dataclasses import dataclass
import struct

import numpy as np

MAGIC = b'HS'
VERSION = 1
_BODY = struct.Struct('<2sBHIQhhhHh')
_CRC = struct.Struct('<H')
SIZE = _BODY.size + _CRC.size
# the same layout as a numpy record, for many datagrams in one buffer (the sim's batches)
DATAGRAM = np.dtype([('magic', 'S2'), ('version', 'u1'), ('unit', '<u2'), ('sequence', '<u4'),
                     ('stamp_us', '<u8'), ('accel', '<i2', (3,)), ('proximity', '<u2'),
                     ('temperature', '<i2'), ('crc', '<u2')])
assert DATAGRAM.itemsize == SIZE

STANDARD_GRAVITY = 9.80665
ACCEL_RANGE_G = 2.0
ACCEL_BITS = 10
ACCEL_COUNT_MIN = -(1 << (ACCEL_BITS - 1))
ACCEL_COUNT_MAX = (1 << (ACCEL_BITS - 1)) - 1
ACCEL_M_S2_PER_COUNT = ACCEL_RANGE_G * STANDARD_GRAVITY / (1 << (ACCEL_BITS - 1))
TEMPERATURE_C_PER_COUNT = 0.01
# what the sensors can report: the proximity ADC's 10 bit, the unit's -40..125 C
PROXIMITY_MAX_TICKS = 1023
TEMPERATURE_MIN_COUNTS = -4000
TEMPERATURE_MAX_COUNTS = 12500
SEQUENCE_MODULUS = 1 << 32


class PacketError(ValueError):
    """A datagram that cannot be decoded; ``kind`` says why (short, checksum, version...)."""

    def __init__(self, kind, message):
        super().__init__(message)
        self.kind = kind


@dataclass(frozen=True)
class SkinSample:
    """One decoded sample of one sensor unit, in raw units."""

    unit_id: int
    sequence: int
    timestamp_us: int
    accel_counts: tuple
    proximity_ticks: int
    temperature_counts: int

    def accel_m_s2(self):
        """Return the accelerometer reading in m/s^2 (unit frame)."""
        return tuple(c * ACCEL_M_S2_PER_COUNT for c in self.accel_counts)

    def temperature_c(self):
        """Return the temperature in deg C."""
        return self.temperature_counts * TEMPERATURE_C_PER_COUNT


def _crc(data):
    return binascii.crc_hqx(data, 0xFFFF)


def encode(sample):
    """Return the datagram bytes of a sample."""
    return encode_fields(sample.unit_id, sample.sequence, sample.timestamp_us,
                         *sample.accel_counts, sample.proximity_ticks, sample.temperature_counts)


def encode_fields(unit_id, sequence, timestamp_us, ax, ay, az, proximity_ticks,
                  temperature_counts):
    """Return the datagram bytes of a sample given field by field (the sim's fast path)."""
    body = _BODY.pack(MAGIC, VERSION, unit_id, sequence % SEQUENCE_MODULUS, timestamp_us,
                      ax, ay, az, proximity_ticks, temperature_counts)
    return body + _CRC.pack(_crc(body))


class DatagramBatch:
    """
    One sample of every unit, datagram after datagram, in one buffer (the sim's send path).

    The bytes of each row are what ``encode_fields`` gives for that unit; ``records`` is
    the buffer as a DATAGRAM array, ``rows`` the datagrams' (start, end) offsets in it.
    """

    def __init__(self, unit_ids):
        self.records = np.zeros(len(unit_ids), DATAGRAM)
        self.records['magic'] = MAGIC
        self.records['version'] = VERSION
        self.records['unit'] = unit_ids
        self.buffer = memoryview(self.records.view(np.uint8))
        self.rows = [(k * SIZE, (k + 1) * SIZE) for k in range(len(unit_ids))]

    def encode(self, sequence, timestamp_us, accel, proximity, temperature):
        """Write a sample of each unit: accel units x 3 counts, the others one value each."""
        records = self.records
        records['sequence'] = sequence % SEQUENCE_MODULUS
        records['stamp_us'] = timestamp_us
        records['accel'] = accel
        records['proximity'] = proximity
        records['temperature'] = temperature
        buffer = self.buffer
        records['crc'] = [_crc(buffer[start:end - _CRC.size]) for start, end in self.rows]


def decode(data):
    """Return the SkinSample in a datagram, or raise PacketError saying what is wrong."""
    unit_id, seq, stamp, ax, ay, az, prox, temp = decode_fields(data)
    return SkinSample(unit_id, seq, stamp, (ax, ay, az), prox, temp)


def decode_fields(data):
    """
    Return a datagram's fields as a tuple, or raise PacketError (the bridge's fast path).

    (unit id, sequence, timestamp_us, ax, ay, az, proximity ticks, temperature counts).
    """
    if len(data) != SIZE:
        raise PacketError('short' if len(data) < SIZE else 'long',
                          f'datagram of {len(data)} bytes, expected {SIZE}')
    body = data[:_BODY.size]
    (crc,) = _CRC.unpack_from(data, _BODY.size)
    if crc != _crc(body):
        raise PacketError('checksum', f'checksum 0x{crc:04x} does not match the '
                                      f'content (0x{_crc(body):04x})')
    fields = _BODY.unpack(body)
    if fields[0] != MAGIC:
        raise PacketError('magic', f'not a skin datagram (magic {fields[0]!r})')
    if fields[1] != VERSION:
        raise PacketError('version', f'skin datagram version {fields[1]}, this bridge reads '
                                     f'version {VERSION}')
    ax, ay, az, prox, temp = fields[5:]
    if not (ACCEL_COUNT_MIN <= ax <= ACCEL_COUNT_MAX and ACCEL_COUNT_MIN <= ay
            <= ACCEL_COUNT_MAX and ACCEL_COUNT_MIN <= az <= ACCEL_COUNT_MAX
            and prox <= PROXIMITY_MAX_TICKS
            and TEMPERATURE_MIN_COUNTS <= temp <= TEMPERATURE_MAX_COUNTS):
        raise PacketError('out_of_range', f"values outside the sensors' range: accel "
                                          f'{(ax, ay, az)} (10 bit), proximity {prox} (at most '
                                          f'{PROXIMITY_MAX_TICKS}), temperature {temp / 100} C')
    return fields[2:]


def accel_to_counts(accel_m_s2):
    """Return the 10-bit counts of an acceleration in m/s^2, saturated at +-2 g."""
    return tuple(max(ACCEL_COUNT_MIN, min(ACCEL_COUNT_MAX, round(a / ACCEL_M_S2_PER_COUNT)))
                 for a in accel_m_s2)


def sequence_is_newer(sequence, last):
    """Return True when ``sequence`` comes after ``last`` on the wrapping counter."""
    return 0 < (sequence - last) % SEQUENCE_MODULUS < SEQUENCE_MODULUS // 2
