#!/usr/bin/env python3
"""
Benchmark: the regression on records whose skin frames lag the joint states.

The explorer takes the skin frames as they arrive; on a busy machine a record's frames
begin up to a few hundred milliseconds before its first joint state (the skin bridge's
backlog). Records of the default arm at its key poses, explored in this process on the
pybullet sim with its sensor noise (``sim.in_process``), with a second more at rest
before them, so that a frame lagged by L is the one the sim sent L earlier. Per lag:
the lag the regression found, the worst unit's Jacobian error against the same record
unlagged (Frobenius, per unit, where the joint moves the unit), and the share of the
record's variance beyond its noise the fit leaves unexplained (``core.regression``):
the explorer plays a record again above its ``max_unexplained`` (0.25).

    .venv/bin/python bench/bench_lag.py [--lags-ms 0 100 350 450 600 800]
"""

import argparse
import time

import numpy as np
from skin_reflex.core.regression import MAX_LAG_S, regress_jacobians, regress_simultaneous
from skin_reflex.ros.parameters.tables import POSE_EXPLORER
from skin_reflex.ros.paths import default_urdf, share_path
from skin_reflex.sim.in_process import InProcessExplorer, RATE_HZ
from skin_reflex.wire.poses import load_poses

EXTRA_REST_S = 1.0      # at rest before each record: what its lagged frames begin with


def records(explorer, pose):
    """Yield (name, regression, t, q, accel) of each joint's record and the simultaneous."""
    for d in range(explorer.arm.n_joints):
        yield (f'joint {d + 1}', regress_jacobians,
               *explorer.joint_record(pose, d, EXTRA_REST_S))
    yield ('simultaneous', regress_simultaneous,
           *explorer.simultaneous_record(pose, EXTRA_REST_S))


def jacobian_error(jacobian, truth):
    """Return the worst unit's relative error where the truth is not zero."""
    norms = np.linalg.norm(truth, axis=(1, 2))
    moved = norms > 1e-3 * norms.max()
    return float(np.max(np.linalg.norm(jacobian - truth, axis=(1, 2))[moved] / norms[moved]))


def main():
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n')[0])
    parser.add_argument('--lags-ms', type=int, nargs='+', default=[0, 100, 350, 450, 600, 800])
    args = parser.parse_args()
    start = time.perf_counter()
    explorer = InProcessExplorer(default_urdf())
    names = explorer.arm.joint_names
    rows = {}
    skip = int(round(EXTRA_REST_S * RATE_HZ))
    try:
        for pose in load_poses(share_path('config', 'key_poses.yaml')):
            for name, regress, t, q, accel in records(explorer, [pose.get(j, 0.0)
                                                                 for j in names]):
                t, q, frames = t[skip:], q[skip:], accel[skip:]
                truth = regress(t, q, frames).jacobian
                kind = 'simultaneous' if name == 'simultaneous' else 'each joint in turn'
                for lag in args.lags_ms:
                    late = accel[skip - lag:len(accel) - lag]
                    result = regress(t, q, late)
                    row = rows.setdefault((kind, lag), {'found': [], 'err': [], 'share': []})
                    row['found'].append(1000 * result.lag_s)
                    row['err'].append(jacobian_error(result.jacobian, truth))
                    row['share'].append(result.unexplained)
    finally:
        explorer.close()
    max_unexplained = {row.name: row.default for row in POSE_EXPLORER}['max_unexplained']
    print(f'| record | frames late by | lag found (ms) | worst Jacobian error | '
          f'unexplained (min - max) | played again (over {max_unexplained:.0%}) |')
    print('|---|---|---|---|---|---|')
    for (kind, lag), row in rows.items():
        found, share = np.array(row['found']), np.array(row['share'])
        felt = share[np.isfinite(share)]
        spread = f'{felt.min():.3f} - {felt.max():.3f}' if len(felt) else '-'
        print(f'| {kind} | {lag} ms | {found.min():.0f} - {found.max():.0f} | '
              f'{100 * max(row["err"]):.1f} % | {spread} | '
              f'{np.count_nonzero(felt > max_unexplained)} of {len(share)} |')
    print(f'(the search reaches {1000 * MAX_LAG_S:.0f} ms; '
          f'{time.perf_counter() - start:.0f} s)')


if __name__ == '__main__':
    main()
