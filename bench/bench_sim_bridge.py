#!/usr/bin/env python3
"""
Benchmark: the sim's real-time factor and the bridge's sustained datagram rate and loss.

Runs the default system (kuka_sim, reflex_path: the skin bridge and the reflex mixer in
one process, map_server, pose_explorer; with ``--separate`` the bridge and the mixer as
two processes, skin_bridge and reflex_mixer) on an isolated ROS domain and measures it
in phases: ``idle`` (``--seconds`` of wall time, nothing moves); with ``--busy`` also
``exploring`` (one whole ~/explore of the current pose), ``reacting`` (unit 11 touched
for ``--seconds``: the mixer commands the arm at 1 kHz) and ``recording`` (``python -m
skin_reflex record``'s recorder, run in this process, takes every session topic into an
mcap bag for ``--seconds``). Per phase it prints sim seconds per wall second, unit
samples sent by the sim and received by the bridge per wall second (the bridge's
counters: a section datagram of N units is N samples), the loss (samples missing from
the units' sequence numbers, as the bridge counts them) and each process's CPU (Linux
/proc).

``--busy-loop`` adds a process spinning one core beside the system; ``--nice`` and
``--realtime-priority`` set every node's scheduling (their parameters; 0 and 0 by default);
``--datagram-version 1`` has the sim send version 1 datagrams (one a unit), not the
launch's version 2 (a section datagram a millisecond).

    .venv/bin/python bench/bench_sim_bridge.py [--seconds 20] [--busy] [--only-sim-bridge]
        [--separate] [--busy-loop] [--nice -10] [--realtime-priority 50]
        [--datagram-version 1]
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time

from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from skin_reflex.bringup.domains import next_domain_id
from skin_reflex.bringup.plan import system_nodes
from skin_reflex.bringup.processes import Bringup
from skin_reflex.clients import bag_session
from skin_reflex.clients.graph_client import GraphClient
from skin_reflex.core.frame_assembly import BAD
from skin_reflex.demo.trials import TOUCH
from skin_reflex.ros import scheduling
from skin_reflex.ros.messages import datagram_counters
from skin_reflex.ros.messages import stamp_to_s
from skin_reflex.wire.touch import touch_yaml
from std_msgs.msg import String
from std_srvs.srv import Trigger


def bridge_counters(msg):
    """Return the skin bridge's datagram counters of a /diagnostics message, or None."""
    return datagram_counters(msg).get('skin_bridge')


def next_bridge_counters(client, timeout_s=10.0):
    """Return the skin bridge's counters of its next /diagnostics (other nodes' come too)."""
    deadline = time.monotonic() + timeout_s
    while True:
        counters = bridge_counters(client.wait_for_message('/diagnostics', timeout_s))
        if counters is not None or time.monotonic() > deadline:
            return counters


def cpu_seconds(pid):
    """Return the CPU time (user + system, every thread) of a process, from /proc."""
    with open(f'/proc/{pid}/stat', encoding='ascii') as stream:
        fields = stream.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


