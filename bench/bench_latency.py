#!/usr/bin/env python3
"""
Benchmark: touch to command over DDS, through the real reflex_mixer process.

This process plays the skin bridge and the map server: it publishes the unit list, a
tile of ``--units`` x ``--joints`` weights and its info, and proximity frames at
``--rate`` Hz of wall time, touching one unit for 50 frames, then none for 50. A second
process subscribes the mixer's commands. The mixer reacts proportionally here, and each
touched frame has ticks of its own, so the size of a command tells which frame it
answers; the latency is the time from a frame's publication to its command's arrival at
a listener that waits on it (both on this machine's monotonic clock). Prints p50, p99
and max of the frames that got a command of their own, the share of touched frames
commanded within 1 ms, and the share commanded at all (the mixer reacts to the newest
of the frames that wait for it: an older one waiting beside it gets no command). ``--nice``
and ``--realtime-priority`` set the mixer's ``nice`` and ``realtime_priority`` (0 and 0,
their defaults) and this process's and the listener's alike. With ``--markers`` the
listener reads the mixer's RViz markers too, as an RViz beside the robot would.

    .venv/bin/python bench/bench_latency.py [--frames 20000] [--units 15] [--joints 7]
        [--nice -10] [--realtime-priority 50] [--markers]
"""

import argparse
import multiprocessing
import os
import tempfile
import time

import numpy as np
from skin_reflex.bringup.domains import next_domain_id
from skin_reflex.bringup.processes import Bringup
from skin_reflex.clients.graph_client import GraphClient
from skin_reflex.core.reaction import (DEFAULT_PSI, PROXIMITY_FULL_SCALE_TICKS,
                                       PROXIMITY_THRESHOLD_TICKS)
from skin_reflex.ros import messages, scheduling
from skin_reflex.ros.messages import to_multiarray
from skin_reflex.ros.polling import PolledReader
from std_msgs.msg import Float32MultiArray, Float64MultiArray, String, UInt16MultiArray
from visualization_msgs.msg import MarkerArray
import yaml

WEIGHT = 0.1      # the touched unit's weight on the first joint: no clamping
# proportional: rho rises from 0 at the threshold to 1 at full scale
PROXIMITY_SPAN = PROXIMITY_FULL_SCALE_TICKS - PROXIMITY_THRESHOLD_TICKS


