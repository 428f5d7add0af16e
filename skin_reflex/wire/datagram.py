"""
The skin datagrams: one UDP packet per unit sample (version 1), or per section (version 2).

Little-endian; doc/datagram.md has both tables. Version 1, 29 bytes, one unit::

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

Version 2, a section unit's (a TSU's) sample tick of every unit of its section, 22 + 12 N
bytes::

     0     2    char[2] magic b'HS'
     2     1    uint8   version (2)
     3     1    uint8   reserved (0)
     4     2    uint16  section id
     6     4    uint32  sequence number (per section, wraps): every unit's in the datagram
    10     8    uint64  timestamp, microseconds, the section's clock
    18     2    uint16  N, units in the datagram, 1..4000
    20 + 12k    unit k: id uint16, accelerometer int16 x 3, proximity uint16, temperature
                int16, each as in version 1
    20 + 12N 2  uint16  CRC-16/CCITT of bytes 0 .. 19 + 12 N
"""

import binascii
from dataclasses import dataclass
import struct

import numpy as np

MAGIC = b'HS'
VERSION = 1
SECTION_VERSION = 2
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


# --- version 2: the section datagram -------------------------------------------------------

SECTION_HEADER = np.dtype([('magic', 'S2'), ('version', 'u1'), ('reserved', 'u1'),
                           ('section', '<u2'), ('sequence', '<u4'), ('stamp_us', '<u8'),
                           ('count', '<u2')])
SECTION_UNIT = np.dtype([('unit', '<u2'), ('accel', '<i2', (3,)), ('proximity', '<u2'),
                         ('temperature', '<i2')])
assert SECTION_HEADER.itemsize == 20 and SECTION_UNIT.itemsize == 12
SECTION_MAX_UNITS = 4000


def section_size(count):
    """Return the bytes of a section datagram of count units."""
    return SECTION_HEADER.itemsize + count * SECTION_UNIT.itemsize + _CRC.size


class Section:
    """
    A decoded section datagram: its header, and its units as arrays (one entry a unit).

    ``units`` is a SECTION_UNIT array (fields unit, accel (N x 3), proximity,
    temperature), read in place from the datagram's buffer where it can be.
    """

    __slots__ = ('section', 'sequence', 'stamp_us', 'units')

    def __init__(self, section, sequence, stamp_us, units):
        self.section, self.sequence, self.stamp_us, self.units = \
            section, sequence, stamp_us, units


def encode_section(section, sequence, stamp_us, unit_ids, accel, proximity, temperature):
    """Return the bytes of a section datagram (accel N x 3 counts, the others N values)."""
    batch = SectionBatch([(section, unit_ids)])
    batch.encode(sequence, stamp_us, accel, proximity, temperature)
    return bytes(batch.buffer)


class SectionBatch:
    """
    The section datagrams of a skin, one after the other in one buffer (the sim's send path).

    ``sections``: (section id, unit ids) pairs, their units in the order of the samples
    ``encode`` takes. Row k of ``rows`` is section k's datagram, ``buffer[start:end]``;
    ``records`` is the whole buffer as a numpy array. ``encode`` writes a sample tick of
    every unit: numpy over each section, and one CRC a section.
    """

    def __init__(self, sections):
        sizes = [section_size(len(ids)) for _, ids in sections]
        for _, ids in sections:
            if not 1 <= len(ids) <= SECTION_MAX_UNITS:
                raise ValueError(f'a section holds 1 to {SECTION_MAX_UNITS} units, not '
                                 f'{len(ids)}')
        self.records = np.zeros(sum(sizes), np.uint8)
        self.buffer = memoryview(self.records)
        self.rows, self.parts, start = [], [], 0
        for (section, ids), size in zip(sections, sizes):
            raw = self.records[start:start + size]
            header = raw[:SECTION_HEADER.itemsize].view(SECTION_HEADER)
            units = raw[SECTION_HEADER.itemsize:-_CRC.size].view(SECTION_UNIT)
            header['magic'], header['version'] = MAGIC, SECTION_VERSION
            header['section'], header['count'] = section, len(ids)
            units['unit'] = ids
            self.parts.append((header, units, raw[-_CRC.size:].view('<u2'),
                               self.buffer[start:start + size - _CRC.size]))
            self.rows.append((start, start + size))
            start += size

    def encode(self, sequence, stamp_us, accel, proximity, temperature):
        """Write a sample tick: accel units x 3 counts, the others one value a unit."""
        first = 0
        for header, units, crc, body in self.parts:
            last = first + len(units)
            header['sequence'] = sequence % SEQUENCE_MODULUS
            header['stamp_us'] = stamp_us
            units['accel'] = accel[first:last]
            units['proximity'] = proximity[first:last]
            units['temperature'] = temperature[first:last]
            crc[0] = _crc(body)
            first = last


