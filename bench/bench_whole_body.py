#!/usr/bin/env python3
"""
Benchmark (issue #38): a whole-body skin at 1 kHz through one reflex path, version 1 and 2.

Per round and datagram version (``--versions``, taken in turn, ``--rounds`` times): kuka_sim
plays the skin from its own process (``--units`` units: the URDF's 15 and, beyond them,
``whole_body_units``' synthetic ones; version 2 in ``--sections`` section datagrams a
millisecond), the map server gives one tile of every unit at the start pose (the ideal
weights; a synthetic unit its twin's), and the reflex path takes the skin: the launch's
default (``reflex_path``, the bridge and the mixer in one process, one port) or, with
``--bridges 4``, four skin_bridge processes (one section each, its own port) and a
reflex_mixer. A listener process takes every proximity frame and every command as they
arrive. Printed per run: the samples the bridges lost (missing) and dropped, the reflex
path's CPU (the process; with four bridges, the bridges' and the mixer's sum) idle and
while a unit is touched (and the map server's idle), how many touched frames got a
nonzero command before the next frame (at the listener, and by the publishers' source
stamps: sent before the next frame was sent), the first touched frame to the first
nonzero command, and how many nonzero commands came. ``--skin-topic-decimation N``: the
reflex path's bridge publishes the skin topics every Nth frame (the frames the listener
sees); its mixer is still handed the newest frame of every read.
``--nice N``: the reflex path's processes (and the listener, where the robot's driver
would be) at that nice, the sim at 0, as a robot's computer would favour its reflex.

    .venv/bin/python bench/bench_whole_body.py [--units 1260] [--sections 4]
        [--versions 1 2] [--rounds 1] [--seconds 10] [--touch-s 0.5] [--bridges 1]
        [--skin-topic-decimation 1] [--nice 0] [--receive-buffer-bytes 4194304]
"""

import argparse
import multiprocessing
import os
from pathlib import Path
import tempfile
import time

from bench_sim_bridge import cpu_seconds
from bench_touch import analyse, bridge_counts, end_listener, listen
from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from skin_reflex.bringup.domains import next_domain_id
from skin_reflex.bringup.processes import Bringup
from skin_reflex.clients.graph_client import GraphClient
from skin_reflex.core.compare import ideal_lateral
from skin_reflex.core.frame_assembly import BAD
from skin_reflex.core.robot_model import RobotModel
from skin_reflex.core.smmap import SensoryMotorMap, Tile
from skin_reflex.ros import messages
from skin_reflex.ros.paths import default_urdf
from skin_reflex.wire.touch import touch_yaml
from std_msgs.msg import String
from std_srvs.srv import Trigger

POSE = [0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0]
TWIN_OF = 11       # the touched unit: the URDF's unit 11, or the first synthetic one on it


def whole_body_map(path, units):
    """One tile at POSE: the URDF units' ideal weights, each synthetic unit its twin's."""
    truth = RobotModel(Path(default_urdf()).read_text())
    jacobian, _ = truth.unit_readings(truth.joint_names, np.array(POSE))
    lateral = np.array([ideal_lateral(c) for c in jacobian])
    real = len(truth.su_ids)
    twins = np.arange(units - real) % real
    smmap = SensoryMotorMap()
    smmap.add(Tile(tuple(truth.su_ids) + tuple(range(max(truth.su_ids) + 1, units + 1)),
                   truth.joint_names, np.array(POSE), np.vstack([lateral, lateral[twins]]),
                   method='regression'))
    smmap.save(path)
    return real


