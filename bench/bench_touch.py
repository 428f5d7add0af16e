#!/usr/bin/env python3
"""
Benchmark: a touch on the whole running system, frame by frame, with other load beside it.

Starts the default system (four executables, the bridge and the mixer in one process,
``reflex_path``; with ``--separate`` in two), explores the current pose (one tile),
then touches unit 11 for ``--touch-s`` of sim time, ``--trials`` times. A listener
process takes every proximity frame and every command as they arrive; per trial it
prints the touched frames (unit 11 above the threshold), how many of them got a nonzero
command before the next frame came (at the listener, by its middleware's reception
stamps; and by the publishers' source stamps, how many the system sent a command for
before it sent the next frame), the
zero commands that fell between the first and the last nonzero one (a stutter), the
time from a touched frame's arrival to the next command's arrival (p50, p99, max) and
the mixer's stale-data warnings.
``--whole-body N`` gives the sim a whole-body skin of N units (``whole_body_units``, in
``--sections`` section datagrams; ``--datagram-version 1``: one a unit) and touches the
synthetic unit that rides on unit 11; it prints too the samples the bridge lost, the
first touched frame to the first command, and the reflex path's CPU idle and touched.
``--second-system`` runs a complete second system (the default one) in another domain
beside it; ``--busy`` adds a busy loop. ``--nice`` and ``--realtime-priority`` set the
nodes' ``nice`` and ``realtime_priority`` (0 and 0, their defaults) and the listener's
alike: it stands where the robot's driver would.

    .venv/bin/python bench/bench_touch.py [--trials 3] [--second-system] [--busy]
        [--separate] [--nice -10] [--realtime-priority 50]
"""

import argparse
import multiprocessing
import os
import subprocess
import sys
import tempfile
import threading
import time

from bench_sim_bridge import cpu_seconds
from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from skin_reflex.bringup.domains import next_domain_id
from skin_reflex.bringup.processes import Bringup, start_system
from skin_reflex.clients.graph_client import GraphClient
from skin_reflex.core.frame_assembly import BAD
from skin_reflex.core.reaction import PROXIMITY_THRESHOLD_TICKS
from skin_reflex.ros import messages, scheduling
from skin_reflex.ros.cdr import FixedLayout
from skin_reflex.ros.parameters.schema import SKIN_PORT_BASE
from skin_reflex.ros.polling import PolledReader
from skin_reflex.wire.touch import touch_yaml
from std_msgs.msg import Float32MultiArray, Float64MultiArray, String, UInt16MultiArray
from std_srvs.srv import Trigger

UNIT = 11


def listen(domain, ready, stop, out, schedule, unit=UNIT):
    """Record (arrival, touched?) of every proximity frame and (arrival, nonzero?) of commands."""
    client = GraphClient('touch_listener', env_domain_id=domain)
    # the unit list of the bridge that has the unit (a skin of branches: one each)
    lists = []
    client.subscribe(UInt16MultiArray, messages.SKIN_UNITS, messages.LATCHED,
                     on_message=lists.append)
    client.wait(lambda: any(unit in msg.data for msg in lists), 30.0, f'unit {unit} listed')
    msg = next(msg for msg in lists if unit in msg.data)
    units = [int(u) for u in msg.data]
    frames = messages.SkinFrameReader(len(units), msg.layout.dim[0].label)
    column = units.index(unit)
    reader = PolledReader(client.node, 'streams')
    prox = reader.subscribe(Float32MultiArray, messages.SKIN_PROXIMITY, messages.RECORDING,
                            raw=True)
    commands = reader.subscribe(Float64MultiArray, messages.COMMANDS, messages.RECORDING,
                                raw=True)
    command_layout = FixedLayout(Float64MultiArray(), {'data': ('<f8', 7)})
    events = []

    def read(sub, kind, flag):
        # each stream in a thread of its own that waits on it. A message's arrival is
        # when the listener's middleware received it (its reception stamp, on the clock
        # of the source stamps), not when this thread woke: the two threads share one
        # GIL, and a thread that wakes late takes a burst at once. The publisher's
        # source stamp says in which order the system sent them
        while not stop.is_set():
            if sub.wait(0.05):
                taken = sub.take_with_info()
                while taken is not None:
                    value = flag(taken[0])
                    info = taken[1]
                    if value is not None or kind == 'command':   # (another branch's frame)
                        events.append((info['received_timestamp'] * 1e-9, kind, value,
                                       info['source_timestamp']))
                    taken = sub.take_with_info()

    def touched(raw):
        values = frames.decode(raw, ('unit',))     # None: a frame of another bridge
        return None if values is None else bool(values[column] > PROXIMITY_THRESHOLD_TICKS)

    def moving(raw):
        fields = command_layout.decode(raw)
        return bool(np.any(fields['data'])) if fields is not None else None

    # where the robot's driver would listen: scheduled as the nodes are, or a busy
    # machine delays the listener rather than the reflex it measures
    scheduling.apply(*schedule, client.node.get_logger())
    threads = [threading.Thread(target=read, args=args) for args in (
        (prox, 'frame', touched), (commands, 'command', moving))]
    for thread in threads:
        thread.start()
    ready.set()
    for thread in threads:
        thread.join()
    events.sort(key=lambda event: event[0])
    # handed on before the client is closed: Fast DDS's participant deletion can hang
    # (eProsima/Fast-DDS#6513), and the parent ends this process then (end_listener)
    out.put(events)
    reader.close()
    client.close()


