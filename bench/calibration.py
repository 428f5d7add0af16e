#!/usr/bin/env python3
"""
Benchmark (issue #22): the skin calibrated onto the robot's model, judged far from the tiles.

Random skins of our own (``sim.random_skin``: 15 units dealt out over the moving links,
6 cm out, normals tilted up to 30 degrees) on the default robot and on a UFactory xArm 6
(``test/data/urdf/xarm6.urdf``, pybullet_data's without its meshes). Per skin, 3 random
poses within half the joint ranges are explored in this process on the pybullet sim with
its sensor noise, ``simultaneous`` excitation (every joint at once, 1.8 s a pose): the
regression's Jacobians and the rest gravity make three tiles. ``core.calibration`` puts
the skin onto the robot without it; the model tile (``core.model_tile``) is then judged at
200 random poses within 90 % of the joint ranges against the true skin's Jacobians:

- weights: mean |w - w*| and the sign agreement where |w*| >= 0.1;
- Jacobian error (relative, Frobenius, over the pose's units): mean over the poses, worst;
- ``normal_dls`` on the model tile's Jacobians, measured with the true ones: the share
  of (unit, pose) with reach >= 0.5 whose normal fraction is at least 0.95 of the reach,
  beside the same share for ``normal_dls`` on the true Jacobians (its damping alone
  keeps some near-singular poses below 0.95 of the reach);
- the mount: parent links right; from the second moving link on, normal and position
  errors (median, max);
- coverage: the share of (pose, unit the arm can move there) whose touch gets a nonzero
  command, with the explored tiles (only within 0.6 rad of a tile) and with the model;
- time: ``calibrate`` for 15 units and 3 tiles, and for 1260 units (ideal tiles with 3 %
  noise on the Jacobians) and 3 tiles; the model tile of one pose (what the map server
  computes every 100 ms under ``skin_model``).

    .venv/bin/python bench/calibration.py [--skins 3] [--poses 200] [--seed 1]
"""

import argparse
import os
import tempfile
import time

import numpy as np
from skin_reflex.core import calibration, reaction
from skin_reflex.core.compare import ideal_lateral, normal_fraction, normal_reach
from skin_reflex.core.model_tile import SkinModel
from skin_reflex.core.robot_model import RobotModel
from skin_reflex.core.smmap import Tile
from skin_reflex.sim.in_process import InProcessExplorer
from skin_reflex.sim.random_skin import random_skin
from skin_reflex.wire.skin_urdf import strip_skin, with_skin

HERE = os.path.dirname(os.path.abspath(__file__))
ROBOTS = {'KUKA LBR iiwa (default)': os.path.join(HERE, '..', 'urdf', 'kuka_lbr_skin.urdf'),
          'UFactory xArm 6': os.path.join(HERE, '..', 'test', 'data', 'urdf', 'xarm6.urdf')}
EXPLORED_SHARE, JUDGED_SHARE = 0.5, 0.9
MAX_TILE_DISTANCE_RAD = 0.6
NOISE = 0.03


def random_poses(lower, upper, share, count, rng):
    middle, half = (lower + upper) / 2.0, (upper - lower) / 2.0
    return middle + share * half * rng.uniform(-1.0, 1.0, (count, len(lower)))


def judge(truth, model, tiles, poses):
    names = truth.joint_names
    figures = {'w_err': [], 'sign': [], 'jac': [], 'normal': [], 'normal_truth': [],
               'cover_model': [], 'cover_tiles': []}
    tile_poses = np.array([t.pose for t in tiles])
    for pose in poses:
        true, _ = truth.unit_readings(names, pose)
        tile = model.tile(pose)
        ideal = np.array([ideal_lateral(c) for c in true])
        movable = np.abs(true).sum(axis=(1, 2)) > 1e-6
        figures['w_err'].append(np.abs(tile.lateral - ideal)[movable].mean())
        strong = (np.abs(ideal) >= 0.1) & movable[:, None]
        figures['sign'].append(np.mean(np.sign(tile.lateral[strong]) == np.sign(ideal[strong])))
        figures['jac'].append(np.linalg.norm(tile.jacobian - true) / np.linalg.norm(true))
        near = np.min(np.linalg.norm(tile_poses - pose, axis=1)) <= MAX_TILE_DISTANCE_RAD
        for c_true, c_model, w, m in zip(true, tile.jacobian, tile.lateral, movable):
            if not m:
                continue
            figures['cover_model'].append(bool(np.any(w != 0.0)))
            figures['cover_tiles'].append(near)
            reach = normal_reach(c_true)
            if reach >= 0.5:
                for key, c in (('normal', c_model), ('normal_truth', c_true)):
                    omega = reaction.normal_velocities(c, reaction.DEFAULT_PSI)
                    fraction = normal_fraction(c_true, omega) if np.any(omega) else 0.0
                    figures[key].append(fraction >= 0.95 * reach)
    return figures