def listen(domain, ready, stop, arrivals, schedule, markers=False):
    """Record when every nonzero command arrived (the middleware's stamp) until stop."""
    client = GraphClient('latency_listener', env_domain_id=domain)
    reader = PolledReader(client.node, 'commands')
    # a deep queue: the listener's own pace does not matter, the arrival stamp does
    commands = reader.subscribe(Float64MultiArray, messages.COMMANDS, messages.RECORDING)
    # as RViz would, with the mixer's markers shown
    marker_sub = reader.subscribe(MarkerArray, messages.MARKERS, 10) if markers else None
    # where the robot's driver would listen: scheduled as the mixer is
    scheduling.apply(*schedule, client.node.get_logger())
    times = []
    ready.set()
    while not stop.is_set():
        # woken as a command arrives: the time it is taken is its arrival (the system
        # clock of the middleware's own stamps drifts from the monotonic one here)
        if commands.wait(0.05):
            now = time.monotonic()
            times += [(now, msg.data[0]) for msg in commands.take_all() if any(msg.data)]
        if marker_sub is not None:
            marker_sub.take_all()
    reader.close()
    client.close()
    arrivals.put(times)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--frames', type=int, default=20000)
    parser.add_argument('--units', type=int, default=15)
    parser.add_argument('--joints', type=int, default=7)
    parser.add_argument('--rate', type=float, default=1000.0)
    parser.add_argument('--markers', action='store_true',
                        help="the listener also reads the mixer's RViz markers, as RViz would")
    scheduling.add_arguments(parser, "the nodes' and the listener's")
    args = parser.parse_args()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    domain = next_domain_id()   # held against every other run, as the tests' are
    joints = [f'j{k}' for k in range(1, args.joints + 1)]
    units = list(range(1, args.units + 1))
    bringup = Bringup(domain, tempfile.mkdtemp(prefix='bench_latency_'))
    # proportional: the command's size tells which frame it answers (each touched frame
    # has ticks of its own, 400 + its number modulo 599)
    mixer = bringup.start('reflex_mixer', use_sim_time=False, joints=joints,
                          modalities=['proximity'], stale_timeout_s=0.5, tile_timeout_s=5.0,
                          proximity_mode='proportional',
                          nice=args.nice, realtime_priority=args.realtime_priority)
    ready, stop = multiprocessing.Event(), multiprocessing.Event()
    arrivals = multiprocessing.Queue()
    listener = multiprocessing.Process(target=listen, args=(
        domain, ready, stop, arrivals, (args.nice, args.realtime_priority), args.markers))
    listener.start()
    client = GraphClient('latency_skin', env_domain_id=domain)
    node = client.node
    units_pub = node.create_publisher(UInt16MultiArray, messages.SKIN_UNITS, messages.LATCHED)
    # the map server's part: the mixer takes tiles from a node of that name only
    map_server = client.named_node('map_server')
    tile_pub = map_server.create_publisher(Float32MultiArray, messages.ACTIVE_TILE,
                                           messages.LATCHED)
    info_pub = map_server.create_publisher(String, messages.ACTIVE_TILE_INFO, messages.LATCHED)
    prox_pub = node.create_publisher(Float32MultiArray, messages.SKIN_PROXIMITY,
                                     messages.RELIABLE)
    # this process stands where the bridge would: scheduled as the mixer is
    scheduling.apply(args.nice, args.realtime_priority, node.get_logger())
    rng = np.random.default_rng(0)
    weights = rng.uniform(-0.2, 0.2, (args.units, args.joints))
    weights[0, 0] = WEIGHT
    tile = to_multiarray(weights, ('unit', 'dof'))
    info = String(data=yaml.safe_dump({'index': 0, 'distance': 0.0, 'su_ids': units,
                                       'dof_names': joints}))
    units_pub.publish(to_multiarray(np.array(units), ('unit',), UInt16MultiArray))
    untouched = to_multiarray(np.zeros(args.units), ('unit',))
    try:
        ready.wait(60.0)
        client.wait(lambda: prox_pub.get_subscription_count() > 0
                    and f'{args.units} skin units' in mixer.output(), 60.0, 'the mixer')
        tile_pub.publish(tile)
        info_pub.publish(info)
        client.spin_for(1.0)
        published = {}      # ticks -> [publication times]
        period = 1.0 / args.rate
        start = time.monotonic()
        for n in range(args.frames):
            ahead = start + n * period - time.monotonic()
            if ahead > 0:
                time.sleep(ahead)
            if n % 100 == 0:          # the map server refreshes the tile every 100 ms
                tile_pub.publish(tile)
            touch = (n // 50) % 2 == 1
            if touch:
                ticks = 400 + n % 599
                frame = to_multiarray(np.where(np.arange(args.units) == 0, float(ticks),
                                               0.0), ('unit',))
            t = time.monotonic()
            prox_pub.publish(frame if touch else untouched)
            if touch:
                published.setdefault(ticks, []).append(t)
        wall = time.monotonic() - start
        client.spin_for(1.0)
        stop.set()
        received = arrivals.get(timeout=30.0)
        listener.join()
    finally:
        client.close()
        bringup.stop()
    latencies = {}      # (ticks, publication) -> the first arrival of its command
    for arrival, value in received:
        ticks = int(round(PROXIMITY_THRESHOLD_TICKS + value / (DEFAULT_PSI * WEIGHT)
                          * PROXIMITY_SPAN))
        sent = [t for t in published.get(ticks, []) if t <= arrival]
        if sent and (ticks, sent[-1]) not in latencies:
            latencies[(ticks, sent[-1])] = arrival - sent[-1]
    lat = np.array(list(latencies.values())) * 1e3
    touched_count = sum(len(v) for v in published.values())
    print(f'{args.units} units x {args.joints} joints, {args.frames} frames in {wall:.1f} s '
          f'({args.frames / wall:.0f}/s), {touched_count} touched, {len(received)} nonzero '
          f'commands received')
    if lat.size:
        print(f'touch to command: p50 {np.percentile(lat, 50):.2f} ms, p99 '
              f'{np.percentile(lat, 99):.2f} ms, max {lat.max():.2f} ms; commanded within '
              f'1 ms: {100 * np.sum(lat <= 1.0) / touched_count:.1f} % of the touched '
              f'frames ({100 * np.mean(lat <= 1.0):.1f} % of those commanded); commanded '
              f'at all: {100 * len(lat) / touched_count:.1f} %')


if __name__ == '__main__':
    main()
