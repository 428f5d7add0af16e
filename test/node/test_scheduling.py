"""
nice and realtime_priority (skin_reflex/ros/scheduling.py): how a node's process is scheduled.

The map_server stands for every node (each declares both, node_main applies them).
Where this machine allows it, every thread of the node's process gets the nice value and
SCHED_FIFO at the priority asked for; where it does not, the node says so and runs as
before. The defaults (0 and 0) change nothing and say nothing.
"""

import os
import subprocess
import sys

import pytest


def allowed(code):
    """Return True if a process of this machine may do what code does."""
    return subprocess.run([sys.executable, '-c', 'import os; ' + code],
                          capture_output=True).returncode == 0


FIFO_ALLOWED = allowed('os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))')
NICE_ALLOWED = allowed('os.setpriority(os.PRIO_PROCESS, 0, -5)')


def scheduling(pid):
    """Return {thread id: (policy, priority, nice)} of every thread of a process."""
    found = {}
    for tid in os.listdir(f'/proc/{pid}/task'):
        try:
            found[int(tid)] = (os.sched_getscheduler(int(tid)),
                               os.sched_getparam(int(tid)).sched_priority,
                               os.getpriority(os.PRIO_PROCESS, int(tid)))
        except OSError:     # a thread that just ended
            pass
    return found


def start_map_server(graph, tmp_path, name, **values):
    bringup, client = graph
    node = bringup.start('map_server', name=name, use_sim_time=False,
                         map_file=str(tmp_path / f'{name}.yaml'), **values)
    said = ('threads of the process', 'not allowed here') if any(values.values()) \
        else ('no map yet',)
    client.wait(lambda: any(s in node.output() for s in said) or not node.alive(), 60.0,
                f'{name} to start')
    assert node.alive(), node.output()
    return node


@pytest.mark.parametrize('nice, priority', [(-5, 12), (-5, 0), (0, 0)])
def test_every_thread_gets_the_nice_and_sched_fifo_asked_for_or_the_node_says_why_not(
        graph, tmp_path, nice, priority):
    node = start_map_server(graph, tmp_path, f'map_server_n{-nice}_p{priority}',
                            nice=nice, realtime_priority=priority)
    try:
        found = scheduling(node.process.pid)
        assert len(found) > 3          # the DDS threads are there too
        fifo = priority and FIFO_ALLOWED
        expected = {(os.SCHED_FIFO if fifo else os.SCHED_OTHER, priority if fifo else 0,
                     nice if NICE_ALLOWED else 0)}
        assert set(found.values()) == expected, found
        output = node.output()
        assert ('SCHED_FIFO not allowed' in output) == bool(priority and not FIFO_ALLOWED)
        assert ('not allowed here' in output) == bool(
            (priority and not FIFO_ALLOWED) or (nice and not NICE_ALLOWED)), output
        if fifo:
            assert f'SCHED_FIFO priority {priority} for the' in output
        if not (nice or priority):
            assert 'threads of the process' not in output     # the defaults: no word
    finally:
        assert node.stop() == 0