def run(args, version, work):
    domain = next_domain_id()
    bringup = Bringup(domain, tempfile.mkdtemp(dir=work))
    real = whole_body_map(Path(work) / 'map.yaml', args.units)
    ports = [47000 + 10 * (domain % 100) + k for k in range(args.bridges)]
    sim = {'initial_positions': POSE, 'datagram_version': version,
           'skin_ports' if args.bridges > 1 else 'skin_port':
               ports if args.bridges > 1 else ports[0]}
    if args.units > real:
        sim.update(whole_body_units=args.units,
                   skin_sections=args.sections if args.bridges == 1 else 1)
    unit = TWIN_OF if args.units <= real else real + TWIN_OF
    bringup.start('kuka_sim', **sim)
    if args.bridges == 1:
        path = [bringup.start('reflex_path', listen_port=ports[0], reaction='lateral_eq8',
                              skin_topic_decimation=args.skin_topic_decimation,
                              nice=args.nice, receive_buffer_bytes=args.receive_buffer_bytes)]
    else:
        path = [bringup.start('skin_bridge', name=f'skin_bridge_s{k}', branch=f's{k}',
                              listen_port=port, nice=args.nice,
                              receive_buffer_bytes=args.receive_buffer_bytes)
                for k, port in enumerate(ports)]
        path.append(bringup.start('reflex_mixer', reaction='lateral_eq8', nice=args.nice))
    map_server = bringup.start('map_server', map_file=str(Path(work) / 'map.yaml'),
                               tile_source='explored')
    client = GraphClient(env_domain_id=domain)
    client.subscribe(DiagnosticArray, messages.DIAGNOSTICS)
    touch_pub = client.node.create_publisher(String, '/kuka_sim/touch', 10)
    try:
        client.wait(lambda: f'{args.units} skin units' in path[-1].output(), 120.0,
                    'the mixer to know every unit')
        client.wait(lambda: touch_pub.get_subscription_count() > 0, 30.0, 'kuka_sim')
        ready, stop = multiprocessing.Event(), multiprocessing.Event()
        out = multiprocessing.Queue()
        listener = multiprocessing.Process(target=listen, args=(domain, ready, stop, out,
                                                                (args.nice, 0), unit),
                                           daemon=True)
        listener.start()
        ready.wait(60.0)
        client.spin_for(2.0)
        counts0 = {name: bridge_counts(client, name) for name in bridge_names(args)}
        pids = [node.process.pid for node in path]
        cpu0, wall0 = sum(cpu_seconds(p) for p in pids), time.monotonic()
        map_cpu0 = cpu_seconds(map_server.process.pid)
        client.spin_for(args.seconds)
        idle = 100 * (sum(cpu_seconds(p) for p in pids) - cpu0) / (time.monotonic() - wall0)
        map_idle = 100 * (cpu_seconds(map_server.process.pid) - map_cpu0) / (
            time.monotonic() - wall0)
        cpu0, wall0 = sum(cpu_seconds(p) for p in pids), time.monotonic()
        touch_pub.publish(String(data=touch_yaml([unit], distance_mm=1.0,
                                                 duration_s=args.touch_s)))
        client.spin_for(args.touch_s)
        touched = 100 * (sum(cpu_seconds(p) for p in pids) - cpu0) / (time.monotonic() - wall0)
        client.spin_for(args.touch_s + 1.0)
        stop.set()
        figures = analyse(out.get(timeout=60.0))
        end_listener(listener)
        client.call(Trigger, '/kuka_sim/release_touch')
        lost, dropped, accepted = 0, 0, 0
        for name in bridge_names(args):
            after = bridge_counts(client, name)
            lost += after.get('missing', 0) - counts0[name].get('missing', 0)
            dropped += sum(after.get(k, 0) - counts0[name].get(k, 0) for k in BAD)
            accepted += after.get('accepted', 0) - counts0[name].get('accepted', 0)
        bringup.check_alive()
    finally:
        client.close()
        bringup.stop()
    layout = 'reflex_path' if args.bridges == 1 else f'{args.bridges} bridges + reflex_mixer'
    if args.nice:
        layout += f', nice {args.nice}'
    if args.receive_buffer_bytes != 4 * 1024 * 1024:
        layout += f', a socket buffer of {args.receive_buffer_bytes} bytes asked'
    if args.skin_topic_decimation > 1:
        layout += f', /skin/* every {args.skin_topic_decimation}th frame'
    shape = (f'{args.sections if args.units > 15 else 1} sections' if args.bridges == 1
             else '1 section a bridge') \
        if version == 2 else 'one datagram a unit'
    answered = (f'{figures["commanded"]} of {figures["touched"]} touched frames commanded '
                f'before the next ({100 * figures["commanded"] / figures["touched"]:.1f} %; '
                f'by the source stamps, {100 * figures["sent_own"] / figures["touched"]:.1f} % '
                'sent a command before the next frame was sent), first command '
                f'{figures["first_ms"]:.2f} ms after the first touched frame, '
                f'{figures["moving_commands"]} nonzero commands'
                if figures else 'no touched frame reached the listener')
    print(f'{args.units} units, version {version} ({shape}), {layout}: {accepted} samples '
          f'accepted, {lost} missing, {dropped} dropped; CPU idle {idle:.0f} %, touched '
          f'{touched:.0f} % of a core (the map server idle {map_idle:.0f} %); {answered}',
          flush=True)


def bridge_names(args):
    return ['skin_bridge'] if args.bridges == 1 else [
        f'skin_bridge_s{k}' for k in range(args.bridges)]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--units', type=int, default=1260)
    parser.add_argument('--sections', type=int, default=4)
    parser.add_argument('--versions', type=int, nargs='+', default=[1, 2])
    parser.add_argument('--rounds', type=int, default=1)
    parser.add_argument('--seconds', type=float, default=10.0, help='idle, measured')
    parser.add_argument('--touch-s', type=float, default=0.5)
    parser.add_argument('--bridges', type=int, default=1, choices=(1, 2, 4))
    parser.add_argument('--receive-buffer-bytes', type=int, default=4 * 1024 * 1024,
                        help="the bridges' socket buffer asked (net.core.rmem_max caps it)")
    parser.add_argument('--nice', type=int, default=0,
                        help="the reflex path's (and the listener's) nice; the sim keeps 0")
    parser.add_argument('--skin-topic-decimation', type=int, default=1,
                        help="reflex_path's bridge publishes /skin/* every Nth frame")
    args = parser.parse_args()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    work = tempfile.mkdtemp(prefix='bench_whole_body_')
    for _ in range(args.rounds):
        for version in args.versions:
            run(args, version, work)


if __name__ == '__main__':
    main()
