"""
Subscriptions that no executor wakes up for: messages wait until the node takes them.

rclpy's executors run Python for every message they hand to a callback, so a node that
reads a 1 kHz topic (``/joint_states``, the skin frames) only now and then, the map
server every 100 ms or the explorer while it explores, would spend CPU on every message
it does not look at (doc/benchmarks.md has what it costs). A ``PolledReader`` keeps its
subscriptions on a node of its own that is never added to an executor: the middleware
keeps each topic's newest messages (as many as the QoS depth) and ``take`` fetches them
when the node wants them, with the same take that rclpy's executor does. A thread of the
node's own that must run on every message (the mixer's 1 kHz loop) blocks in ``wait``,
on a wait set of that one subscription, as ``rclpy.wait_for_message`` does, at a small
part of an executor wake-up's cost.

A message's publisher is not in what rclpy's take gives (``source_timestamp``, sequence
numbers), but rcl has it: ``take_sourced`` takes a message's CDR bytes with its
publisher's gid through ``rcl_take_serialized_message`` (ctypes, the one use of rcl
below rclpy here; ``test/node/test_polling.py`` checks it against the graph's endpoint gids,
and fails should rclpy or rmw change the layout).
"""

import ctypes
import functools
import threading

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter


class PolledSubscription:
    """
    One polled topic; take its messages with ``take``, ``take_all`` or ``newest``.

    Meant for one thread; ``wait`` holds a lock, so that a second thread waiting on the
    same subscription queues behind the first instead of sharing its wait set.
    """

    def __init__(self, subscription, context):
        self.subscription = subscription
        self.context = context
        self.wait_set = None
        self.wait_lock = threading.Lock()

    def take(self):
        """Return the oldest message not taken yet (its CDR bytes if raw), or None."""
        taken = self.take_with_info()
        return None if taken is None else taken[0]

    def take_with_info(self):
        """
        Return (message, info) of the oldest message not taken yet, or None.

        ``info`` is rmw's message info: ``source_timestamp``, ``received_timestamp``,
        ``publication_sequence_number`` (per publisher, counting up).
        """
        handle = self.subscription.handle
        with handle:
            return handle.take_message(self.subscription.msg_type, self.subscription.raw)

    def take_all(self):
        """Return every message not taken yet, oldest first."""
        messages = []
        msg = self.take()
        while msg is not None:
            messages.append(msg)
            msg = self.take()
        return messages

    def wait(self, timeout_s):
        """Block (the GIL released) until a message is ready or timeout_s passed."""
        handle = self.subscription.handle
        with self.wait_lock, handle:
            if self.wait_set is None:
                self.wait_set = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, self.context.handle)
            self.wait_set.clear_entities()
            self.wait_set.add_subscription(handle)
            self.wait_set.wait(int(timeout_s * 1e9))
            return bool(self.wait_set.get_ready_entities('subscription'))

    def newest(self):
        """Return the newest message not taken yet (dropping older ones), or None."""
        taken = self.take_all()
        return taken[-1] if taken else None

    def take_sourced(self):
        """Return (CDR bytes, publisher gid: 16 bytes) of the oldest message, or None."""
        handle = self.subscription.handle
        with handle:
            return _rcl().take_sourced(handle.pointer)


def wait_any(subscriptions, timeout_s, context):
    """Block (the GIL released) until one of the subscriptions has a message or time is up."""
    wait_set = _rclpy.WaitSet(len(subscriptions), 0, 0, 0, 0, 0, context.handle)
    handles = [s.subscription.handle for s in subscriptions]
    for handle in handles:
        handle.__enter__()
    try:
        for handle in handles:
            wait_set.add_subscription(handle)
        wait_set.wait(int(timeout_s * 1e9))
        return bool(wait_set.get_ready_entities('subscription'))
    finally:
        for handle in handles:
            handle.__exit__(None, None, None)


class PolledReader:
    """
    A never-spun node of polled subscriptions beside ``owner``; ``close`` it when done.

    It is named ``_<owner>_<role>``: hidden (a leading underscore), so that ``ros2 node
    list`` and ``ros2 param list`` pass it by, and renamed by a remap of its own, so that
    a process-wide ``__node:=`` (what ``ros2 launch`` passes for ``name=``) does not give
    it the owner's name. Namespace and topic remaps apply to it as to the owner.
    """

    def __init__(self, owner, role):
        self.node = Node(helper_name(owner, role), context=owner.context,
                         cli_args=helper_arguments(owner, role), **HELPER_OPTIONS)

    def subscribe(self, msg_type, topic, qos, raw=False):
        """Subscribe to a topic; return its PolledSubscription (raw: CDR bytes, a recorder's)."""
        return PolledSubscription(self.node.create_subscription(
            msg_type, topic, _never_called, qos, raw=raw), self.node.context)

    def close(self):
        self.node.destroy_node()


