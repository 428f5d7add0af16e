#!/usr/bin/env python3
"""
Benchmark (issue #37): the reflex a real arm accepts, at random poses over the whole ranges.

Random skins (``sim.random_skin``, 15 units) on the KUKA LBR iiwa and on a UFactory
xArm 6; random poses uniform over each joint's whole range; every (pose, unit) whose
joints can move it along its normal (reach >= 0.1, ``core.compare.normal_reach``) is
touched for 0.5 s (rho = psi = 0.4) on the unit's true Jacobian at that pose, as the
mixer's 1 kHz loop commands it, the joints integrating the command (1 ms steps):

- ``bounded``: ``core.bounded_command`` (the box of the joints' positions, normal_command,
  the ramp at the acceleration limit), then the touch's end ramped down;
- ``unbounded``: the normal_dls command as it was before the issue (no bounds, no ramp,
  the velocity clamp alone).

Per arm and way: the share of touches in which a command moves a joint toward its bound
inside the margin (0.1 rad), the share in which a joint passes its bound, the largest
step between two commands (rad/s, against the acceleration limit times 1 ms), and the
motion along the normal once ramped (the command at 0.1 s): the median of what was asked,
and the share of (unit, pose) with reach >= 0.5, and no bound active (the steady command
strictly inside the box of position and velocity bounds), whose normal fraction is at
least 0.95 of its reach (the damping near a singular pose is not a bound).

    .venv/bin/python bench/bench_real_arm.py [--poses 200] [--seed 1]
"""

import argparse
import os
import time

import numpy as np
from skin_reflex.core import bounded_command as bc, reaction
from skin_reflex.core.compare import normal_fraction, normal_reach
from skin_reflex.core.robot_model import RobotModel
from skin_reflex.sim.random_skin import random_skin
from skin_reflex.wire.joint_limits import joint_limits, urdf_limits
from skin_reflex.wire.skin_urdf import strip_skin

HERE = os.path.dirname(os.path.abspath(__file__))
ROBOTS = {'KUKA LBR iiwa': os.path.join(HERE, '..', 'urdf', 'kuka_lbr_skin.urdf'),
          'UFactory xArm 6': os.path.join(HERE, '..', 'test', 'data', 'urdf', 'xarm6.urdf')}
ACCELERATION = 10.0        # rad/s^2, every joint (the installed KUKA file's)
MAX_VELOCITY = 0.5         # rad/s, the mixer's default cap
MARGIN = 0.1
PSI = reaction.DEFAULT_PSI
TOUCH_S, STEADY_S, DT = 0.5, 0.1, 0.001


def touch(c, q0, limits, bounded):
    """
    Return what one touch did: (toward, past, step, steady, free).

    Whether a command moved a joint toward a bound inside the margin, whether a joint
    passed a bound, the largest step between commands, the command at STEADY_S, and
    whether that one is inside its box (no bound of position or velocity active).
    """
    q = q0.copy()
    ramp = bc.Ramp(limits.acceleration, limits.jerk)
    last = np.zeros(len(q))
    toward = past = False
    biggest = 0.0
    steady, free = None, True
    for k in range(int(TOUCH_S / DT) + int(0.2 / DT)):
        touched = k < TOUCH_S / DT
        if bounded:
            box = bc.velocity_box(q, limits, MARGIN)
            target = (bc.normal_command(c[None], [PSI], box)[0] if touched
                      else np.zeros(len(q)))
            command, _ = ramp.step(target, box)
        else:
            command = (reaction.clamp_velocities(reaction.normal_velocities(c, PSI),
                                                 limits.velocity)
                       if touched else np.zeros(len(q)))
        inside_up = q > limits.upper - MARGIN
        inside_down = q < limits.lower + MARGIN
        toward |= bool(np.any((inside_up & (command > 1e-9)) | (inside_down & (command < -1e-9))))
        biggest = max(biggest, float(np.max(np.abs(command - last))))
        last = command
        q = q + command * DT
        past |= bool(np.any((q > limits.upper) | (q < limits.lower)))
        if k == int(STEADY_S / DT):
            steady = command.copy()
            lower, upper, _, _ = bc.velocity_box(q, limits, MARGIN)
            free = bool(np.all((steady > lower + 1e-6) & (steady < upper - 1e-6)))
    return toward, past, biggest, steady, free


def bench_arm(name, path, poses, rng):
    with open(path) as f:
        text, _ = strip_skin(f.read())
    skin, _ = random_skin(text, 15, rng)
    truth = RobotModel(skin)
    names = truth.joint_names
    limits = joint_limits(names, urdf_limits(text), None, [ACCELERATION], MAX_VELOCITY)
    lower = np.maximum(limits.lower, -np.pi)
    upper = np.minimum(limits.upper, np.pi)
    rows = {True: [], False: []}
    start = time.perf_counter()
    for _ in range(poses):
        q0 = rng.uniform(lower, upper)
        jacobians, _ = truth.unit_readings(names, q0)
        for c in jacobians:
            reach = normal_reach(c)
            if reach < 0.1:
                continue
            for bounded in (True, False):
                toward, past, step, steady, free = touch(c, q0, limits, bounded)
                asked = -(c @ steady)[2] / (PSI * bc.NORMAL_SPEED_M_S)
                fraction = normal_fraction(c, steady)
                rows[bounded].append((toward, past, step, asked, fraction, reach, free))
    seconds = time.perf_counter() - start
    for bounded in (True, False):
        r = np.array(rows[bounded], dtype=float)
        toward, past, step, asked, fraction, reach, free = r.T
        judged = (reach >= 0.5) & (free > 0) & np.isfinite(fraction)
        print(f'| {name} | {"bounded" if bounded else "unbounded"} | {len(r)} | '
              f'{100 * toward.mean():.1f} % | {100 * past.mean():.1f} % | '
              f'{step.max():.4f} | {np.median(asked):.2f} | '
              f'{100 * np.mean(fraction[judged] >= 0.95 * reach[judged]):.1f} % of '
              f'{np.count_nonzero(judged)} |')
    return seconds


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--poses', type=int, default=200)
    parser.add_argument('--seed', type=int, default=1)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    print(f'{args.poses} random poses per arm; step limit {ACCELERATION * DT:.4f} rad/s')
    print()
    print('| arm | command | touches | toward a bound in the margin | past a bound | '
          'largest step rad/s | normal motion of what is asked (median) | '
          '>= 0.95 of reach (reach >= 0.5, no bound) |')
    print('|---|---|---|---|---|---|---|---|')
    for name, path in ROBOTS.items():
        bench_arm(name, path, args.poses, rng)


if __name__ == '__main__':
    main()
