#!/usr/bin/env python3
"""
Benchmark: explorations over DDS on the running system, judged against the URDF.

Starts the default system (free-running sim), explores its current pose ``--tries``
times (``--simultaneous``: every joint at once, the regression's; else the paper's
sequential eq. 6) and prints each tile's Jacobian error, sign agreement and mean
abs(w - w*) against the URDF (``core.compare``), its sim time and the patterns the
explorer played again because it fell behind the arm (``max_command_gap_s``).
``--second-system`` runs a second complete system in another domain that explores
alike at the same time (its own figures printed too); ``--busy`` adds a busy loop.

    .venv/bin/python bench/bench_explore.py [--tries 10] [--simultaneous]
        [--second-system] [--busy]
"""

import argparse
import multiprocessing
import os
import subprocess
import sys
import tempfile

import numpy as np
from skin_reflex.bringup.domains import next_domain_id
from skin_reflex.bringup.processes import Bringup, start_system
from skin_reflex.clients.graph_client import GraphClient
from skin_reflex.core.compare import compare_tile
from skin_reflex.core.smmap import SensoryMotorMap
from skin_reflex.ros.parameters.schema import SKIN_PORT_BASE
from skin_reflex.ros.paths import default_urdf
from skin_reflex.sim.kinematics import Kinematics
from std_srvs.srv import Trigger

REPLAYED = 'the explorer fell behind the arm'


def explore_many(name, domain, work, tries, simultaneous):
    """Start a system in ``domain``, explore ``tries`` times; print each tile's figures."""
    map_file = os.path.join(work, f'{name}.yaml')
    bringup = start_system(Bringup(domain, os.path.join(work, name)), SKIN_PORT_BASE + domain,
                           map_file=map_file,
                           weight_method='regression' if simultaneous else None,
                           excitation='simultaneous' if simultaneous else None)
    client = GraphClient(env_domain_id=domain)
    kinematics = Kinematics(default_urdf())
    errors = []
    try:
        explorer = bringup.nodes['pose_explorer']
        for k in range(1, tries + 1):
            start = len(explorer.output())
            answer = client.call(Trigger, '/pose_explorer/explore', timeout_s=600.0)
            replayed = explorer.output()[start:].count(REPLAYED)
            if not answer.success:
                print(f'{name} {k}: {answer.message} ({replayed} played again)', flush=True)
                continue
            tile = SensoryMotorMap.load(map_file).tiles[-1]
            pose = tile.pose_by_name()
            truth = kinematics.tile_truth(pose, tile.su_ids, list(pose))
            figures = compare_tile(tile.lateral, truth, tile.jacobian)
            errors.append(figures['jacobian_error'])
            print(f'{name} {k}: {tile.method}, {tile.duration_s:.2f} s of sim time, Jacobian '
                  f'error {figures["jacobian_error"]:.2%}, sign {figures["sign_agreement"]:.1%}, '
                  f'mean abs(w - w*) {figures["mean_abs_err"]:.4f}, {replayed} patterns played '
                  'again', flush=True)
        if errors:
            print(f'{name}: {len(errors)} of {tries} tiles, Jacobian error median '
                  f'{np.median(errors):.2%}, max {np.max(errors):.2%}', flush=True)
        bringup.check_alive()
    finally:
        kinematics.close()
        client.close()
        bringup.stop()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--tries', type=int, default=10)
    parser.add_argument('--simultaneous', action='store_true')
    parser.add_argument('--second-system', action='store_true')
    parser.add_argument('--busy', action='store_true', help='a busy loop beside the systems')
    args = parser.parse_args()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    domain = next_domain_id()   # held against every other run, as the tests' are
    work = tempfile.mkdtemp(prefix='bench_explore_')
    busy = (subprocess.Popen([sys.executable, '-c', 'while True: pass'])
            if args.busy else None)
    second = None
    if args.second_system:
        second = multiprocessing.get_context('spawn').Process(
            target=explore_many, args=('b', next_domain_id(), work, args.tries, args.simultaneous))
        second.start()
    try:
        explore_many('a', domain, work, args.tries, args.simultaneous)
        if second is not None:
            second.join()
    finally:
        if second is not None and second.is_alive():
            second.terminate()
        if busy is not None:
            busy.kill()


if __name__ == '__main__':
    main()