def skin_run(name, path, seed, n_poses):
    rng = np.random.default_rng(seed)
    with open(path, encoding='utf-8') as f:
        robot = f.read()
    skin, _ = random_skin(robot, 15, rng)
    truth = RobotModel(skin)
    names = truth.joint_names
    lower, upper = truth.limits(names)
    with tempfile.NamedTemporaryFile('w', suffix='.urdf', delete=False) as f:
        f.write(skin)
        urdf = f.name
    explorer = InProcessExplorer(urdf)
    try:
        tiles = [explorer.simultaneous_tile(pose)
                 for pose in random_poses(lower, upper, EXPLORED_SHARE, 3, rng)]
    finally:
        explorer.close()
        os.unlink(urdf)
    bare = strip_skin(skin)[0]
    started = time.perf_counter()
    mounts = calibration.calibrate(RobotModel(bare), tiles)
    seconds = time.perf_counter() - started
    model = SkinModel(with_skin(bare, calibration.mounts_for_urdf(mounts)), truth.su_ids,
                      names)
    judged = random_poses(lower, upper, JUDGED_SHARE, n_poses, rng)
    started = time.perf_counter()
    for pose in judged:
        model.tile(pose)
    tile_ms = 1000.0 * (time.perf_counter() - started) / len(judged)
    figures = judge(truth, model, tiles, judged)
    errors = calibration.mount_errors(truth, mounts)
    first = truth.link_of(truth.bodies[1])
    later = [e for e in errors if e['true_link'] != first and e['link_right']]
    figures.update(links=sum(bool(e['link_right']) for e in errors), units=len(errors),
                   normal_deg=[e['normal_deg'] for e in later],
                   position_mm=[e['position_mm'] for e in later], seconds=seconds,
                   tile_ms=tile_ms)
    return figures


def timing_1260(rng):
    """Return the seconds calibrate takes for 1260 units and 3 ideal tiles (3 % noise)."""
    with open(ROBOTS['KUKA LBR iiwa (default)'], encoding='utf-8') as f:
        skin, _ = random_skin(f.read(), 1260, rng)
    truth = RobotModel(skin)
    names = truth.joint_names
    lower, upper = truth.limits(names)
    tiles = []
    for pose in random_poses(lower, upper, EXPLORED_SHARE, 3, rng):
        jacobian, gravity = truth.unit_readings(names, pose)
        jacobian = jacobian * (1.0 + NOISE * rng.standard_normal(jacobian.shape))
        tiles.append(Tile(truth.su_ids, names, pose, np.zeros((1260, len(names))),
                          method='regression', jacobian=jacobian, gravity=gravity))
    bare = RobotModel(strip_skin(skin)[0])
    started = time.perf_counter()
    mounts = calibration.calibrate(bare, tiles)
    seconds = time.perf_counter() - started
    right = sum(bool(e['link_right']) for e in calibration.mount_errors(truth, mounts))
    return seconds, right


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--skins', type=int, default=3)
    parser.add_argument('--poses', type=int, default=200)
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--no-1260', action='store_true', help='leave out the 1260-unit timing')
    args = parser.parse_args()
    started = time.monotonic()
    print('| robot | skins | links right | mean abs(w - w*) | sign right | Jacobian error: '
          'mean / worst pose | normal_dls >= 0.95 of reach: model / true Jacobians | '
          'normal error from link 2: median / max | position error from link 2: '
          'median / max | coverage: tiles / model | calibrate, 15 units x 3 tiles | '
          'model tile of a pose |')
    print('|---|---|---|---|---|---|---|---|---|---|---|---|')
    for name, path in ROBOTS.items():
        runs = [skin_run(name, path, args.seed + k, args.poses)
                for k in range(args.skins)]

        def pooled(key):
            return np.concatenate([np.asarray(r[key], dtype=np.float64) for r in runs])
        jac = pooled('jac')
        print(f"| {name} | {len(runs)} | {sum(r['links'] for r in runs)} of "
              f"{sum(r['units'] for r in runs)} | {pooled('w_err').mean():.4f} | "
              f"{100 * pooled('sign').mean():.1f} % | {100 * jac.mean():.1f} / "
              f"{100 * max(np.max(r['jac']) for r in runs):.1f} % | "
              f"{100 * pooled('normal').mean():.1f} / "
              f"{100 * pooled('normal_truth').mean():.1f} % | "
              f"{np.median(pooled('normal_deg')):.2f} / {pooled('normal_deg').max():.2f} deg | "
              f"{np.median(pooled('position_mm')):.1f} / {pooled('position_mm').max():.1f} mm | "
              f"{100 * pooled('cover_tiles').mean():.1f} / "
              f"{100 * pooled('cover_model').mean():.1f} % | "
              f"{max(r['seconds'] for r in runs):.2f} s | "
              f"{np.mean([r['tile_ms'] for r in runs]):.2f} ms |", flush=True)
    if not args.no_1260:
        seconds, right = timing_1260(np.random.default_rng(args.seed))
        print(f'\ncalibrate, 1260 units x 3 ideal tiles (3 % noise) on the default robot: '
              f'{seconds:.1f} s, {right} of 1260 links right')
    print(f'\n({args.poses} judged poses a skin; {time.monotonic() - started:.0f} s in all)')


if __name__ == '__main__':
    main()
