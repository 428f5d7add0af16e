"""
/clock without an executor: rclpy's TimeSource, fed by a thread of its own.

Under ``use_sim_time`` rclpy's TimeSource subscribes to /clock through the node's
executor, and the executor spends most of a millisecond of Python on every message (it
rebuilds its wait set from every entity of the node, parameter services and QoS events
included), at kuka_sim's 100 Hz, in every node on sim time. ``poll_clock`` replaces a
node's TimeSource with a ``PolledTimeSource``: the same class, whose /clock subscription is polled
(``skin_reflex.ros.polling``) by a thread that blocks in rcl's wait and hands each
message to TimeSource's own ``clock_callback``. The clock is set as rclpy sets it
(``set_ros_time_override``), so timers, ``now()`` and jump callbacks behave as before;
jump callbacks run in that thread. ``use_sim_time`` stays an ordinary parameter:
set it and the thread starts or stops.

Whatever comes on /clock, the thread goes on: a time below zero (which rclpy's Time
cannot hold: its ValueError had ended the thread, and with it every timer of the node)
is dropped with a line, once as it begins and then every 10 s; an error of a jump
callback is logged. A second publisher of /clock (a bag played beside the sim, a stray
one) is named in an error, both publishers with it, when the thread looks at the graph
every ``PUBLISHERS_S``.
"""

import threading
import time
import traceback

from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time_source import CLOCK_TOPIC, TimeSource
from rosgraph_msgs.msg import Clock

from skin_reflex.core.counted_log import CountedWarning
from skin_reflex.ros.polling import PolledReader

# rclpy's own TimeSource QoS: only the newest time matters
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)

# how often the thread looks whether it should stop (wall time)
WAIT_S = 0.1
# how often the thread counts the publishers of /clock (wall time)
PUBLISHERS_S = 2.0


class PolledTimeSource(TimeSource):
    """A TimeSource whose /clock is taken by a thread of its own, not by an executor."""

    def __init__(self, *, node=None):
        self._reader = None
        self._clock_poll = None
        self._thread = None
        self._running = False
        self._publishers = None      # the /clock publishers said last, when more than one
        self._negative = None
        super().__init__(node=node)

    @TimeSource.ros_time_is_active.setter
    def ros_time_is_active(self, enabled):
        TimeSource.ros_time_is_active.fset(self, enabled)
        if not enabled:
            self._stop()

    def _subscribe_to_clock_topic(self):
        node = self._get_node()
        if self._reader is not None or node is None:
            return
        self._reader = PolledReader(node, 'clock')
        self._clock_poll = self._reader.subscribe(Clock, CLOCK_TOPIC, CLOCK_QOS)
        self._running = True
        self._thread = threading.Thread(target=self._follow, daemon=True,
                                        name=f'{node.get_name()}_clock')
        self._thread.start()

    def _follow(self):
        poll, context = self._clock_poll, self._reader.node.context
        logger = self._get_node().get_logger()
        self._negative = CountedWarning(logger, period_s=10.0, gap_s=1.0)
        looked_s = -float('inf')
        while self._running:
            try:
                msg = poll.newest() if poll.wait(WAIT_S) else None
                if msg is not None:
                    self._set(msg)
                if time.monotonic() - looked_s >= PUBLISHERS_S:
                    looked_s = time.monotonic()
                    self._look_at_publishers()
            except Exception:  # noqa: B902  no /clock message may end the clock
                if not (self._running and context.ok()):
                    return     # the context went away while shutting down
                logger.error(f'/clock message not taken:\n{traceback.format_exc()}',
                             throttle_duration_sec=10.0)
                time.sleep(WAIT_S)

    def _set(self, msg):
        """Set the clocks to a /clock message's time, unless it cannot be one."""
        if msg.clock.sec < 0:
            self._negative(f'/clock said {msg.clock.sec + msg.clock.nanosec * 1e-9:.3f} s, '
                           'a time below zero (a bag played with an offset? a stray '
                           'publisher?): dropped')
            return
        self.clock_callback(msg)

    def _look_at_publishers(self):
        """Name the publishers of /clock in an error when there are more than one."""
        node = self._get_node()
        infos = node.get_publishers_info_by_topic(CLOCK_TOPIC)
        names = sorted({f'{i.node_namespace.rstrip("/")}/{i.node_name}' for i in infos})
        if len(infos) > 1 and names != self._publishers:
            node.get_logger().error(
                f'{len(infos)} publishers of {CLOCK_TOPIC}, from {", ".join(names)}: the '
                'clock takes whichever spoke last, and times from two sources jump back and '
                'forth; stop all but the sim (or the bag player)')
            self._publishers = names
        elif len(infos) <= 1 and self._publishers is not None:
            node.get_logger().info(f'one publisher of {CLOCK_TOPIC} again: '
                                   f'{", ".join(names) or "none"}')
            self._publishers = None

    def _stop(self):
        self._running = False
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0 * WAIT_S + 1.0)
        self._thread = None
        if self._reader is not None:
            self._reader.close()
        self._reader = self._clock_poll = None

    def detach_node(self):
        self._stop()
        super().detach_node()


def poll_clock(node, *others):
    """
    Give ``node`` a PolledTimeSource in place of rclpy's; return it.

    The clocks of ``others`` (helper nodes of the same node, whose own TimeSource stays
    off) follow the same /clock. Call before anything reads ``use_sim_time``'s value
    from the TimeSource; ``close_clock`` stops the thread.
    """
    # rclpy keeps a node's TimeSource here and nowhere else (rclpy/node.py, no public API)
    old = node._time_source
    node.remove_on_set_parameters_callback(old._on_parameter_event)
    old.detach_node()
    source = PolledTimeSource(node=node)
    source.attach_clock(node.get_clock())
    for other in others:
        source.attach_clock(other.get_clock())
    node._time_source = source
    return source


def close_clock(node):
    """Stop a node's /clock thread, if poll_clock gave it one."""
    source = getattr(node, '_time_source', None)
    if isinstance(source, PolledTimeSource):
        source.detach_node()
