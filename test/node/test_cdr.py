"""FixedLayout: CDR bytes written and read in place, checked against rclpy's serializer."""

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from skin_reflex.ros import messages
from skin_reflex.ros.cdr import FixedLayout
from std_msgs.msg import Float64MultiArray

JOINTS = [f'lbr_iiwa_joint_{k}' for k in range(1, 8)]


def frame_layout(n):
    return FixedLayout(messages.to_multiarray(np.zeros((n, 3)), ('unit', 'axis')),
                       {'data': ('<f4', 3 * n)})


def state_layout(names=JOINTS):
    return FixedLayout(JointState(name=list(names)), {
        f: ('<f8', len(names)) for f in ('position', 'velocity', 'effort')}, stamped=True)


@pytest.mark.parametrize('n', [1, 15, 1260])
def test_a_frame_encoded_in_place_reads_back_as_rclpy_reads_it(n):
    values = np.random.default_rng(n).normal(size=(n, 3)).astype(np.float32)
    raw = frame_layout(n).encode(data=values.reshape(-1))
    msg = deserialize_message(raw, messages.Float32MultiArray)
    assert [(d.label, d.size, d.stride) for d in msg.layout.dim] == [
        ('unit', n, 3 * n), ('axis', 3, 3)]
    np.testing.assert_array_equal(messages.from_multiarray(msg, ('unit', 'axis')), values)


def test_a_frame_rclpy_serialized_decodes_in_place_whatever_its_padding_holds():
    # rclpy leaves CDR's padding bytes (after each dim label) as memory held them: the
    # layout must not compare them, or no other publisher's frame would ever match
    values = np.arange(45, dtype=np.float32).reshape(15, 3)
    raw = bytearray(serialize_message(messages.to_multiarray(values, ('unit', 'axis'))))
    layout = frame_layout(15)
    for offset in layout.padding:
        raw[offset] = 0xA5
    np.testing.assert_array_equal(layout.decode(bytes(raw))['data'], values.reshape(-1))


@pytest.mark.parametrize('other', [
    messages.to_multiarray(np.zeros((15, 3)), ('unit', 'xyz')),     # another label
    messages.to_multiarray(np.zeros((14, 3)), ('unit', 'axis')),     # another size
    messages.to_multiarray(np.zeros((5, 9)), ('unit', 'axis')),      # same count, other dims
    messages.to_multiarray(np.zeros(45), ('unit',)),
])
def test_a_frame_of_another_layout_is_left_to_the_ordinary_reader(other):
    assert frame_layout(15).decode(serialize_message(other)) is None


def test_big_endian_cdr_is_left_to_the_ordinary_reader():
    raw = bytearray(frame_layout(15).encode(data=np.zeros(45)))
    raw[1] = 0x00     # the encapsulation header: CDR_BE
    assert frame_layout(15).decode(bytes(raw)) is None


def test_a_joint_state_encoded_in_place_is_the_one_rclpy_would_publish():
    layout = state_layout()
    q, v, e = np.linspace(-1, 1, 7), np.arange(7) * 0.1, -np.arange(7.0)
    raw = layout.encode(stamp_ns=12_999_999_999, position=q, velocity=v, effort=e)
    msg = JointState(name=JOINTS, position=q.tolist(), velocity=v.tolist(),
                     effort=e.tolist())
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 999_999_999
    back = deserialize_message(raw, JointState)
    assert back == msg
    fields = layout.decode(serialize_message(msg))
    np.testing.assert_array_equal(fields['position'], q)
    assert layout.decode_stamp_ns(raw) == 12_999_999_999


def test_joint_states_of_other_names_or_lengths_are_left_to_the_ordinary_reader():
    layout = state_layout()
    renamed = JointState(name=[n.replace('iiwa_', '') for n in JOINTS], position=[0.0] * 7,
                         velocity=[0.0] * 7, effort=[0.0] * 7)
    no_effort = JointState(name=JOINTS, position=[0.0] * 7, velocity=[0.0] * 7)
    framed = JointState(name=JOINTS, position=[0.0] * 7, velocity=[0.0] * 7,
                        effort=[0.0] * 7)
    framed.header.frame_id = 'base'
    for msg in (renamed, no_effort, framed):
        assert layout.decode(serialize_message(msg)) is None


def test_a_command_of_the_wrong_length_is_refused_on_encode():
    layout = FixedLayout(Float64MultiArray(), {'data': ('<f8', 7)})
    with pytest.raises(ValueError):
        layout.encode(data=np.zeros(6))
    assert deserialize_message(layout.encode(data=np.ones(7)), Float64MultiArray).data.tolist() \
        == [1.0] * 7


@pytest.mark.parametrize('velocity, effort', [([], []), ([0.5] * 7, []), ([], [0.5] * 7)])
def test_a_joint_state_reader_reads_the_states_of_a_driver_that_sends_positions_only(
        velocity, effort):
    """Empty arrays: a layout the serializer pads past its end is read the ordinary way."""
    reader = messages.JointStateReader()
    for k in range(3):      # the first message teaches the layout; the next use it
        msg = JointState(name=JOINTS, position=[0.1 * k] * 7, velocity=velocity,
                         effort=effort)
        msg.header.stamp.sec = k
        state = reader.read(serialize_message(msg))
        assert state.name == JOINTS and state.stamp_s == k
        np.testing.assert_array_equal(state.position, [0.1 * k] * 7)
