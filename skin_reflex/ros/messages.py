"""
numpy <-> std_msgs MultiArray, JointState by name, and the QoS profiles the nodes share.

The 1 kHz streams are read from their CDR bytes (``SkinFrameReader``,
``JointStateReader``): in place when the layout is the usual one (``skin_reflex.ros.cdr``),
else deserialized and checked as any message.

Every topic of the system and its type is named here once.
"""

import array
import collections
import time

import numpy as np
from rclpy.clock import JumpThreshold
from rclpy.duration import Duration
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from skin_reflex.ros.cdr import FixedLayout
from std_msgs.msg import Float32MultiArray, MultiArrayDimension, UInt16MultiArray

# topics, relative: a node started in a namespace (``__ns:=/robot1``) uses /robot1/...;
# /clock and /diagnostics stay absolute, as rclpy's time source and the aggregators want
COMMANDS = 'velocity_controller/commands'
JOINT_STATES = 'joint_states'
SKIN_ACCEL = 'skin/accel'
SKIN_PROXIMITY = 'skin/proximity'
SKIN_TEMPERATURE = 'skin/temperature'
SKIN_UNITS = 'skin/units'
ACTIVE_TILE = 'sensory_motor_map/active_tile'
ACTIVE_TILE_INFO = 'sensory_motor_map/active_tile_info'
ACTIVE_TILE_JACOBIAN = 'sensory_motor_map/active_tile_jacobian'
NEW_TILE = 'sensory_motor_map/new_tile'
TILE_RESULT = 'sensory_motor_map/tile_result'
MARKERS = 'skin_reflex/markers'
# the explorer's ~/progress, as the graph names it
EXPLORER_PROGRESS = 'pose_explorer/progress'
CLOCK = '/clock'
DIAGNOSTICS = '/diagnostics'


def _keep_last(depth, durability=DurabilityPolicy.VOLATILE,
               reliability=ReliabilityPolicy.RELIABLE):
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=reliability, durability=durability)


# kept for a late joiner: maps, layouts, the unit list
LATCHED = _keep_last(1, DurabilityPolicy.TRANSIENT_LOCAL)
# the unit lists of the skin's branches, one latched message from each bridge: a reader
# keeps them all until it has taken them
UNIT_LISTS = _keep_last(64, DurabilityPolicy.TRANSIENT_LOCAL)
# a stream: commands, joint states, skin frames
RELIABLE = _keep_last(10)
# only the newest message matters (pacing, touch detection): the reader drops the rest
LATEST = _keep_last(1)
# every message of a few seconds matters (recording at 1 kHz)
RECORDING = _keep_last(5000)
# every command of a tenth of a second matters (the sim's check of each): a loop late
# by more takes the newest, and a flood of commands costs it no more than that
COMMAND_QUEUE = _keep_last(100)
# a 1 kHz stream read for its newest messages (the map server's joint states, the
# mixer's skin frames): best effort, as sensor data are read (rclpy's
# qos_profile_sensor_data). It takes a reliable publisher's messages as well, and the
# publisher then keeps no acknowledgements for this reader: the sim's and the bridge's
# DDS event threads had woken over a thousand times a second for them
SENSOR = _keep_last(10, reliability=ReliabilityPolicy.BEST_EFFORT)
SENSOR_LATEST = _keep_last(1, reliability=ReliabilityPolicy.BEST_EFFORT)


def to_multiarray(values, labels, msg_type=Float32MultiArray):
    """Return a MultiArray message of a numpy array, one labelled dim per axis."""
    values = np.ascontiguousarray(values)
    if values.ndim != len(labels):
        raise ValueError(f'{values.ndim}-d array for dims {labels}')
    msg = msg_type()
    stride = int(values.size)
    for label, size in zip(labels, values.shape):
        msg.layout.dim.append(MultiArrayDimension(label=label, size=int(size), stride=stride))
        stride = stride // max(int(size), 1)
    if msg_type is Float32MultiArray:
        msg.data = array.array('f', values.astype(np.float32).tobytes())
    elif msg_type is UInt16MultiArray:
        msg.data = array.array('H', values.astype(np.uint16).tobytes())
    else:
        msg.data = values.ravel().tolist()
    return msg


def from_multiarray(msg, labels):
    """Return the numpy array of a MultiArray message, checking its dims and length."""
    dims = msg.layout.dim
    if [d.label for d in dims] != list(labels):
        raise ValueError(f'dims {[d.label for d in dims]}, expected {list(labels)}')
    shape = tuple(int(d.size) for d in dims)
    data = np.asarray(msg.data)
    expected = int(np.prod(shape)) if shape else 0
    if data.size != expected:
        raise ValueError(f'{data.size} values for dims {dict(zip(labels, shape))}')
    return data.reshape(shape)


def skin_frame_layout(n_units, labels):
    """Return the FixedLayout of the bridge's skin frames of n units (dims ``labels``)."""
    shape = (n_units, 3)[:len(labels)]
    return FixedLayout(to_multiarray(np.zeros(shape), labels),
                       {'data': ('<f4', int(np.prod(shape)))})


# the unit dimension of the skin's messages (a branch of several: see skin_branches)
UNIT_LABEL = 'unit'


