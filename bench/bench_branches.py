#!/usr/bin/env python3
"""
Benchmark (issue #9): a whole-body skin of several branches, 4 bridges x 315 units, one mixer.

Four skin_bridge processes (branches b0..b3, each its own UDP port and its 315 units) and
one reflex_mixer (proximity only, 50 joints, a 1260 x 50 tile this process publishes) on
an isolated ROS domain; four player processes play the branches' units, one datagram per
unit a frame at ``--rate-hz`` each. Every ``--touch-every`` seconds the player of branch
b3 touches one of its units (proximity 400 ticks) for 0.1 s. Printed: each player's
datagrams a second, each bridge's frames a second and samples missing (the gaps in the
units' sequence numbers: the kernel's drops included), the mixer's commands a second,
from each touch's first datagram leaving its player to the first command that carries
it reaching a subscriber (p50, p99, max), and each process's CPU.

On this 2-core machine the players and the bridges share the cores: 1260 units at 1 kHz
(1.26 M datagrams/s) are beyond them, and ``--rate-hz`` says how far it goes.

    .venv/bin/python bench/bench_branches.py [--rate-hz 100] [--seconds 10]
"""

import argparse
import multiprocessing
import os
import socket
import tempfile
import time

from bench_sim_bridge import cpu_seconds
from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from skin_reflex.bringup.domains import next_domain_id
from skin_reflex.bringup.processes import Bringup
from skin_reflex.clients.graph_client import GraphClient
from skin_reflex.ros import messages
from skin_reflex.ros.messages import datagram_counters
from skin_reflex.wire import datagram
from std_msgs.msg import Float32MultiArray, Float64MultiArray, String
import yaml

BRANCHES, UNITS_PER_BRANCH, JOINTS = 4, 315, 50
TOUCH_S = 0.1


def play_branch(port, units, rate_hz, seconds, touch_every_s, sent, touches):
    """Play one branch: a datagram per unit a frame; the last branch touches a unit."""
    target = ('127.0.0.1', port)
    encode = datagram.encode_fields
    period = 1.0 / rate_hz
    touched_unit = None
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        start = time.monotonic()
        step = 0
        next_touch = start + 2.0
        while time.monotonic() - start < seconds:
            step += 1
            now = time.monotonic()
            if touches is not None and touched_unit is None and now >= next_touch:
                touched_unit = units[step % len(units)]
                touch_end = now + TOUCH_S
                touches.append(time.time())      # wall clock: compared in another process
                next_touch += touch_every_s
            elif touched_unit is not None and now >= touch_end:
                touched_unit = None
            noise = step % 7 - 3
            for unit in units:
                sock.sendto(encode(unit, step, step * int(period * 1e6), noise, 0, 256,
                                   400 if unit == touched_unit else 30, 2500), target)
            ahead = start + step * period - time.monotonic()
            if ahead > 0:
                time.sleep(ahead)
    sent.value = step * len(units) / (time.monotonic() - start)


