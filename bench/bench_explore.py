#!/usr/bin/env python3
"""
Benchmark: explorations over DDS on the running system, judged against the URDF.

Starts the default system (free-running sim), explores its current pose ``--tries``
times (``--simultaneous``: every joint at once, the regression's; else the paper's
sequential eq. 6) and prints each tile's Jacobian error, sign agreement and mean
abs(w - w*) against the URDF (``core.compare``), its sim time, the patterns the
explorer played again because it fell behind the arm (``max_command_gap_s``), and those
after which a joint did not come back to the pose (``return_tolerance_rad``), with how
far from it they ended; at the end, the commands that kuka_sim found beyond a limit of the
arm's (its /diagnostics).
``--second-system`` runs a second complete system in another domain that explores
alike at the same time (its own figures printed too); ``--busy`` adds a busy loop.

    .venv/bin/python bench/bench_explore.py [--tries 10] [--simultaneous]
        [--second-system] [--busy]
"""

import argparse
import multiprocessing
import os
import re
import subprocess
import sys
import tempfile

import numpy as np
from skin_reflex.bringup.domains import next_domain_id
from skin_reflex.bringup.processes import Bringup, start_system
from skin_reflex.clients.graph_client import GraphClient
from skin_reflex.core.compare import compare_tile
from skin_reflex.core.smmap import SensoryMotorMap
from skin_reflex.demo.real_arm import SimLimitCounts
from skin_reflex.ros.parameters.schema import SKIN_PORT_BASE
from skin_reflex.ros.paths import default_urdf
from skin_reflex.sim.kinematics import Kinematics
from std_srvs.srv import Trigger

REPLAYED = 'the explorer fell behind the arm'
NOT_BACK = re.compile(r'did not come back to the pose within \S+ rad \(ended ([0-9.]+) rad')


def explore_many(name, domain, work, tries, simultaneous):
    """Start a system in ``domain``, explore ``tries`` times; print each tile's figures."""
    map_file = os.path.join(work, f'{name}.yaml')
    bringup = start_system(Bringup(domain, os.path.join(work, name)), SKIN_PORT_BASE + domain,
                           map_file=map_file,
                           weight_method='regression' if simultaneous else None,
                           excitation='simultaneous' if simultaneous else None)
    client = GraphClient(env_domain_id=domain)
    limits = SimLimitCounts(client)
    kinematics = Kinematics(default_urdf())
    errors = []
    try:
        explorer = bringup.nodes['pose_explorer']
        for k in range(1, tries + 1):
            start = len(explorer.output())
            answer = client.call(Trigger, '/pose_explorer/explore', timeout_s=600.0)
            said = explorer.output()[start:]
            replayed = said.count(REPLAYED)
            # each such pattern's warning (an abort's message says the last one again)
            ended = [float(m) for m in NOT_BACK.findall(''.join(
                line for line in said.splitlines(True) if 'WARN' in line))]
            not_back = (f'{len(ended)} not back to the pose (ended '
                        f'{", ".join(f"{e:.4f}" for e in ended)} rad from it)'
                        if ended else '0 not back to the pose')
            if not answer.success:
                print(f'{name} {k}: {answer.message} ({replayed} played again, {not_back})',
                      flush=True)
                continue
            tile = SensoryMotorMap.load(map_file).tiles[-1]
            pose = tile.pose_by_name()
            truth = kinematics.tile_truth(pose, tile.su_ids, list(pose))
            figures = compare_tile(tile.lateral, truth, tile.jacobian)
            errors.append(figures['jacobian_error'])
            print(f'{name} {k}: {tile.method}, {tile.duration_s:.2f} s of sim time, Jacobian '
                  f'error {figures["jacobian_error"]:.2%}, sign {figures["sign_agreement"]:.1%}, '
                  f'mean abs(w - w*) {figures["mean_abs_err"]:.4f}, {replayed} patterns played '
                  f'again, {not_back}', flush=True)
        if errors:
            print(f'{name}: {len(errors)} of {tries} tiles, Jacobian error median '
                  f'{np.median(errors):.2%}, max {np.max(errors):.2%}', flush=True)
        client.wait(lambda: limits.counts() is not None, 10.0, "kuka_sim's diagnostics")
        print(f'{name}: commands beyond a limit (kuka_sim) {limits.counts()}', flush=True)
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
