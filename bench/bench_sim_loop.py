#!/usr/bin/env python3
"""
Benchmark: where kuka_sim's loop spends its millisecond, the node in this process.

The default robot's KukaSim runs its own loop thread at real time (nothing commands it)
while this process spins its executor, as ``ros2 run`` would. Each part of the loop is
timed as it is called: the step as a whole (``step_once``), and in it the skin's update
(its kinematics), the physics (``SimulatedArm.step``), the skin's sample, the datagrams'
encoding and their send (one ``sendmmsg`` of 15 datagrams to a bound UDP socket nobody
reads, so the kernel delivers them and drops them as a full queue); the publications
(``publish_step``: /joint_states at 1 kHz, /clock at 100 Hz, the unit poses at 100 Hz);
and the pacing sleeps. Printed: the process's CPU in % of one core, and each part's
share of wall time and time per call.

    .venv/bin/python bench/bench_sim_loop.py [--seconds 8] [--port 47590]
"""

import argparse
import collections
import os
import socket
import time
import types


def timed(owner, name, totals, counts):
    """Replace owner.name by a wrapper adding each call's wall time to totals[name]."""
    function = getattr(owner, name)

    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            totals[name] += time.perf_counter() - start
            counts[name] += 1
    setattr(owner, name, wrapper)


def main():
    """Run the sim for --seconds and print where its loop's time went."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--seconds', type=float, default=8.0)
    parser.add_argument('--port', type=int, default=47590)
    args = parser.parse_args()
    os.environ.setdefault('ROS_DOMAIN_ID', str(args.port % 100 + 100))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from skin_reflex.nodes import kuka_sim
    skin = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    skin.bind(('127.0.0.1', args.port))
    rclpy.init(args=['--ros-args', '-p', f'skin_port:={args.port}', '--log-level', 'warn'])
    totals, counts = collections.defaultdict(float), collections.Counter()
    # the loop's pacing sleeps, timed: kuka_sim's time module, but for its sleep
    kuka_sim.time = types.SimpleNamespace(**{name: getattr(time, name) for name in dir(time)
                                             if not name.startswith('_')})
    timed(kuka_sim.time, 'sleep', totals, counts)
    node = kuka_sim.KukaSim()
    for owner, names in ((node, ('step_once', 'publish_step')),
                         (node.skin, ('update', 'sample')), (node.arm, ('step',)),
                         (node.datagrams, ('encode',)), (node.sender, ('send',))):
        for name in names:
            timed(owner, name, totals, counts)
    executor = SingleThreadedExecutor()
    executor.add_node(node)

    def spin(seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
    try:
        spin(2.0)      # started, then measured
        totals.clear()
        counts.clear()
        wall, cpu, sim = time.monotonic(), time.process_time(), node.arm.time_s
        spin(args.seconds)
        wall, cpu = time.monotonic() - wall, time.process_time() - cpu
        sim = node.arm.time_s - sim
        print(f'kuka_sim: {100 * cpu / wall:.0f} % of one core, real-time factor '
              f'{sim / wall:.3f}, {counts["step_once"]} steps in {wall:.1f} s')
        labels = {'step_once': 'the step, in all', 'update': '  the skin update',
                  'step': '  the physics', 'sample': '  the skin sample',
                  'encode': '  the datagrams encoded', 'send': '  the datagrams sent',
                  'publish_step': 'the publications', 'sleep': 'the pacing sleeps'}
        for name, label in labels.items():
            if counts[name]:
                print(f'{label:26s} {100 * totals[name] / wall:5.1f} % of wall time, '
                      f'{1e6 * totals[name] / counts[name]:6.1f} us a call')
    finally:
        node.running = False
        node.loop_thread.join(timeout=2.0)
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown()
        skin.close()


if __name__ == '__main__':
    main()
