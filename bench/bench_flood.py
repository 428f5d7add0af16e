#!/usr/bin/env python3
"""
Benchmark: the real units' loss while another sender floods the skin bridge's port.

Runs kuka_sim and skin_bridge on an isolated ROS domain, then floods the bridge's UDP
port from another process and socket with corrupt datagrams (bad CRC) for ``--seconds``,
as fast as one Python process sends them (``--rate`` caps it). Prints the flood's rate,
how many of its datagrams the bridge counted as foreign, and the loss of the real units'
samples (the gaps in their sequence numbers) before and during the flood.

    .venv/bin/python bench/bench_flood.py [--seconds 5] [--rate 200000]
"""

import argparse
import multiprocessing
import os
import socket
import tempfile
import time

from bench_sim_bridge import bridge_counters, cpu_seconds, next_bridge_counters
from diagnostic_msgs.msg import DiagnosticArray
from skin_reflex.bringup.domains import next_domain_id
from skin_reflex.bringup.processes import Bringup
from skin_reflex.clients.graph_client import GraphClient
from skin_reflex.ros import messages
from skin_reflex.ros.parameters.schema import SKIN_PORT_BASE
from skin_reflex.wire import datagram
from std_msgs.msg import Float32MultiArray


def flood(port, seconds, rate, sent):
    """Send corrupt datagrams to port for seconds, at most rate a second; count in sent."""
    corrupt = bytearray(datagram.encode_fields(3, 1, 0, 0, 0, 256, 30, 2500))
    corrupt[-1] ^= 0xFF
    target = ('127.0.0.1', port)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        start = time.monotonic()
        count = 0
        while True:
            now = time.monotonic()
            if now - start >= seconds:
                break
            for _ in range(100):
                sock.sendto(corrupt, target)
            count += 100
            ahead = start + count / rate - time.monotonic()
            if ahead > 0:
                time.sleep(ahead)
    sent.value = count


def window(client, seconds):
    """Return the bridge's counter changes and the frames heard over a span of wall time."""
    c0 = next_bridge_counters(client)
    frames0, t0 = client.counts[messages.SKIN_PROXIMITY], time.monotonic()
    client.spin_for(seconds)
    c1 = next_bridge_counters(client)
    delta = {k: c1[k] - c0[k] for k in c0}
    delta['heard'] = client.counts[messages.SKIN_PROXIMITY] - frames0
    delta['wall_s'] = time.monotonic() - t0
    return delta


def report(label, delta):
    real = delta['accepted'] + delta['missing']
    loss = delta['missing'] / real if real else float('nan')
    print(f'--- {label}: real samples missing {delta["missing"]} of {real} ({100 * loss:.3f} '
          f'%), foreign datagrams dropped {delta["foreign_sender"]}, proximity frames '
          f'received by a subscriber {delta["heard"] / delta["wall_s"]:.0f}/s', flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--seconds', type=float, default=5.0)
    parser.add_argument('--rate', type=float, default=200000.0)
    args = parser.parse_args()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    domain = next_domain_id()   # held against every other run, as the tests' are
    bringup = Bringup(domain, tempfile.mkdtemp(prefix='bench_flood_'))
    bringup.start('kuka_sim')
    bridge = bringup.start('skin_bridge')
    client = GraphClient(env_domain_id=domain)
    client.subscribe(DiagnosticArray, messages.DIAGNOSTICS)
    client.subscribe(Float32MultiArray, messages.SKIN_PROXIMITY, messages.RELIABLE)
    try:
        client.wait(lambda: messages.DIAGNOSTICS in client.latest and bridge_counters(
            client.latest[messages.DIAGNOSTICS])['frames'] > 1000, 60.0, 'the bridge')
        client.spin_for(2.0)
        report('before the flood', window(client, args.seconds))
        sent = multiprocessing.Value('q', 0)
        flooder = multiprocessing.Process(target=flood, args=(
            SKIN_PORT_BASE + domain, args.seconds + 2.0, args.rate, sent))
        cpu0 = cpu_seconds(bridge.process.pid)
        flooder.start()
        client.spin_for(1.0)
        delta = window(client, args.seconds)
        cpu = 100 * (cpu_seconds(bridge.process.pid) - cpu0) / (args.seconds + 1.0)
        flooder.join()
        print(f'flood: {sent.value / (args.seconds + 2.0):.0f} corrupt datagrams/s from '
              'another socket')
        report('during the flood', delta)
        print(f'bridge CPU during the flood: {cpu:.0f} % of one core', flush=True)
        bringup.check_alive()
    finally:
        client.close()
        bringup.stop()


if __name__ == '__main__':
    main()
