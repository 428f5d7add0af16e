"""
Fixed-layout messages as CDR bytes: the 1 kHz topics without Python message objects.

rclpy turns every message into Python objects and back, which costs several times what a
raw take and ``publish(bytes)`` of its CDR bytes do (doc/benchmarks.md). On a 1 kHz topic
whose layout never changes (the dims of a skin frame, the names of a joint state) every
byte but the numbers is the same in every message. A ``FixedLayout`` learns those bytes
once from rclpy's own serializer (``serialize_message`` of a template): ``encode`` writes
the numbers into them, ``decode`` checks them and reads the numbers with
``np.frombuffer``. A message whose constant bytes differ (another layout, other joint
names, another byte order) decodes to None: the caller reads it the ordinary way, with
its checks and log lines.

The serializer leaves CDR's alignment padding as it finds it in memory (garbage): the
padding bytes are found from the message definition (``_padding``), written as zeros
and never compared.
"""

import copy
import struct

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from rosidl_parser import definition

# a stamp no real message holds, to find where it sits in the bytes
_STAMP_SEC, _STAMP_NANOSEC = 0x5A3C1E0F, 0x1F2E3D4C


class FixedLayout:
    """
    A message of one type whose only variable parts are some numeric array fields.

    ``template`` is a message with the constant parts set (dims, names); ``fields`` maps
    an array field's name (``data``, ``position``) to its numpy dtype and length; with
    ``stamped`` the message's ``header.stamp`` is variable too.
    """

    def __init__(self, template, fields, stamped=False):
        self.msg_type = type(template)
        self.fields = {name: (np.dtype(dtype), int(size)) for name, (dtype, size) in
                       fields.items()}
        self.stamped = stamped
        marked = copy.deepcopy(template)
        for k, (name, (dtype, size)) in enumerate(self.fields.items()):
            setattr(marked, name, _marker(dtype, size, k).tolist())
        if stamped:
            marked.header.stamp.sec, marked.header.stamp.nanosec = _STAMP_SEC, _STAMP_NANOSEC
        padding, size = _padding(marked)
        self.bytes = _zeroed(serialize_message(marked), padding)
        if size != len(self.bytes):
            raise RuntimeError(f'{self.msg_type.__name__}: CDR layout not understood')
        self.offsets = {}
        variable = []
        for k, (name, (dtype, size)) in enumerate(self.fields.items()):
            self.offsets[name] = _find(self.bytes, _marker(dtype, size, k).tobytes(), name)
            variable.append((self.offsets[name], self.offsets[name] + dtype.itemsize * size))
        if stamped:
            self.stamp_offset = _find(self.bytes, np.array(
                [_STAMP_SEC, _STAMP_NANOSEC], dtype='<u4').tobytes(), 'header.stamp')
            variable.append((self.stamp_offset, self.stamp_offset + 8))
        # the constant stretches between the variable ones and the padding, compared on
        # decode
        variable += [(offset, offset + 1) for offset in padding]
        self.constant, start = [], 0
        for begin, end in sorted(variable):
            if begin > start:
                self.constant.append((start, begin))
            start = max(start, end)
        self.constant.append((start, len(self.bytes)))
        self.padding = padding
        self.buffer = bytearray(self.bytes)
        self.views = {name: np.frombuffer(self.buffer, dtype, size, self.offsets[name])
                      for name, (dtype, size) in self.fields.items()}
        self._check(template)

    def encode(self, stamp_ns=None, **arrays):
        """
        Return the CDR bytes of the message with these arrays (and stamp, nanoseconds).

        The numbers are written into one buffer of the layout's: one thread per layout.
        """
        for name, values in arrays.items():
            self.views[name][:] = values    # numpy checks the length and converts
        if self.stamped:
            struct.pack_into('<iI', self.buffer, self.stamp_offset,
                             *divmod(int(stamp_ns), 1_000_000_000))
        return bytes(self.buffer)

    def decode(self, raw):
        """Return {field: array (read-only)} of CDR bytes in this layout, else None."""
        if len(raw) != len(self.bytes):
            return None
        for begin, end in self.constant:
            if raw[begin:end] != self.bytes[begin:end]:
                return None
        return {name: np.frombuffer(raw, dtype, size, self.offsets[name])
                for name, (dtype, size) in self.fields.items()}

    def decode_stamp_ns(self, raw):
        """Return the header stamp (nanoseconds) of CDR bytes that decode() accepted."""
        sec, nanosec = np.frombuffer(raw, '<u4', 2, self.stamp_offset).tolist()
        return sec * 1_000_000_000 + nanosec

    def _check(self, template):
        """Encode a sample and compare with rclpy's serializer: the layout must be exact."""
        sample = copy.deepcopy(template)
        arrays = {}
        for k, (name, (dtype, size)) in enumerate(self.fields.items()):
            arrays[name] = (np.arange(size) * 0.5 + k).astype(dtype)
            setattr(sample, name, arrays[name].tolist())
        if self.stamped:
            sample.header.stamp.sec, sample.header.stamp.nanosec = 12, 345
        ours = self.encode(stamp_ns=12_000_000_345 if self.stamped else None, **arrays)
        if ours != _zeroed(serialize_message(sample), self.padding):
            raise RuntimeError(f'{self.msg_type.__name__}: CDR layout not understood')
        back = deserialize_message(ours, self.msg_type)
        for name in self.fields:
            if not np.array_equal(np.asarray(getattr(back, name)), arrays[name]):
                raise RuntimeError(f'{self.msg_type.__name__}.{name}: CDR layout not understood')


