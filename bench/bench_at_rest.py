#!/usr/bin/env python3
"""
Benchmark (issue #33): at rest, the arm rests.

1. The sim's arm with zero commands, at random poses within the joint ranges (5-95 %
   of each), on the default robot and on a UFactory xArm 6 with a random skin
   (``sim.random_skin``), at the default ``max_force_scale``: how far any joint moves in
   ``--seconds`` of sim time, after a motion and a stop. The target: < 0.001 rad in 60 s.
2. The at-rest property on the mixer alone (``test/unit/test_at_rest.py``'s ``play``):
   ``--scripts`` random touch scripts of up to 20 s under each reaction, the wall time
   it takes and whether any script reacted 2 s after it came to rest.

    .venv/bin/python bench/bench_at_rest.py [--poses 20] [--seconds 60] [--scripts 2000]
"""

import argparse
import os
import sys
import tempfile
import time

import numpy as np
from skin_reflex.ros.paths import default_urdf
from skin_reflex.sim.random_skin import random_skin
from skin_reflex.sim.robot import rest_drift, SimulatedArm

HERE = os.path.dirname(os.path.abspath(__file__))


def drift_figures(urdf, poses, seconds, rng):
    arm = SimulatedArm(urdf)
    low, high, name = arm.lower_limits, arm.upper_limits, os.path.basename(urdf)
    arm.close()
    drifts = [rest_drift(urdf, low + (high - low) * rng.uniform(0.05, 0.95, len(low)), seconds,
                         moved_first=True) for _ in range(poses)]
    print(f'{name}: {poses} poses, {seconds:g} s at rest: the most a joint moved '
          f'{max(drifts):.2e} rad (median {np.median(drifts):.2e})', flush=True)


def property_figures(n_scripts):
    sys.path.insert(0, os.path.join(HERE, '..', 'test', 'unit'))
    import test_at_rest
    for reaction, share in (('lateral_eq8', 0.6), ('normal_dls', 0.4)):
        n = int(round(n_scripts * share))
        started = time.monotonic()
        _, rest_s, reacted_s, tail, _, _ = test_at_rest.play(n, 20.0, reaction, 1, 20.0)
        late = int(np.count_nonzero(reacted_s >= rest_s + test_at_rest.AT_REST_S))
        print(f'{reaction}: {n} scripts in {time.monotonic() - started:.1f} s, '
              f'{late} reacting {test_at_rest.AT_REST_S:g} s after rest, the largest command '
              f'once all rested {tail:g} rad/s', flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--poses', type=int, default=20)
    parser.add_argument('--seconds', type=float, default=60.0)
    parser.add_argument('--scripts', type=int, default=2000)
    parser.add_argument('--seed', type=int, default=1)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    with tempfile.TemporaryDirectory() as folder:
        xarm = os.path.join(folder, 'xarm6_skin.urdf')
        with open(os.path.join(HERE, '..', 'test', 'data', 'urdf', 'xarm6.urdf')) as f:
            text = f.read()
        with open(xarm, 'w') as f:
            f.write(random_skin(text, 15, rng)[0])
        for urdf in (str(default_urdf()), xarm):
            drift_figures(urdf, args.poses, args.seconds, rng)
    if args.scripts:
        property_figures(args.scripts)


if __name__ == '__main__':
    main()