# a helper serves nothing (nobody would answer its services: fewer endpoints to discover),
# and follows no /clock of its own: a process-wide use_sim_time:=true (what ros2 launch and
# ros2 run pass) would give it a /clock subscription; an owner that needs its clock on sim
# time attaches it to its own (skin_reflex.ros.sim_clock)
HELPER_OPTIONS = {
    'start_parameter_services': False, 'enable_rosout': False,
    'parameter_overrides': [Parameter('start_type_description_service', value=False),
                            Parameter('use_sim_time', value=False)]}


def helper_name(owner, role):
    """Return the name of a helper node of ``owner``: ``_<owner's name>_<role>``."""
    return f'_{owner.get_name()}_{role}'


def helper_arguments(owner, role):
    """Return the node-local arguments that keep a helper node's own name under remaps."""
    return ['--ros-args', '-r', f'__node:={helper_name(owner, role)}']


def _never_called(msg):
    raise AssertionError('a polled subscription is never spun')


# --- rcl_take_serialized_message, with the message info rclpy leaves out ----------------------
# the structs of rcutils/allocator.h, rcutils/types/uint8_array.h and rmw/types.h (Jazzy:
# RMW_GID_STORAGE_SIZE 16)
GID_SIZE = 16
_RCL_RET_OK = 0
_RCL_RET_SUBSCRIPTION_TAKE_FAILED = 401


class _Allocator(ctypes.Structure):
    _fields_ = [(name, ctypes.c_void_p) for name in
                ('allocate', 'deallocate', 'reallocate', 'zero_allocate', 'state')]


class _Uint8Array(ctypes.Structure):
    _fields_ = [('buffer', ctypes.POINTER(ctypes.c_uint8)), ('buffer_length', ctypes.c_size_t),
                ('buffer_capacity', ctypes.c_size_t), ('allocator', _Allocator)]


class _Gid(ctypes.Structure):
    _fields_ = [('implementation_identifier', ctypes.c_char_p),
                ('data', ctypes.c_uint8 * GID_SIZE)]


class _MessageInfo(ctypes.Structure):
    _fields_ = [('source_timestamp', ctypes.c_int64), ('received_timestamp', ctypes.c_int64),
                ('publication_sequence_number', ctypes.c_uint64),
                ('reception_sequence_number', ctypes.c_uint64), ('publisher_gid', _Gid),
                ('from_intra_process', ctypes.c_bool)]


class _RclTake:
    """rcl's serialized take, loaded from the librcl that rclpy has loaded already."""

    def __init__(self):
        rcl, rcutils = ctypes.CDLL('librcl.so'), ctypes.CDLL('librcutils.so')
        self.take = rcl.rcl_take_serialized_message
        self.take.argtypes = [ctypes.c_void_p, ctypes.POINTER(_Uint8Array),
                              ctypes.POINTER(_MessageInfo), ctypes.c_void_p]
        self.take.restype = ctypes.c_int
        rcutils.rcutils_get_default_allocator.restype = _Allocator
        self.allocator = rcutils.rcutils_get_default_allocator()
        self.init = rcutils.rcutils_uint8_array_init
        self.init.argtypes = [ctypes.POINTER(_Uint8Array), ctypes.c_size_t,
                              ctypes.POINTER(_Allocator)]
        self.fini = rcutils.rcutils_uint8_array_fini
        self.fini.argtypes = [ctypes.POINTER(_Uint8Array)]

    def take_sourced(self, subscription_pointer):
        """Return (CDR bytes, publisher gid) of the subscription's oldest message, or None."""
        buffer, info = _Uint8Array(), _MessageInfo()
        if self.init(ctypes.byref(buffer), 0, ctypes.byref(self.allocator)) != _RCL_RET_OK:
            raise MemoryError('rcutils_uint8_array_init failed')
        try:
            ret = self.take(subscription_pointer, ctypes.byref(buffer), ctypes.byref(info), None)
            if ret == _RCL_RET_SUBSCRIPTION_TAKE_FAILED:
                return None
            if ret != _RCL_RET_OK:
                raise RuntimeError(f'rcl_take_serialized_message failed with {ret}')
            return (ctypes.string_at(buffer.buffer, buffer.buffer_length),
                    bytes(info.publisher_gid.data))
        finally:
            self.fini(ctypes.byref(buffer))


@functools.lru_cache(maxsize=None)
def _rcl():
    return _RclTake()
