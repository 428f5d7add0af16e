"""
Key poses for a robot of one's own: well inside its joint ranges, away from singular poses.

``~/explore_key_poses`` explores a list of poses; the installed list is the KUKA's. For
another robot (``python -m skin_reflex params --robot``) the poses are drawn from its own
URDF: candidates uniform within each joint's range less a margin at both ends, each judged
by the smallest singular value of the tip's Jacobian (6 x n, Pinocchio, world-aligned):
a pose near a singular one has a direction the arm can hardly move in, and a unit there
gets little reflex from any joint. Of the better half, the poses chosen are spread apart
(each the farthest from those chosen before it), the first the best.
"""

import math

import numpy as np
import pinocchio

# a joint without a range (continuous) is drawn within one turn
UNBOUNDED = math.pi


def bounded_ranges(lower, upper):
    """Return (lower, upper) with each joint without a range (continuous) drawn in a turn."""
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    bounded = np.isfinite(lower) & np.isfinite(upper) & (upper - lower < 1e6)
    return np.where(bounded, lower, -UNBOUNDED), np.where(bounded, upper, UNBOUNDED)


def middle_pose(lower, upper):
    """Return the middle of each joint's range (0 for a joint without one): a start pose."""
    return 0.5 * np.add(*bounded_ranges(lower, upper))


def joint_ranges(model, joints, margin=0.2):
    """Return (low, high) of each joint's range less ``margin`` of it at either end."""
    lower, upper = bounded_ranges(*model.limits(joints))
    span = upper - lower
    return lower + margin * span, upper - margin * span


def tip_dexterity(model, joints, pose):
    """Return the smallest singular value of the tip's Jacobian at a pose (0: singular)."""
    model.set_pose(dict(zip(joints, pose)))
    tip = max(model.joint_ids, key=lambda j: len(model.moved_by(j)))
    jacobian = pinocchio.getJointJacobian(model.model, model.data, tip,
                                          pinocchio.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    jacobian = jacobian[:, model.columns(joints)]
    values = np.linalg.svd(jacobian, compute_uv=False)
    return float(values[min(jacobian.shape) - 1])


def key_poses(model, joints, count=3, rng=None, candidates=300, margin=0.2):
    """Return ``count`` poses (lists in ``joints`` order) for the robot's exploration."""
    rng = np.random.default_rng(0) if rng is None else rng
    low, high = joint_ranges(model, joints, margin)
    drawn = low + (high - low) * rng.uniform(size=(candidates, len(joints)))
    dexterity = np.array([tip_dexterity(model, joints, q) for q in drawn])
    order = np.argsort(-dexterity)[:max(count, candidates // 2)]
    good = drawn[order]
    chosen = [0]
    while len(chosen) < min(count, len(good)):
        distance = np.min(np.linalg.norm(good[:, None, :] - good[chosen][None], axis=2),
                          axis=1)
        chosen.append(int(np.argmax(distance)))
    return [good[k].tolist() for k in chosen]