def end_listener(listener, timeout_s=10.0):
    """Wait for the listener process to end; kill it if its close hangs."""
    listener.join(timeout_s)
    if listener.is_alive():
        listener.kill()
        listener.join()


def bridge_counts(client, name='skin_bridge'):
    """Return a skin bridge's counters of its next /diagnostics."""
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        counters = messages.datagram_counters(
            client.wait_for_message(messages.DIAGNOSTICS, 10.0)).get(name)
        if counters:
            return counters
    return {}


def analyse(events):
    """Return the figures of one trial's events (reception time, kind, flag, source stamp)."""
    touched = [k for k, (_, kind, flag, _) in enumerate(events) if kind == 'frame' and flag]
    if not touched:
        return None
    moving = [k for k, (_, kind, flag, _) in enumerate(events) if kind == 'command' and flag]
    zeros = sum(1 for _, kind, flag, _ in events[moving[0]:moving[-1] + 1]
                if kind == 'command' and flag is False) if moving else 0
    # the time from each touched frame to the next nonzero command, whenever it came
    delays = []
    for k in touched:
        later = [t for t, kind, flag, _ in events[k + 1:] if kind == 'command' and flag]
        if later:
            delays.append(later[0] - events[k][0])
    delays = np.array(delays) * 1e3
    # in the order the listener got them, and in the order the publishers sent them (by
    # their source stamps, one clock for every process on this machine): the second tells
    # a frame superseded by a newer one (no command of its own) from one whose command
    # only reached the listener late
    sent = sorted(events, key=lambda event: (event[3], event[1]))
    first = [t for t, kind, flag, _ in events[touched[0]:] if kind == 'command' and flag]
    return {'touched': len(touched), 'commanded': answered_before_next(events),
            'moving_commands': len(moving),
            'first_ms': (first[0] - events[touched[0]][0]) * 1e3 if first else np.nan,
            'zeros_between': zeros, 'sent_own': answered_before_next(sent),
            'p50_ms': np.percentile(delays, 50) if delays.size else np.nan,
            'p99_ms': np.percentile(delays, 99) if delays.size else np.nan,
            'max_ms': delays.max() if delays.size else np.nan}


