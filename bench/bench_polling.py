#!/usr/bin/env python3
"""
Benchmark: what reading a 1 kHz topic costs a node, by the way it is read.

A publisher process sends a 15-float ``Float32MultiArray`` at 1 kHz (a skin frame). A
reader process, on its own, reads it for ``--seconds`` one of three ways:

- ``executor``: a subscription whose callback an executor runs for every message, as
  an rclpy node does by default;
- ``newest``: ``ros.polling.PolledReader``, the newest message taken every 100 ms, as
  the map server reads ``/joint_states``;
- ``wait``: ``PolledReader``, a thread that waits on the subscription and takes each
  message, as the mixer's reaction loop does.

Prints each way's messages taken and its CPU (user + system) as a share of one core.
``--busy-loop`` adds a process spinning one core.

    .venv/bin/python bench/bench_polling.py [--seconds 10] [--busy-loop]
"""

import argparse
import multiprocessing
import os
import subprocess
import sys
import time

from skin_reflex.bringup.domains import next_domain_id

TOPIC = '/bench_polling/frames'
WAYS = ('executor', 'newest', 'wait')


def publish(domain, stop):
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from skin_reflex.ros import messages
    from std_msgs.msg import Float32MultiArray
    rclpy.init()
    node = rclpy.create_node('bench_polling_publisher')
    pub = node.create_publisher(Float32MultiArray, TOPIC, messages.RELIABLE)
    msg = Float32MultiArray(data=[0.0] * 15)
    period = 0.001
    next_s = time.monotonic()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    while not stop.is_set():
        pub.publish(msg)
        next_s += period
        delay = next_s - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    node.destroy_node()
    rclpy.shutdown()


def read(domain, way, seconds, result):
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from skin_reflex.ros import messages
    from skin_reflex.ros.polling import PolledReader
    from std_msgs.msg import Float32MultiArray
    rclpy.init()
    node = rclpy.create_node(f'bench_polling_{way}')
    count = [0]
    reader = None
    if way == 'executor':
        node.create_subscription(Float32MultiArray, TOPIC,
                                 lambda msg: count.__setitem__(0, count[0] + 1), messages.SENSOR)
    else:
        reader = PolledReader(node, 'frames')
        sub = reader.subscribe(Float32MultiArray, TOPIC, messages.SENSOR, raw=True)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    time.sleep(2.0)      # discovery
    start_cpu, start = os.times(), time.monotonic()
    while time.monotonic() - start < seconds:
        if way == 'executor':
            executor.spin_once(timeout_sec=0.1)
        elif way == 'newest':
            executor.spin_once(timeout_sec=0.1)       # the node's own timers meanwhile
            count[0] += sub.newest() is not None
        else:
            if sub.wait(0.1):
                count[0] += len(sub.take_all())
    end_cpu, elapsed = os.times(), time.monotonic() - start
    result.put((way, count[0], (end_cpu.user - start_cpu.user + end_cpu.system
                                - start_cpu.system) / elapsed))
    if reader is not None:
        reader.close()
    node.destroy_node()
    rclpy.shutdown()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--busy-loop', action='store_true')
    args = parser.parse_args()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    busy = (subprocess.Popen([sys.executable, '-c', 'while True: pass'])
            if args.busy_loop else None)
    spawn = multiprocessing.get_context('spawn')
    domain = next_domain_id()
    stop, result = spawn.Event(), spawn.Queue()
    publisher = spawn.Process(target=publish, args=(domain, stop))
    publisher.start()
    try:
        for way in WAYS:
            reader = spawn.Process(target=read, args=(domain, way, args.seconds, result))
            reader.start()
            name, count, cpu = result.get(timeout=args.seconds + 60)
            reader.join()
            print(f'{name:9s} {count:6d} messages taken in {args.seconds:g} s, '
                  f'{100 * cpu:5.1f} % of a core', flush=True)
    finally:
        stop.set()
        publisher.join(10)
        if busy is not None:
            busy.kill()
            busy.wait()


if __name__ == '__main__':
    main()