class Phase:
    """Counters, clock and CPU times at the start of a phase; report() prints the figures."""

    def __init__(self, client, label, bringup):
        self.client, self.label, self.bringup = client, label, bringup
        self.c0 = next_bridge_counters(client)
        self.s0, self.t0 = stamp_to_s(client.latest['/clock'].clock), time.monotonic()
        self.cpu0 = self.cpu()

    def cpu(self):
        cpu = {name: cpu_seconds(node.process.pid) for name, node in self.bringup.nodes.items()}
        cpu['this process'] = cpu_seconds(os.getpid())
        return cpu

    def report(self):
        c1 = next_bridge_counters(self.client)
        s1, t1 = stamp_to_s(self.client.latest['/clock'].clock), time.monotonic()
        c0 = self.c0
        wall, sim = t1 - self.t0, s1 - self.s0
        received = c1['received'] - c0['received']
        dropped = sum(c1[k] - c0[k] for k in BAD)
        # loss from the gaps in the units' sequence numbers, counted by the bridge itself:
        # the clock and the counters are not read at the same instant, so sent - received
        # over a window is off by tens of milliseconds of traffic
        missing = c1['missing'] - c0['missing']
        sent = received + missing
        loss = missing / sent if sent else float('nan')
        print(f'--- {self.label}: {wall:.1f} s of wall time')
        print(f'real-time factor (sim s / wall s): {sim / wall:.3f}')
        print(f'unit samples sent by the sim: {sent / wall:.0f}/s of wall time '
              f'({sent / sim:.0f}/s of sim time)')
        print(f'samples missing (sequence gaps): {missing}')
        print(f'unit samples received by the bridge: {received / wall:.0f}/s, dropped as bad: '
              f'{dropped}')
        print(f'frames published: {(c1["frames"] - c0["frames"]) / wall:.0f}/s of wall time')
        print(f'loss: {100 * loss:.3f} % (target < 0.1 %)')
        cpu = self.cpu()
        print('CPU, % of one core: ' + ', '.join(
            f'{name} {100 * (cpu[name] - self.cpu0[name]) / wall:.0f}' for name in cpu),
            flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--seconds', type=float, default=20.0)
    parser.add_argument('--busy', action='store_true', help='also measure while exploring '
                        'and while reacting to a touch')
    parser.add_argument('--only-sim-bridge', action='store_true')
    parser.add_argument('--separate', action='store_true',
                        help='the skin bridge and the mixer as two processes (the launch '
                        "file's reflex_path:=false)")
    parser.add_argument('--busy-loop', action='store_true',
                        help='a process spinning one core beside the system')
    parser.add_argument('--datagram-version', type=int, choices=(1, 2),
                        help="kuka_sim's datagram_version (default: the launch's, 2)")
    scheduling.add_arguments(parser)
    args = parser.parse_args()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    domain = next_domain_id()   # held against every other run, as the tests' are
    work = tempfile.mkdtemp(prefix='bench_')
    bringup = Bringup(domain, work)
    schedule = {'nice': args.nice, 'realtime_priority': args.realtime_priority}
    executables = (['kuka_sim', 'skin_bridge'] if args.only_sim_bridge
                   else system_nodes(reflex_path=not args.separate))
    for name in executables:
        # the map in the bench's own folder, not the user's $ROS_HOME one
        own = {'map_file': os.path.join(work, 'map.yaml')} if name == 'map_server' else {}
        if name == 'kuka_sim' and args.datagram_version:
            own['datagram_version'] = args.datagram_version
        bringup.start(name, **schedule, **own)
    busy = (subprocess.Popen([sys.executable, '-c', 'while True: pass'])
            if args.busy_loop else None)
    client = GraphClient(env_domain_id=domain)
    client.subscribe(Clock, '/clock')
    client.subscribe(DiagnosticArray, '/diagnostics')
    print(f'executables running: {", ".join(bringup.nodes)}')
    try:
        client.wait(lambda: '/diagnostics' in client.latest and bridge_counters(
            client.latest['/diagnostics']) is not None, 60.0, 'the bridge')
        client.spin_for(3.0)   # settle: discovery done, every node up
        phase = Phase(client, 'idle', bringup)
        client.spin_for(args.seconds)
        phase.report()
        if args.busy and not args.only_sim_bridge:
            phase = Phase(client, 'exploring', bringup)
            answer = client.call(Trigger, '/pose_explorer/explore', timeout_s=300.0)
            phase.report()
            print(f'explorer: {answer.message}')
            touch = client.node.create_publisher(String, TOUCH, 10)
            phase = Phase(client, 'reacting (unit 11 touched)', bringup)
            touch.publish(String(data=touch_yaml([11], 1.0, args.seconds * 10)))
            client.spin_for(args.seconds)
            phase.report()
            phase = Phase(client, 'recording (every session topic into a bag, still '
                          'reacting)', bringup)
            counts = bag_session.record(client, os.path.join(work, 'bag'),
                                        duration_s=args.seconds)
            client.spin_for(1.5)   # not spun while recording: take its queued messages
            phase.report()
            print(f'recorded: {sum(counts.values())} messages, {counts}')
        bringup.check_alive()
    finally:
        if busy is not None:
            busy.kill()
        client.close()
        bringup.stop()


if __name__ == '__main__':
    main()