# CDR sizes (and alignments) of the basic types
_SIZES = {'boolean': 1, 'octet': 1, 'char': 1, 'int8': 1, 'uint8': 1, 'int16': 2,
          'uint16': 2, 'wchar': 2, 'int32': 4, 'uint32': 4, 'float': 4, 'int64': 8,
          'uint64': 8, 'double': 8}


def _padding(msg):
    """
    Return (offsets of the padding bytes, total size) of a message's CDR serialization.

    Plain CDR, as ROS 2 serializes: after the 4-byte encapsulation header, every basic
    value aligned to its size, strings and sequences led by a 4-byte length.
    """
    padding, position = [], [0]

    def align(size):
        while position[0] % size:
            padding.append(position[0] + 4)
            position[0] += 1

    def value(kind, v):
        if isinstance(kind, definition.BasicType):
            size = _SIZES[kind.typename]
            align(size)
            position[0] += size
        elif isinstance(kind, definition.AbstractString):
            align(4)
            position[0] += 4 + len(v.encode('utf-8')) + 1
        elif isinstance(kind, definition.AbstractSequence):
            align(4)
            position[0] += 4
            for element in v:
                value(kind.value_type, element)
        elif isinstance(kind, definition.Array):
            for element in v:
                value(kind.value_type, element)
        elif isinstance(kind, definition.NamespacedType):
            structure(v)
        else:
            raise RuntimeError(f'no fixed CDR layout for {kind}')

    def structure(m):
        for name, kind in zip(m.get_fields_and_field_types(), type(m).SLOT_TYPES):
            value(kind, getattr(m, name))

    structure(msg)
    return padding, position[0] + 4


def _zeroed(data, padding):
    out = bytearray(data)
    for offset in padding:
        out[offset] = 0
    return bytes(out)


def _marker(dtype, size, k):
    """Return values no real message holds, distinct per element and per field k."""
    steps = np.arange(size) + 1 + 10000 * (k + 1)
    if dtype.kind == 'f':
        return (steps * np.finfo(dtype).tiny * 3).astype(dtype)   # just above subnormal
    return (steps % np.iinfo(dtype).max).astype(dtype)


def _find(data, pattern, name):
    offset = data.find(pattern)
    if offset < 0 or (pattern and data.find(pattern, offset + 1) >= 0):
        raise RuntimeError(f'cannot place field {name} in its CDR bytes')
    return offset
