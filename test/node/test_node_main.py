"""The shutdown every executable shares (skin_reflex.ros.node_main), in a process of its own."""

import os
import signal
import subprocess
import sys
import time

STUCK = """
import re
from skin_reflex.ros.node_main import teardown

class Node:
    def destroy_node(self):
        # C code that holds the GIL and does not end, as Fast DDS's participant deletion
        # did (a spinning wait for a callback that waits for it)
        re.match(r'(a+)+$', 'a' * 64 + 'b')

teardown([Node()], timeout_s={timeout})
"""

QUICK = """
import time
from skin_reflex.ros.node_main import teardown

class Node:
    def destroy_node(self):
        pass

teardown([Node()], timeout_s={timeout})
time.sleep({timeout} + 1.0)     # the watchdog, had it stayed, would end the process here
print('after the teardown')
"""


def run(script, timeout_s=1.0):
    return subprocess.run([sys.executable, '-c', script.format(timeout=timeout_s)],
                          capture_output=True, text=True, timeout=120.0)


def test_a_teardown_that_hangs_holding_the_gil_still_ends_the_process():
    done = run(STUCK)
    assert done.returncode == 1, (done.returncode, done.stderr)
    # where every thread was: what a user can report
    assert 'Timeout' in done.stderr and 'destroy_node' in done.stderr, done.stderr


def test_a_teardown_that_ends_leaves_the_process_to_end_by_itself():
    done = run(QUICK)
    assert done.returncode == 0, (done.returncode, done.stderr)
    assert 'after the teardown' in done.stdout


# --- Ctrl-C at any moment of a node's life ---------------------------------------------------

EARLY = """
import os, signal, sys
sys.argv[0] = 'map_server'        # as ros2 run runs it: the console script
import skin_reflex.nodes          # what the console script imports first
os.kill(os.getpid(), signal.SIGINT)     # Ctrl-C while the node's module is still importing
from skin_reflex.nodes.map_server import main
sys.exit(main(['map_server', '--ros-args', '-p', 'use_sim_time:=false']))
"""


def test_a_ctrl_c_before_main_runs_ends_the_node_cleanly(tmp_path):
    # it raised a KeyboardInterrupt inside an import: a traceback, and exit code -2
    env = dict(os.environ, ROS_HOME=str(tmp_path))
    done = subprocess.run([sys.executable, '-c', EARLY], capture_output=True, text=True,
                          timeout=120.0, env=env)
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])
    assert 'Traceback' not in done.stderr, done.stderr[-2000:]


def test_sigints_that_keep_coming_while_a_node_ends_leave_its_exit_code_0(tmp_path):
    """
    Under ros2 launch the terminal's SIGINT and launch's come a moment apart.

    One that came once the interpreter was ending, after it had put the signals' default
    action back, killed the process: exit code -2, "process has died" (issue #20, kuka_sim
    once in 8 launches). SIGINTs every half millisecond, until it has ended, find that
    moment every time.
    """
    from skin_reflex.bringup.domains import next_domain_id
    from skin_reflex.bringup.processes import node_command, ros_env
    env = dict(ros_env(next_domain_id()), ROS_HOME=str(tmp_path))
    for _ in range(3):
        process = subprocess.Popen(node_command('map_server', ['-p', 'use_sim_time:=false']),
                                   env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                   text=True)
        try:
            # started once it says where its map is (a line of the middleware may come
            # first); a node this test leaves behind answers in its domain for good: a
            # later run's tests in that domain met it (a map of other joints, wall time)
            first = [process.stdout.readline()]
            while 'no map yet' not in first[-1] and first[-1] and len(first) < 20:
                first.append(process.stdout.readline())
            assert 'no map yet' in first[-1], first
            process.send_signal(signal.SIGINT)
            while process.poll() is None:
                try:
                    process.send_signal(signal.SIGINT)
                except ProcessLookupError:
                    break
                time.sleep(0.0005)
            output = process.stdout.read()
        finally:
            if process.poll() is None:
                process.kill()
                process.wait()
        assert process.returncode == 0, (process.returncode, output[-2000:])
        assert 'Traceback' not in output, output[-2000:]


