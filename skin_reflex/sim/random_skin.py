"""
Random skins of our own on any arm: the truth that benchmarks and tests calibrate against.

Units are dealt out in turn to the moving links; each sits at a random place along its
link (between the link's joint and the next one), 6 cm out from that segment in a
random direction, its normal that direction tilted by up to 30 degrees. The result is
the robot's URDF with the units as ``su_<id>`` links (``wire.skin_urdf.with_skin``).
"""

import math

import numpy as np
from skin_reflex.core.robot_model import RobotModel, rpy_of, turn
from skin_reflex.wire.skin_urdf import strip_skin, with_skin

OUT_M = 0.06
MAX_TILT_RAD = math.radians(30.0)
LAST_SEGMENT_M = 0.08      # the last link has no next joint: a segment this long along z


def random_skin(robot_text, n_units, rng):
    """Return (the robot's URDF with n_units random units, their (id, link, xyz, rpy))."""
    bare, _ = strip_skin(robot_text)
    model = RobotModel(bare)
    moving = [b for b in model.bodies if b != 0]
    children = {}
    for j in range(1, model.model.njoints):
        children.setdefault(model.model.parents[j], j)
    mounts = []
    for unit in range(1, n_units + 1):
        body = moving[(unit - 1) % len(moving)]
        child = children.get(body)
        segment = (model.model.jointPlacements[child].translation.copy() if child
                   else np.array([0.0, 0.0, LAST_SEGMENT_M]))
        if np.linalg.norm(segment) < 1e-3:
            segment = np.array([0.0, 0.0, LAST_SEGMENT_M])
        axis = segment / np.linalg.norm(segment)
        radial = np.cross(axis, rng.standard_normal(3))
        radial /= np.linalg.norm(radial)
        xyz = rng.uniform(0.2, 0.8) * segment + OUT_M * radial
        mounts.append((unit, model.link_of(body), xyz.tolist(),
                       tilted_frame_rpy(radial, rng).tolist()))
    return with_skin(bare, mounts), mounts


def tilted_frame_rpy(radial, rng, max_tilt_rad=MAX_TILT_RAD):
    """Return the rpy of a unit frame whose normal (z) is radial tilted at random."""
    tilt_axis = np.cross(radial, rng.standard_normal(3))
    tilt = turn(tilt_axis / np.linalg.norm(tilt_axis) * rng.uniform(0.0, max_tilt_rad))
    normal = tilt @ radial
    x = np.cross(normal, [0.0, 0.0, 1.0] if abs(normal[2]) < 0.9 else [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    frame = np.column_stack([x, np.cross(normal, x), normal])
    return rpy_of(frame)
