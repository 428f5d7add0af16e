"""The shutdown every executable shares (skin_reflex.ros.node_main), in a process of its own."""

import subprocess
import sys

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