IGNORING = """
import signal, sys, threading, time
from skin_reflex.ros.node_main import ignore_signals_to_the_end

def handler(signum, frame):
    pass

for signum in (signal.SIGINT, signal.SIGTERM):      # before the first SIGINT comes
    signal.signal(signum, handler)
# the signals go to another thread, at any moment of the main thread's, as DDS's take them
threading.Thread(target=time.sleep, args=(60,), daemon=True).start()
signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
print('ready', flush=True)
for _ in range(100_000):
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, handler)
    ignore_signals_to_the_end()
print('done', flush=True)
"""


def test_a_sigint_as_a_node_ignores_the_signals_to_its_end_prints_nothing(tmp_path):
    """
    A SIGINT that another thread took just as the handler became SIG_IGN printed a traceback.

    CPython reports it as "OSError: Signal 2 ignored due to race condition" (a fresh-clone
    CI run beside a busy loop, the test above, map_server's output). Here the handlers go
    back and forth under a SIGINT every 50 us, each time ignored as a node's end ignores
    them: the window comes many times a run (18 reports in 8556 SIGINTs before the fix).
    """
    with open(tmp_path / 'stderr', 'w') as stderr:
        process = subprocess.Popen([sys.executable, '-c', IGNORING], stdout=subprocess.PIPE,
                                   stderr=stderr, text=True)
        try:
            assert process.stdout.readline() == 'ready\n'
            sent = 0
            while process.poll() is None:
                try:
                    process.send_signal(signal.SIGINT)
                except ProcessLookupError:
                    break
                sent += 1
                time.sleep(0.00005)
            process.wait(timeout=60)
        finally:
            if process.poll() is None:
                process.kill()
                process.wait()
    output = (tmp_path / 'stderr').read_text()
    assert process.returncode == 0 and sent > 100, (process.returncode, sent, output[-2000:])
    assert output == '', output[-2000:]


COMMANDER = """
import sys, threading
import rclpy
from rclpy.node import Node
from skin_reflex.ros import messages
from skin_reflex.ros.node_main import last_words, run
from std_msgs.msg import Float64MultiArray

class Commander(Node):
    '''Commands the arm at 200 Hz until it closes; its stop goes out as it does.'''

    def __init__(self):
        super().__init__('commander')
        self.pub = self.create_publisher(Float64MultiArray, messages.COMMANDS,
                                         messages.RELIABLE)
        self.sent = 0
        self.timer = self.create_timer(0.005, self.command)

    def command(self):
        self.pub.publish(Float64MultiArray(data=[0.3, -0.2]))
        self.sent += self.pub.get_subscription_count() > 0
        if {external} and self.sent == 100:
            # the context shut down from outside, as a launch's teardown may
            threading.Thread(target=rclpy.shutdown).start()

    def close(self):
        self.timer.cancel()
        ok = self.context.ok()
        print('context ok', ok, 'matched', last_words(
            self, self.pub, Float64MultiArray(data=[0.0, 0.0])), flush=True)

sys.exit(run(Commander))
"""


def test_last_words_stop_the_arm_after_a_signal_and_after_an_external_shutdown(tmp_path):
    """A node that commanded the arm sends its stop last, on its publisher or a new one."""
    import numpy as np
    from skin_reflex.bringup.domains import next_domain_id
    from skin_reflex.bringup.processes import ros_env
    from skin_reflex.ros import messages
    from skin_reflex.clients.graph_client import GraphClient
    from std_msgs.msg import Float64MultiArray
    domain = next_domain_id()
    client = GraphClient(env_domain_id=domain)
    commands = []
    client.subscribe(Float64MultiArray, messages.COMMANDS, messages.RELIABLE,
                     on_message=lambda msg: commands.append(np.array(msg.data)))
    try:
        for external in (False, True):
            commands.clear()
            process = subprocess.Popen(
                [sys.executable, '-c', COMMANDER.format(external=external)],
                env=dict(ros_env(domain), ROS_HOME=str(tmp_path)), stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT, text=True)
            try:
                client.wait(lambda: len(commands) > 20, 30.0, 'commands')
                if not external:
                    process.send_signal(signal.SIGINT)
                client.wait(lambda: process.poll() is not None, 30.0, 'the end')
                client.spin_for(0.5)
                output = process.stdout.read()
            finally:
                if process.poll() is None:
                    process.kill()
                    process.wait()
            assert process.returncode == 0 and 'matched True' in output, (external,
                                                                          output[-2000:])
            assert not np.any(commands[-1]) and np.any(commands[-2]), (external, commands[-3:])
    finally:
        client.close()
