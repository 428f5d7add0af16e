"""The main() every executable shares: init, spin, a clean shutdown on any number of Ctrl-C."""

import faulthandler
import signal
import sys
import time

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import (ExternalShutdownException, MultiThreadedExecutor,
                             SingleThreadedExecutor)
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from skin_reflex.ros import early_signals, scheduling
from skin_reflex.ros.parameters.overrides import say_shadowed_arguments
from skin_reflex.ros.sim_clock import close_clock, poll_clock


# the middleware's teardown gets this long before the process ends anyway (exit code 1)
TEARDOWN_TIMEOUT_S = 4.0
# a last message (a node's stop to the arm) waits this long for a reader, then its delivery
LAST_WORDS_MATCH_S = 5.0
LAST_WORDS_ACK_S = 0.5
_ARGS = {'args': None}      # the command line run() was given, for last_words
SIGNAL_POLL_S = 0.2
# CPython's report of a signal that came as its handler became SIG_IGN (signalmodule.c)
_RACE_REPORTS = {f'Signal {int(signum)} ignored due to race condition'
                 for signum in (signal.SIGINT, signal.SIGTERM)}
_IGNORING = []      # the unraisable hook that leaves those reports unsaid, once installed


class StartupError(RuntimeError):
    """A node cannot start with its parameters; the message says why."""


class _FirstSignalOnly:
    """
    A SIGINT and SIGTERM handler: the first signal interrupts, the ones after it do nothing.

    Under ``ros2 launch`` a Ctrl-C reaches a node twice at once (the terminal's SIGINT to
    the process group, and launch's own); the second must not interrupt the clean-up.
    rclpy's own handler is not installed (``SignalHandlerOptions.NO``): it shuts every
    context down at once, and a node could then send nothing more, not even the stop to
    the arm of a node that commanded it (``last_words``). The executor instead wakes every
    ``SIGNAL_POLL_S`` so that this handler runs. While the nodes are being made
    (``deferring``) a signal is only noted, and ``interrupt_if_signalled`` raises it once
    they are: a KeyboardInterrupt
    inside a constructor left half-made objects (rclpy's RcutilsLogger) whose ``__del__``
    printed a traceback as the process ended.
    """

    def __init__(self):
        self.signalled = False
        self.deferring = True

    def __call__(self, signum, frame):
        if not self.signalled:
            self.signalled = True
            if not self.deferring:
                raise KeyboardInterrupt

    def interrupt_if_signalled(self):
        """End deferring; raise the KeyboardInterrupt of a signal that came meanwhile."""
        self.deferring = False
        if self.signalled:
            raise KeyboardInterrupt


def run(node_class, args=None, connect=None):
    """
    Create the node, spin it until shutdown, and clean up; return the exit code.

    ``node_class`` may be a tuple of node factories: the nodes share the process and
    one executor (as a component container holds several), and ``connect(nodes)`` is
    called once they all exist. A node whose ``executor_threads`` is above 1 (work that
    takes seconds in one callback, answers in another) gets a MultiThreadedExecutor.
    """
    factories = node_class if isinstance(node_class, tuple) else (node_class,)
    _ARGS['args'] = args
    handler = _FirstSignalOnly()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, handler)
    if early_signals.came():
        return 0     # stopped while it was still importing: nothing to clean up
    nodes = []
    code = 0
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        for factory in factories:
            nodes.append(factory())
        if connect is not None:
            connect(nodes)
        for node in nodes:
            say_shadowed_arguments(node, sys.argv if args is None else args)
        # every thread exists now (DDS's, the nodes' loops): nice, real-time if asked
        scheduling.apply(*scheduling.process_scheduling(nodes), nodes[0].get_logger())
        threads = max(getattr(node, 'executor_threads', 1) for node in nodes)
        executor = (MultiThreadedExecutor(num_threads=threads) if threads > 1
                    else SingleThreadedExecutor())
        for node in nodes:
            executor.add_node(node)
        handler.interrupt_if_signalled()
        while rclpy.ok():
            # Python runs a signal handler between two of its own steps: the wait for
            # work ends every SIGNAL_POLL_S, so that a signal is taken that soon
            executor.spin_once(timeout_sec=SIGNAL_POLL_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except StartupError as err:
        name = getattr(factories[len(nodes)], '__name__', 'node')
        print(f'[{name}] cannot start: {err}', file=sys.stderr, flush=True)
        code = 2
    except Exception:  # noqa: B902  a signal can shut the context down under the executor
        if rclpy.ok() and not handler.signalled:
            raise
    finally:
        handler.signalled = True   # from here on, every signal is ignored
        for node in reversed(nodes):
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            close_clock(node)
        teardown(nodes)
        ignore_signals_to_the_end()
    return code


def ignore_signals_to_the_end():
    """
    Ignore SIGINT and SIGTERM from now on, to the interpreter's end, and say nothing of them.

    As the interpreter ends it puts the default action back on the signals it handles, and
    a SIGINT that came then (launch's, after the terminal's) killed the process (exit code
    -2) instead of letting it end with its own code: they are ignored (SIG_IGN) instead. A
    signal that another thread (DDS's) took just as its handler became SIG_IGN is one
    CPython then reports as "Signal 2 ignored due to race condition", a traceback on
    stderr: ignored, as asked, so that report alone is left unsaid.
    """
    if not _IGNORING:
        previous = sys.unraisablehook

        def hook(unraisable):
            if not (isinstance(unraisable.exc_value, OSError)
                    and str(unraisable.exc_value) in _RACE_REPORTS):
                previous(unraisable)
        sys.unraisablehook = hook
        _IGNORING.append(hook)
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, signal.SIG_IGN)