def main():
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n')[0])
    parser.add_argument('--rate-hz', type=float, default=100.0)
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--touch-every', type=float, default=0.5)
    args = parser.parse_args()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    domain = next_domain_id()   # held against every other run, as the tests' are
    bringup = Bringup(domain, tempfile.mkdtemp(prefix='bench_branches_'))
    units = [list(range(1 + b * UNITS_PER_BRANCH, 1 + (b + 1) * UNITS_PER_BRANCH))
             for b in range(BRANCHES)]
    ports = [46000 + 10 * (domain % 100) + b for b in range(BRANCHES)]
    joints = [f'j{k}' for k in range(JOINTS)]
    for b in range(BRANCHES):
        bringup.start('skin_bridge', name=f'skin_bridge_b{b}', use_sim_time=False,
                      branch=f'b{b}', listen_port=ports[b], su_ids=units[b],
                      silence_timeout_s=max(0.05, 5.0 / args.rate_hz))
    mixer = bringup.start('reflex_mixer', use_sim_time=False, joints=joints,
                          modalities=['proximity'], tile_timeout_s=60.0,
                          stale_timeout_s=max(0.25, 10.0 / args.rate_hz))
    client = GraphClient(env_domain_id=domain)
    # the map server's part: the mixer takes tiles from a node of that name only
    map_server = client.named_node('map_server')
    tile_pub = map_server.create_publisher(Float32MultiArray, messages.ACTIVE_TILE,
                                           messages.LATCHED)
    info_pub = map_server.create_publisher(String, messages.ACTIVE_TILE_INFO, messages.LATCHED)
    rng = np.random.default_rng(0)
    all_units = [u for branch in units for u in branch]
    tile = messages.to_multiarray(rng.uniform(-0.5, 0.5, (len(all_units), JOINTS)),
                                  ('unit', 'dof'))
    info = String(data=yaml.safe_dump(
        {'index': 0, 'distance': 0.0, 'su_ids': all_units, 'dof_names': joints}))

    def publish_tile():          # refreshed as the map server refreshes it
        tile_pub.publish(tile)
        info_pub.publish(info)
    publish_tile()
    client.node.create_timer(1.0, publish_tile)
    arrivals = []
    client.subscribe(Float64MultiArray, messages.COMMANDS, messages.RELIABLE,
                     on_message=lambda msg: arrivals.append((time.time(), any(msg.data))))
    snapshots = []         # (arrival time, bridge, counters): the bridges say them at 1 Hz
    client.subscribe(DiagnosticArray, messages.DIAGNOSTICS, on_message=lambda msg: (
        snapshots.extend((time.monotonic(), name, counters)
                         for name, counters in datagram_counters(msg).items())))
    manager = multiprocessing.Manager()
    touches = manager.list()
    sent = [multiprocessing.Value('d', 0.0) for _ in range(BRANCHES)]
    players = [multiprocessing.Process(target=play_branch, args=(
        ports[b], units[b], args.rate_hz, args.seconds + 4.0, args.touch_every, sent[b],
        touches if b == BRANCHES - 1 else None)) for b in range(BRANCHES)]
    try:
        client.wait(lambda: f'{len(all_units)} skin units' in mixer.output(), 60.0,
                    'the mixer to know the 1260 units of the four branches')
        for player in players:
            player.start()
        client.spin_for(2.0)
        pids = {name: node.process.pid for name, node in bringup.nodes.items()}
        cpu0 = {name: cpu_seconds(pid) for name, pid in pids.items()}
        commands0, t0, t0_wall = len(arrivals), time.monotonic(), time.time()
        player_cpu0 = [cpu_seconds(p.pid) for p in players]
        client.spin_for(args.seconds)
        wall = time.monotonic() - t0
        cpu = {name: 100 * (cpu_seconds(pid) - cpu0[name]) / wall for name, pid in pids.items()}
        players_cpu = sum(cpu_seconds(p.pid) - c for p, c in zip(players, player_cpu0)) / wall
        commands = len(arrivals) - commands0
        for player in players:
            player.join()
        client.spin_for(0.5)
        print(f'{BRANCHES} branches x {UNITS_PER_BRANCH} units = {len(all_units)} units x '
              f'{JOINTS} joints, played at {args.rate_hz:g} Hz for {wall:.1f} s')
        for b in range(BRANCHES):
            name = f'skin_bridge_b{b}'
            # the first and last of its counters within the window, and the time between
            seen = [(t, c) for t, n, c in snapshots if n == name and t0 <= t <= t0 + wall]
            (ta, first), (tb, last) = seen[0], seen[-1]
            delta = {k: last[k] - first[k] for k in last}
            real = delta['accepted'] + delta['missing']
            print(f'  b{b}: played {sent[b].value:8.0f} datagrams/s; bridge '
                  f'{delta["frames"] / (tb - ta):6.1f} frames/s, missing {delta["missing"]} of '
                  f'{real} ({100 * delta["missing"] / max(real, 1):.3f} %), CPU '
                  f'{cpu[name]:3.0f} %')
        # a touch is answered by a moving command while it lasts (or one frame after)
        latencies = []
        touches = [t for t in touches if t0_wall <= t <= t0_wall + wall - TOUCH_S - 0.1]
        for touched in touches:
            later = [t for t, moving in arrivals if moving and touched <= t
                     <= touched + TOUCH_S + 1.0 / args.rate_hz]
            if later:
                latencies.append(later[0] - touched)
        print(f'  reflex_mixer: {commands / wall:6.1f} commands/s, CPU '
              f'{cpu["reflex_mixer"]:3.0f} %')
        if latencies:
            ms = 1000 * np.array(latencies)
            print(f'  touch to command ({len(ms)} of {len(touches)} touches answered): p50 '
                  f'{np.percentile(ms, 50):.2f} ms, p99 {np.percentile(ms, 99):.2f} ms, max '
                  f'{ms.max():.2f} ms')
        else:
            print(f'  touch to command: none of {len(touches)} touches answered')
        print(f'  all nodes: {sum(cpu.values()) / 100:.2f} cores; the four players '
              f'{players_cpu:.2f} cores')
        bringup.check_alive()
    finally:
        for player in players:
            if player.is_alive():
                player.terminate()
        client.close()
        bringup.stop()


if __name__ == '__main__':
    main()