def decode_section(data):
    """
    Return the Section in a version 2 datagram, or raise PacketError saying what is wrong.

    What is judged of the whole datagram: its length against its N, N itself (``count``:
    0 or beyond SECTION_MAX_UNITS), the CRC, magic and version. What is judged per unit
    (a value beyond its sensor's range, an id twice) is the frame assembly's: one bad
    unit does not cost its section the others.
    """
    size = len(data)
    header_size = SECTION_HEADER.itemsize
    if size < header_size + _CRC.size:
        raise PacketError('short', f'section datagram of {size} bytes, shorter than its '
                                   f'header ({header_size + _CRC.size})')
    header = np.frombuffer(data, SECTION_HEADER, 1)[0]
    count = int(header['count'])
    if not 1 <= count <= SECTION_MAX_UNITS:
        raise PacketError('count', f'section datagram of {count} units, expected 1 to '
                                   f'{SECTION_MAX_UNITS}')
    if size != section_size(count):
        raise PacketError('short' if size < section_size(count) else 'long',
                          f'section datagram of {size} bytes, expected {section_size(count)} '
                          f'for its {count} units')
    view = memoryview(data)
    (crc,) = _CRC.unpack_from(view, size - _CRC.size)
    body_crc = _crc(view[:size - _CRC.size])
    if crc != body_crc:
        raise PacketError('checksum', f'checksum 0x{crc:04x} does not match the content '
                                      f'(0x{body_crc:04x})')
    if header['magic'] != MAGIC:
        raise PacketError('magic', f"not a skin datagram (magic {bytes(header['magic'])!r})")
    if header['version'] != SECTION_VERSION:
        raise PacketError('version', f"section datagram version {int(header['version'])}")
    units = np.frombuffer(data, SECTION_UNIT, count, header_size)
    return Section(int(header['section']), int(header['sequence']), int(header['stamp_us']),
                   units)


def in_range(accel, proximity, temperature):
    """Return which samples (arrays, one entry a unit) are within their sensors' range."""
    return (np.all((accel >= ACCEL_COUNT_MIN) & (accel <= ACCEL_COUNT_MAX), axis=-1)
            & (proximity <= PROXIMITY_MAX_TICKS)
            & (temperature >= TEMPERATURE_MIN_COUNTS) & (temperature <= TEMPERATURE_MAX_COUNTS))


def all_in_range(accel, proximity, temperature):
    """Return True when every sample (arrays, one entry a unit) is within its sensors' range."""
    return bool(accel.min() >= ACCEL_COUNT_MIN and accel.max() <= ACCEL_COUNT_MAX
                and proximity.max() <= PROXIMITY_MAX_TICKS
                and temperature.min() >= TEMPERATURE_MIN_COUNTS
                and temperature.max() <= TEMPERATURE_MAX_COUNTS)


def accel_to_counts(accel_m_s2):
    """Return the 10-bit counts of an acceleration in m/s^2, saturated at +-2 g."""
    return tuple(max(ACCEL_COUNT_MIN, min(ACCEL_COUNT_MAX, round(a / ACCEL_M_S2_PER_COUNT)))
                 for a in accel_m_s2)


def sequence_is_newer(sequence, last):
    """Return True when ``sequence`` comes after ``last`` on the wrapping counter."""
    return 0 < (sequence - last) % SEQUENCE_MODULUS < SEQUENCE_MODULUS // 2