def last_words(node, publisher, message):
    """
    Publish one last message of a node's as it closes, and wait for its delivery.

    A velocity controller keeps the last command it got, so a node that commanded the arm
    sends its stop on every way out: on the node's own publisher (after the commands it
    sent, in their order), or, where its context is gone already (shut down from
    outside), from a node of the same name and arguments in a context of its own, made
    for it, on the same topic. Return True when a reader had matched.
    """
    contexts = ()
    if not node.context.ok():
        context = Context()
        rclpy.init(context=context, args=sys.argv if _ARGS['args'] is None else _ARGS['args'],
                   signal_handler_options=SignalHandlerOptions.NO)
        speaker = Node(node.get_name(), namespace=node.get_namespace(), context=context,
                       start_parameter_services=False, enable_rosout=False)
        publisher = speaker.create_publisher(type(message), publisher.topic_name,
                                             publisher.qos_profile)
        contexts = ((speaker, context),)
    try:
        deadline = time.monotonic() + LAST_WORDS_MATCH_S
        while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        publisher.publish(message)
        publisher.wait_for_all_acked(Duration(seconds=LAST_WORDS_ACK_S))
        return publisher.get_subscription_count() > 0
    finally:
        for speaker, context in contexts:
            speaker.destroy_node()
            rclpy.try_shutdown(context=context)


def teardown(nodes, timeout_s=TEARDOWN_TIMEOUT_S):
    """
    Destroy the nodes and shut rclpy down; should that hang, end the process after timeout_s.

    Fast DDS's participant deletion waits, spinning and holding the GIL, for the discovery
    callbacks in flight to end (eProsima/Fast-DDS#6513), and one that waits for the
    spinning thread's lock never does: a node stayed after Ctrl-C under ``ros2 launch``,
    the whole system shutting down at once (doc/benchmarks.md). No Python thread
    can run then, and a signal handler neither: faulthandler's watchdog is a C thread.
    It prints where every thread was, and exits with 1.
    """
    faulthandler.dump_traceback_later(timeout_s, exit=True)
    try:
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
    finally:
        faulthandler.cancel_dump_traceback_later()


def use_sim_time_by_default(node, clock_wait_s=5.0):
    """
    Put a node on sim time unless its parameters say otherwise; warn when no /clock comes.

    The system runs on kuka_sim's /clock, so that a busy machine that runs the sim slower
    than real time leaves every timeout its meaning; ``ros2 run`` alone must give that
    too. On a real arm, ``use_sim_time:=false``. /clock is taken by a thread of the
    node's own, not by its executor (``skin_reflex.ros.sim_clock``); the returned
    PolledTimeSource takes more clocks with ``attach_clock``.
    """
    source = poll_clock(node)
    # rclpy keeps the command line's and parameter files' values here (no public API)
    if 'use_sim_time' in node._parameter_overrides:
        return source
    node.set_parameters([Parameter('use_sim_time', value=True)])

    def check_clock():
        timer.cancel()
        if node.get_clock().now().nanoseconds == 0:
            node.get_logger().warn(
                f'use_sim_time is true (the default) but no /clock came in {clock_wait_s:g} s '
                'of wall time: is kuka_sim running? On a real arm set use_sim_time:=false')
    timer = node.create_timer(clock_wait_s, check_clock,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
    return source
