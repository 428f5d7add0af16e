#!/usr/bin/env python3
"""
Benchmark: how many units one skin bridge keeps at 1 kHz, and its loss and CPU.

Runs skin_bridge on an isolated ROS domain (no sim) and feeds it from another process
that plays a skin of N units: every millisecond of wall time one datagram per unit, as
a real skin sends them (one UDP datagram per unit sample). For each N of ``--units``,
for ``--seconds``, it prints the datagrams sent per second, the samples missing (the
gaps in the units' sequence numbers, as the bridge counts them: the kernel's drops
included), the frames the bridge published per second and its CPU. A subscriber takes
the proximity frames, as the mixer would.

    .venv/bin/python bench/bench_bridge_units.py [--seconds 5] [--units 15 60 120 180]
"""

import argparse
import multiprocessing
import os
import socket
import tempfile
import time

from bench_flood import window
from bench_sim_bridge import cpu_seconds
from diagnostic_msgs.msg import DiagnosticArray
from skin_reflex.bringup.domains import next_domain_id
from skin_reflex.bringup.processes import Bringup
from skin_reflex.clients.graph_client import GraphClient
from skin_reflex.ros import messages
from skin_reflex.wire import datagram
from std_msgs.msg import Float32MultiArray


def play_skin(port, units, seconds, sent, sent_s):
    """Send one datagram per unit every millisecond (wall) for seconds; count in sent."""
    target = ('127.0.0.1', port)
    encode = datagram.encode_fields
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        start = time.monotonic()
        step = 0
        while time.monotonic() - start < seconds:
            step += 1
            stamp_us = step * 1000
            noise = step % 7 - 3     # a live sensor's noise: a constant one is frozen, dead
            for unit in units:
                sock.sendto(encode(unit, step, stamp_us, noise, 0, 256, 30, 2500), target)
            ahead = start + step * 1e-3 - time.monotonic()
            if ahead > 0:
                time.sleep(ahead)
            # behind: no sleep; the rate printed says how far short of 1 kHz it fell
    sent.value = step * len(units)
    sent_s.value = time.monotonic() - start


def measure(n_units, seconds, domain):
    units = list(range(1, n_units + 1))
    port = 43000 + domain
    bringup = Bringup(domain, tempfile.mkdtemp(prefix='bench_bridge_units_'))
    bridge = bringup.start('skin_bridge', use_sim_time=False, listen_port=port,
                           su_ids=units)
    client = GraphClient(env_domain_id=domain)
    client.subscribe(DiagnosticArray, messages.DIAGNOSTICS)
    client.subscribe(Float32MultiArray, messages.SKIN_PROXIMITY, messages.RELIABLE)
    sent, sent_s = multiprocessing.Value('q', 0), multiprocessing.Value('d', 0.0)
    sender = multiprocessing.Process(target=play_skin,
                                     args=(port, units, seconds + 4.0, sent, sent_s))
    try:
        client.wait(lambda: messages.DIAGNOSTICS in client.latest, 60.0, 'the bridge')
        sender.start()
        client.spin_for(2.0)
        cpu0 = cpu_seconds(bridge.process.pid)
        delta = window(client, seconds)
        cpu = 100 * (cpu_seconds(bridge.process.pid) - cpu0) / delta['wall_s']
        sender.join()
        real = delta['accepted'] + delta['missing']
        rate = sent.value / sent_s.value if sent_s.value else 0.0
        print(f'{n_units:5d} units: sent {rate:8.0f} datagrams/s ({rate / n_units:6.1f} '
              f'frames/s), missing {delta["missing"]} of {real} '
              f'({100 * delta["missing"] / max(real, 1):.3f} %), bridge frames '
              f'{delta["frames"] / delta["wall_s"]:6.1f}/s, subscriber '
              f'{delta["heard"] / delta["wall_s"]:6.1f}/s, bridge CPU {cpu:3.0f} %',
              flush=True)
        bringup.check_alive()
    finally:
        if sender.is_alive():
            sender.terminate()
        client.close()
        bringup.stop()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--seconds', type=float, default=5.0)
    parser.add_argument('--units', type=int, nargs='+', default=[15, 60, 120, 180])
    args = parser.parse_args()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    for k, n in enumerate(args.units):
        measure(n, args.seconds, next_domain_id())


if __name__ == '__main__':
    main()
