#!/usr/bin/env python3
"""
Benchmark (issue #10): how close each weight method's tiles come to the kinematics.

Random skin layouts of our own (units on every segment of the default arm, at random
places around and along it, normals tilted up to 30 degrees from the surface's) at
random poses, and the default robot at its key poses, explored in this process on the
pybullet sim with its sensor noise (no DDS: the same records the explorer takes), and
measured against the URDF's Jacobians as ``map compare`` measures a map:

- ``paper_eq6`` and ``regression`` on the same sequential records (each joint in turn,
  the paper's 2 Hz pattern, Hann window for the regression's sake, 0.5 s before and
  after: 1.5 s a joint, 10.5 s a pose for 7 joints);
- ``regression`` with ``simultaneous`` excitation (the explorer's ``excitation``):
  every joint at once, ``pattern.simultaneous_patterns`` (joint j a Hann-windowed sine
  of (2j + 6) periods in 1.6 s, within 0.4 rad/s and 10 rad/s^2), 0.1 s before and
  after: 1.8 s a pose, ``regress_simultaneous`` on the one record.

Figures per row, over every tile: mean |w - w*|, sign agreement where |w*| >= 0.1, the
spurious mean |w| where w* = 0, the Jacobian error (Frobenius, per unit), and the share
of units the arm can move whose motion under ``normal_dls`` (on the tile's own
Jacobians; eq. 8 for paper_eq6) is at least 0.9 along the normal, and that share among
the units whose normal reach (``core.compare.normal_reach``: the most any joint velocity
gives) is at least 0.9, beside how many units those are.

    .venv/bin/python bench/accuracy.py [--layouts 3] [--poses 2] [--units 12] [--seed 1]
"""

import argparse
import importlib.util
import math
import os
import tempfile
import time

import numpy as np
from skin_reflex.core.compare import compare_tile
from skin_reflex.core.pattern import SIMULTANEOUS_EDGE_S, SIMULTANEOUS_S
from skin_reflex.ros.paths import default_urdf, share_path
from skin_reflex.sim.in_process import InProcessExplorer, SEQUENTIAL
from skin_reflex.sim.kinematics import Kinematics
from skin_reflex.sim.random_skin import tilted_frame_rpy
from skin_reflex.sim.robot import SimulatedArm
from skin_reflex.wire.poses import load_poses