def answered_before_next(events):
    """Return how many touched frames of events have a nonzero command before the next frame."""
    count = 0
    for k, (_, kind, flag, _) in enumerate(events):
        if kind == 'frame' and flag:
            for _, later_kind, later_flag, _ in events[k + 1:]:
                if later_kind == 'frame':
                    break
                if later_kind == 'command' and later_flag:
                    count += 1
                    break
    return count


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--trials', type=int, default=3)
    parser.add_argument('--touch-s', type=float, default=0.5)
    parser.add_argument('--second-system', action='store_true')
    parser.add_argument('--busy', action='store_true', help='a busy loop beside the system')
    parser.add_argument('--separate', action='store_true',
                        help='the skin bridge and the mixer as two processes')
    parser.add_argument('--whole-body', type=int, default=0, metavar='N',
                        help="a whole-body skin of N units (kuka_sim's whole_body_units)")
    parser.add_argument('--sections', type=int, default=4,
                        help='with --whole-body: section datagrams a sample')
    parser.add_argument('--datagram-version', type=int, default=2, choices=(1, 2))
    scheduling.add_arguments(parser, "the nodes' and the listener's")
    args = parser.parse_args()
    sim_params = {'datagram_version': args.datagram_version}
    unit = UNIT
    if args.whole_body:
        sim_params.update(whole_body_units=args.whole_body, skin_sections=args.sections)
        unit = 16 + (UNIT - 1)        # the synthetic unit that rides on unit 11
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    domain = next_domain_id()   # held against every other run, as the tests' are
    work = tempfile.mkdtemp(prefix='bench_touch_')
    bringup = start_system(Bringup(domain, os.path.join(work, 'a')), SKIN_PORT_BASE + domain,
                           map_file=os.path.join(work, 'a.yaml'),
                           reflex_path=not args.separate,
                           scheduling=(args.nice, args.realtime_priority),
                           sim_params=sim_params)
    others = []
    if args.second_system:
        others.append(start_system(Bringup(domain + 50, os.path.join(work, 'b')),
                                   SKIN_PORT_BASE + domain + 50,
                                   map_file=os.path.join(work, 'b.yaml')))
    busy = (subprocess.Popen([sys.executable, '-c', 'while True: pass'])
            if args.busy else None)
    client = GraphClient(env_domain_id=domain)
    mixer_log = bringup.nodes['reflex_mixer' if args.separate else 'reflex_path']
    bridge_pid = bringup.nodes['skin_bridge' if args.separate else 'reflex_path'].process.pid
    client.subscribe(DiagnosticArray, messages.DIAGNOSTICS)
    try:
        answer = client.call(Trigger, '/pose_explorer/explore', timeout_s=600.0)
        print(f'explore: {answer.message.splitlines()[0]}', flush=True)
        client.spin_for(2.0)
        lost0 = bridge_counts(client)
        cpu0, wall0 = cpu_seconds(bridge_pid), time.monotonic()
        client.spin_for(5.0)
        print(f'idle: the reflex path process (pid {bridge_pid}) '
              f'{100 * (cpu_seconds(bridge_pid) - cpu0) / (time.monotonic() - wall0):.0f} % '
              'of a core', flush=True)
        touch_pub = client.node.create_publisher(String, '/kuka_sim/touch', 10)
        client.wait(lambda: touch_pub.get_subscription_count() > 0, 30.0, 'kuka_sim')
        for trial in range(1, args.trials + 1):
            ready, stop, out = (multiprocessing.Event(), multiprocessing.Event(),
                                multiprocessing.Queue())
            listener = multiprocessing.Process(target=listen, args=(
                domain, ready, stop, out, (args.nice, args.realtime_priority), unit),
                daemon=True)
            listener.start()
            ready.wait(60.0)
            client.spin_for(1.0)
            warnings0 = mixer_log.output().count('old: zero velocity')
            cpu0, wall0 = cpu_seconds(bridge_pid), time.monotonic()
            touch_pub.publish(String(data=touch_yaml([unit], distance_mm=1.0,
                                                     duration_s=args.touch_s)))
            client.spin_for(args.touch_s)
            touched_cpu = 100 * (cpu_seconds(bridge_pid) - cpu0) / (time.monotonic() - wall0)
            client.spin_for(2.0 * args.touch_s + 2.0)
            stop.set()
            events = out.get(timeout=60.0)
            end_listener(listener)
            figures = analyse(events)
            warnings = mixer_log.output().count('old: zero velocity') - warnings0
            if figures is None:
                print(f'trial {trial}: no touched frame arrived', flush=True)
                continue
            print(f'trial {trial}: {figures["touched"]} touched frames, '
                  f'{figures["commanded"]} commanded before the next frame '
                  f'({100 * figures["commanded"] / figures["touched"]:.1f} %; '
                  f'{100 * figures["sent_own"] / figures["touched"]:.1f} % sent a command '
                  'before the next frame was sent), '
                  f'{figures["zeros_between"]} zero commands between the nonzero ones, '
                  f'frame to next command p50 {figures["p50_ms"]:.2f} ms, p99 '
                  f'{figures["p99_ms"]:.2f} ms, max {figures["max_ms"]:.2f} ms; first '
                  f'touched frame to first command {figures["first_ms"]:.2f} ms; '
                  f'{warnings} stale-data warnings; the reflex path process '
                  f'{touched_cpu:.0f} % of a core while touched', flush=True)
            client.call(Trigger, '/kuka_sim/release_touch')
            client.spin_for(2.0)
        lost = {k: v - lost0.get(k, 0) for k, v in bridge_counts(client).items()}
        print(f'the bridge over the trials: {lost.get("accepted", 0)} unit samples accepted, '
              f'{lost.get("missing", 0)} missing, '
              f'{sum(lost.get(k, 0) for k in BAD)} dropped', flush=True)
        bringup.check_alive()
    finally:
        if busy is not None:
            busy.kill()
        client.close()
        for other in others:
            other.stop()
        bringup.stop()


if __name__ == '__main__':
    main()