class SkinFrameReader:
    """Skin frames of n units from CDR bytes (or messages) as arrays; ValueError if unfit."""

    def __init__(self, n_units, unit_label=UNIT_LABEL):
        self.n = n_units
        self.unit_label = unit_label
        self.layouts = {labels: skin_frame_layout(n_units, self.dims(labels))
                        for labels in (('unit',), ('unit', 'axis'))}

    def dims(self, labels):
        """Return the frame's dim labels: ``labels`` with this reader's unit label."""
        return (self.unit_label,) + tuple(labels[1:])

    def decode(self, raw, labels):
        """Return the array of CDR bytes in the bridge's layout, read in place, or None."""
        fields = self.layouts[labels].decode(raw)
        return None if fields is None else fields['data'].reshape((self.n, 3)[:len(labels)])

    def read(self, msg, labels):
        """Return the frame's array (units, or units x 3); raise ValueError saying why not."""
        if isinstance(msg, bytes):
            values = self.decode(msg, labels)
            if values is not None:
                return values
            msg = deserialize(msg, Float32MultiArray)
        values = from_multiarray(msg, self.dims(labels))
        if values.shape[0] != self.n:
            raise ValueError(f'{values.shape[0]} units, {self.n} units known')
        if values.shape[1:] not in ((), (3,)):
            raise ValueError(f'shape {values.shape}, 3 axes per unit expected')
        return values


# a joint state as the nodes use it: stamp (s), names, positions (an array)
State = collections.namedtuple('State', 'stamp_s name position')


class JointStateReader:
    """
    Joint states from CDR bytes, in place while their layout stays the same.

    The layout (names, frame id, array lengths) is the one of the last message that had
    to be deserialized, learned at most once a second.
    """

    def __init__(self):
        self.layout = None
        self.names = None
        self.learned_s = -np.inf

    def read(self, raw):
        """Return the State of a JointState's CDR bytes; ValueError if they are not one."""
        if self.layout is not None:
            fields = self.layout.decode(raw)
            if fields is not None:
                return State(self.layout.decode_stamp_ns(raw) * 1e-9, self.names,
                             fields['position'])
        msg = deserialize(raw, JointState)
        if len(msg.name) == len(msg.position) and time.monotonic() - self.learned_s >= 1.0:
            self.learned_s = time.monotonic()
            template = JointState(name=list(msg.name))
            template.header.frame_id = msg.header.frame_id
            try:
                self.layout = FixedLayout(template, {
                    field: ('<f8', len(getattr(msg, field)))
                    for field in ('position', 'velocity', 'effort')}, stamped=True)
                self.names = list(msg.name)
            except RuntimeError:
                # a layout the serializer pads past its end (no velocities or efforts,
                # as many drivers send): every message is deserialized
                self.layout = None
        return State(stamp_to_s(msg.header.stamp), list(msg.name),
                     np.asarray(msg.position, dtype=float))


def deserialize(raw, msg_type):
    """Return the message of CDR bytes; ValueError if they are not one of msg_type."""
    try:
        return deserialize_message(raw, msg_type)
    except Exception as err:  # noqa: B902  rclpy raises plain exceptions for bad CDR
        raise ValueError(f'{len(raw)} bytes that are no {msg_type.__name__}: {err}') from None


def positions_by_name(joint_state):
    """Return {name: position} of a JointState, or raise ValueError if it is malformed."""
    if len(joint_state.name) != len(joint_state.position):
        raise ValueError(f'JointState with {len(joint_state.name)} names and '
                         f'{len(joint_state.position)} positions')
    positions = dict(zip(joint_state.name, joint_state.position))
    if len(positions) != len(joint_state.name):
        twice = sorted({n for n in joint_state.name if list(joint_state.name).count(n) > 1})
        raise ValueError(f'JointState names {twice} more than once: which position is it?')
    if not all(np.isfinite(list(positions.values()))):
        raise ValueError('JointState positions contain NaN or infinity')
    return positions


def clock_s(node):
    """Return a node's clock (sim time under use_sim_time) in seconds."""
    return node.get_clock().now().nanoseconds * 1e-9


# a clock that goes back by more than this (a bag played again, a sim restarted) is a jump
TIME_JUMP_BACK_S = 0.1


def on_time_jump_back(node, callback):
    """
    Call callback(seconds back) when the node's clock jumps back; return the handle to keep.

    Under sim time a bag played twice in a row, or a restarted sim, takes the clock back:
    whatever a node measured against it (ages, leases, the last command's time) would
    read as in the future, fresh for as long as the jump was.
    """
    def post(jump):
        callback(-jump.delta.nanoseconds * 1e-9)
    return node.get_clock().create_jump_callback(
        JumpThreshold(min_forward=None, min_backward=Duration(seconds=-TIME_JUMP_BACK_S),
                      on_clock_change=False), post_callback=post)


def stamp_to_s(stamp):
    """Return a builtin_interfaces Time in seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


# a skin bridge's summary status on /diagnostics: "<node name>: datagrams", its counters as
# values (core.frame_assembly.COUNTERS)
DATAGRAMS_STATUS = ': datagrams'


def datagram_counters(msg):
    """Return {bridge node name: {counter: value}} of a /diagnostics message."""
    return {status.name[:-len(DATAGRAMS_STATUS)]: {kv.key: int(kv.value)
                                                   for kv in status.values}
            for status in msg.status if status.name.endswith(DATAGRAMS_STATUS)}
