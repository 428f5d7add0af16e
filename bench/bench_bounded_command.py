"""
The bounded command's solve time (core.bounded_command), per frame, on random Jacobians.

    .venv/bin/python bench/bench_bounded_command.py [--frames N] [--solvers]

For 7 joints with 3 touched units and for 50 joints with 10 touched, at random poses well
inside the bounds and near them: the box, normal_command without and with a task, and the
ramp. Prints the median and p99 in microseconds. ``--solvers``: the QP alone (a box and k
rows, as the task's), by DAQP (the one used) and by ProxQP (``proxsuite``, if installed:
pip install proxsuite==0.8.0); and the box QP of the no-task problem by DAQP and by a
small active-set solver of our own (``box_qp``).
"""

import argparse
import time

import numpy as np
from skin_reflex.core import bounded_command as bc
from skin_reflex.wire.joint_limits import JointLimits


def limits(n):
    return JointLimits(tuple(f'j{k}' for k in range(n)), np.full(n, -2.9), np.full(n, 2.9),
                       np.full(n, 1.5), np.full(n, 10.0), np.full(n, np.inf))


def measure(n, touched, frames, rng, task):
    lim = limits(n)
    ramp = bc.Ramp(lim.acceleration, lim.jerk)
    times = []
    for k in range(frames):
        c = rng.normal(scale=0.3, size=(touched, 3, n))
        q = rng.uniform(-2.9, 2.9, n)
        t0 = time.perf_counter()
        box = bc.velocity_box(q, lim, 0.1)
        target, _ = bc.normal_command(c, np.full(touched, 0.4), box,
                                      rng.uniform(-0.2, 0.2, n) if task else None)
        ramp.step(target, box)
        times.append(time.perf_counter() - t0)
    us = np.array(times[frames // 10:]) * 1e6
    return np.median(us), np.percentile(us, 99)


def solvers(reps, rng):
    """Print the QP alone, by DAQP and by ProxQP, for (7 joints, 3 rows) and (50, 10)."""
    try:
        import proxsuite
    except ImportError:
        proxsuite = None
        print('proxsuite is not installed: DAQP alone (pip install proxsuite==0.8.0)')
    print('| variables | rows | solver | median us | p99 us |')
    print('|---|---|---|---|---|')
    for n, k in ((7, 3), (50, 10)):
        rows = rng.normal(size=(k, n))
        hessian, gradient = np.eye(n), -rng.normal(size=n)
        lower, upper = np.full(n, -0.5), np.full(n, 0.5)
        times = []
        for _ in range(reps):
            t0 = time.perf_counter()
            bc.solve_qp(hessian, gradient, rows, np.full(k, 1e30), np.full(k, 0.05),
                        np.zeros(k, dtype=bool), lower, upper)
            times.append(time.perf_counter() - t0)
        us = np.array(times) * 1e6
        print(f'| {n} | {k} | DAQP | {np.median(us):.1f} | {np.percentile(us, 99):.1f} |')
        if proxsuite is None:
            continue
        qp = proxsuite.proxqp.dense.QP(n, 0, k, True)
        qp.init(hessian, gradient, None, None, rows, np.full(k, 0.05), np.full(k, 1e30),
                lower, upper)
        times = []
        for _ in range(reps):
            t0 = time.perf_counter()
            qp.update(hessian, gradient, None, None, rows, np.full(k, 0.05), np.full(k, 1e30),
                      lower, upper)
            qp.solve()
            times.append(time.perf_counter() - t0)
        us = np.array(times) * 1e6
        print(f'| {n} | {k} | ProxQP | {np.median(us):.1f} | {np.percentile(us, 99):.1f} |')


def box_qp(hessian, gradient, lower, upper, iterations=50):
    """
    Return the x minimising x'Hx/2 + g'x within lower <= x <= upper (H > 0): our own solver.

    A primal active set: solve on the free variables with the others at their bounds;
    bound every variable that leaves its box; free the one bound variable whose gradient
    pulls it inside the most; until neither happens (the KKT conditions hold).
    """
    n = len(gradient)
    at_lower, at_upper = np.zeros(n, bool), np.zeros(n, bool)
    x = np.zeros(n)
    for _ in range(iterations):
        fixed = at_lower | at_upper
        x = np.where(at_lower, lower, np.where(at_upper, upper, 0.0))
        free = ~fixed
        if free.any():
            rhs = -(gradient[free] + hessian[np.ix_(free, fixed)] @ x[fixed])
            x[free] = np.linalg.solve(hessian[np.ix_(free, free)], rhs)
        below, above = free & (x < lower - 1e-12), free & (x > upper + 1e-12)
        if below.any() or above.any():
            at_lower |= below
            at_upper |= above
            continue
        pull = hessian @ x + gradient
        inward = np.where(at_lower, -pull, 0.0) + np.where(at_upper, pull, 0.0)
        if inward.max() <= 1e-12:
            return x
        k = int(np.argmax(inward))
        at_lower[k] = at_upper[k] = False
    return x


def own_solver(reps, rng):
    """Print the box QP (the no-task problem) by DAQP and by box_qp, and how they differ."""
    print('| variables | solver | median us | p99 us | largest difference from DAQP |')
    print('|---|---|---|---|---|')
    for n in (7, 50):
        problems = []
        for _ in range(reps):
            jacobian = rng.normal(scale=0.3, size=(3 * (3 if n == 7 else 10), n))
            hessian = jacobian.T @ jacobian + 1e-4 * np.eye(n)
            gradient = -jacobian.T @ rng.normal(scale=0.05, size=len(jacobian))
            bound = rng.uniform(0.0, 0.5, n)
            problems.append((hessian, gradient, -bound, bound))
        for name, solve in (('DAQP', lambda h, g, lo, up: bc.solve_qp(
                h, g, np.zeros((0, n)), np.zeros(0), np.zeros(0), np.zeros(0, dtype=bool),
                lo, up)[0]), ('own active set', box_qp)):
            times, answers = [], []
            for problem in problems:
                t0 = time.perf_counter()
                answers.append(solve(*problem))
                times.append(time.perf_counter() - t0)
            if name == 'DAQP':
                reference = answers
            worst = max(float(np.max(np.abs(a - b))) for a, b in zip(answers, reference))
            us = np.array(times) * 1e6
            print(f'| {n} | {name} | {np.median(us):.1f} | {np.percentile(us, 99):.1f} | '
                  f'{worst:.1e} |')


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--frames', type=int, default=5000)
    parser.add_argument('--solvers', action='store_true',
                        help='the QP alone, by DAQP and by ProxQP')
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    print('| joints | touched | task | median us | p99 us |')
    print('|---|---|---|---|---|')
    for n, touched in ((7, 3), (50, 10)):
        for task in (False, True):
            median, p99 = measure(n, touched, args.frames, rng, task)
            print(f'| {n} | {touched} | {"yes" if task else "no"} | {median:.0f} | {p99:.0f} |')
    if args.solvers:
        print()
        solvers(args.frames, rng)
        print()
        own_solver(args.frames, rng)


if __name__ == '__main__':
    main()