def load_urdf_maker():
    """Return urdf/make_kuka_lbr_skin.py as a module: the arm's dimensions and unit links."""
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'urdf',
                        'make_kuka_lbr_skin.py')
    spec = importlib.util.spec_from_file_location('make_kuka_lbr_skin', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


urdf_maker = load_urdf_maker()
MAX_TILT_RAD = math.radians(30.0)
SEGMENTS = [f'lbr_iiwa_link_{k}' for k in range(1, 8)]


def random_layout_urdf(path, n_units, rng):
    """Write the default arm with n_units random units of our own; return the path."""
    text = open(default_urdf(), encoding='utf-8').read()
    # the arm without its own units: everything up to the first su_ link
    arm = text[:text.index('  <link name="su_')]
    units = []
    for unit in range(1, n_units + 1):
        parent = SEGMENTS[(unit - 1) % len(SEGMENTS)]
        axis, length = urdf_maker.LINKS[parent][3]
        around = rng.uniform(0.0, 2.0 * math.pi)
        along = rng.uniform(0.2, 0.8) * length
        # the outward radial direction, in the plane normal to the segment's axis
        radial = (np.array([math.cos(around), math.sin(around), 0.0]) if axis == 'z'
                  else np.array([math.cos(around), 0.0, math.sin(around)]))
        xyz = urdf_maker.RADIUS * radial
        xyz[2 if axis == 'z' else 1] += along
        # the normal: the radial direction tilted by up to MAX_TILT_RAD
        rpy = tilted_frame_rpy(radial, rng, MAX_TILT_RAD)
        units.append(urdf_maker.unit_link(unit, parent, xyz, rpy))
    with open(path, 'w', encoding='utf-8') as stream:
        stream.write(arm + ''.join(units) + '</robot>\n')
    return path


def measure(rows, name, lateral, truth, jacobian):
    figures = compare_tile(lateral, truth, jacobian)
    # every unit the arm can move (a reach); a command that does not move it, not along
    pairs = [(f is not None and f >= 0.9, r) for f, r in zip(
        figures['normal_fraction']['normal_dls'], figures['normal_reach']) if r is not None]
    row = rows.setdefault(name, {'err': [], 'sign': [], 'spurious': [], 'jacobian': [],
                                 'normal': [], 'reachable': []})
    row['err'].append(figures['mean_abs_err'])
    row['sign'].append(figures['sign_agreement'])
    row['spurious'].append(figures['spurious'])
    if figures['jacobian_error'] is not None:
        row['jacobian'].append(figures['jacobian_error'])
    row['normal'] += [along for along, _ in pairs]
    # of the units some command could move 0.9 along the normal, how many this one does
    row['reachable'] += [along for along, reach in pairs if reach >= 0.9]


def explore_robot(rows, urdf, poses, label):
    kinematics = Kinematics(urdf)
    explorer = InProcessExplorer(urdf)
    names = explorer.arm.joint_names
    try:
        for pose in poses:
            by_name = dict(zip(names, pose))
            truth = kinematics.tile_truth(by_name, explorer.skin.su_ids, names)
            for method, (lateral, jacobian) in explorer.sequential(pose).items():
                measure(rows, (label, method, 'sequential'), lateral, truth, jacobian)
            lateral, jacobian = explorer.simultaneous(pose)
            measure(rows, (label, 'regression', 'simultaneous'), lateral, truth, jacobian)
    finally:
        explorer.close()
        kinematics.close()


def table(rows):
    seconds = {'sequential': 7 * (SEQUENTIAL['pre_s'] + SEQUENTIAL['pattern'].duration_s
                                  + SEQUENTIAL['post_s']),
               'simultaneous': SIMULTANEOUS_S + 2 * SIMULTANEOUS_EDGE_S}
    lines = ['| robot | method | excitation | mean abs(w - w*) | sign right | spurious | '
             'Jacobian error | units >= 0.9 along the normal | of those that can be | '
             's a pose |',
             '|---|---|---|---|---|---|---|---|---|---|']
    for (robot, method, excitation), r in rows.items():
        jac = f'{100 * np.mean(r["jacobian"]):.1f} %' if r['jacobian'] else '-'
        reaction = 'normal_dls' if r['jacobian'] else 'eq. 8'
        normal = (f'{100 * np.mean(r["normal"]):.0f} % ({reaction})' if r['normal']
                  else f'none moves ({reaction})')
        reachable = (f'{100 * np.mean(r["reachable"]):.0f} % of '
                     f'{100 * len(r["reachable"]) / len(r["normal"]):.0f} %'
                     if r['reachable'] else '-')
        lines.append(f'| {robot} | {method} | {excitation} | {np.mean(r["err"]):.4f} | '
                     f'{100 * np.mean(r["sign"]):.1f} % | {np.mean(r["spurious"]):.4f} | '
                     f'{jac} | {normal} | {reachable} | {seconds[excitation]:.1f} |')
    return '\n'.join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n')[0])
    parser.add_argument('--layouts', type=int, default=3)
    parser.add_argument('--poses', type=int, default=2)
    parser.add_argument('--units', type=int, default=12)
    parser.add_argument('--seed', type=int, default=1)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    rows = {}
    start = time.perf_counter()
    key_poses = load_poses(share_path('config', 'key_poses.yaml'))
    arm = SimulatedArm(default_urdf())
    names, lower, upper = arm.joint_names, arm.lower_limits, arm.upper_limits
    arm.close()
    default_poses = [[pose.get(n, 0.0) for n in names] for pose in key_poses]
    explore_robot(rows, default_urdf(), default_poses, 'default robot, key poses')
    with tempfile.TemporaryDirectory() as work:
        for n in range(args.layouts):
            urdf = random_layout_urdf(os.path.join(work, f'layout_{n}.urdf'), args.units, rng)
            poses = [rng.uniform(0.5 * lower, 0.5 * upper) for _ in range(args.poses)]
            explore_robot(rows, urdf, poses,
                          f'{args.layouts} random layouts x {args.poses} poses')
    print(table(rows))
    print(f'({args.layouts} layouts of {args.units} units, seed {args.seed}; '
          f'{time.perf_counter() - start:.0f} s)')


if __name__ == '__main__':
    main()
