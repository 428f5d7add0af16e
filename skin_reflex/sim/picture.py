"""
A picture of the arm at a pose, rendered headless (pybullet's TinyRenderer).

``calibration_picture`` draws the arm with its true skin and, over it, each unit where
it truly is (green, its normal as a line) and where the calibration puts it (red, its
normal too), projected with the camera's own matrices.
"""

from matplotlib.figure import Figure
import numpy as np
import pybullet
from skin_reflex.sim.robot import SimulatedArm

WIDTH, HEIGHT = 640, 480
NORMAL_M = 0.06      # drawn length of a unit's normal


def render(arm, eye, target, width=WIDTH, height=HEIGHT):
    """Return (RGB image, view-projection matrix 4 x 4) of the arm's scene."""
    view = pybullet.computeViewMatrix(eye, target, [0, 0, 1], physicsClientId=arm.client)
    projection = pybullet.computeProjectionMatrixFOV(45.0, width / height, 0.05, 10.0,
                                                     physicsClientId=arm.client)
    _, _, rgba, _, _ = pybullet.getCameraImage(
        width, height, view, projection, renderer=pybullet.ER_TINY_RENDERER,
        physicsClientId=arm.client)
    image = np.reshape(np.asarray(rgba, dtype=np.uint8), (height, width, 4))[:, :, :3]
    # pybullet's matrices are column-major
    matrix = np.reshape(projection, (4, 4)).T @ np.reshape(view, (4, 4)).T
    return image, matrix


def project(matrix, points, width=WIDTH, height=HEIGHT):
    """Return the pixel coordinates (n x 2) of world points (n x 3)."""
    points = np.atleast_2d(points)
    clip = np.c_[points, np.ones(len(points))] @ matrix.T
    ndc = clip[:, :2] / clip[:, 3:4]
    return np.c_[(ndc[:, 0] + 1.0) * 0.5 * width, (1.0 - ndc[:, 1]) * 0.5 * height]


def calibration_picture(urdf_path, pose, truth, estimate, path, title=''):
    """
    Write the arm at a pose with each unit's true and calibrated frame; return path.

    ``truth`` and ``estimate``: {unit id: (origin, rotation)} in the world at the pose
    (``RobotModel.unit_frames_in_world``).
    """
    arm = SimulatedArm(urdf_path)
    try:
        arm.reset(pose)
        origins = np.array([truth[u][0] for u in truth])
        target = origins.mean(axis=0)
        image, matrix = render(arm, target + np.array([0.95, -0.95, 0.45]), target)
    finally:
        arm.close()
    fig = Figure(figsize=(8, 6))
    ax = fig.subplots()
    ax.imshow(image)
    for frames, colour, label in ((truth, 'lime', 'true'), (estimate, 'red', 'calibrated')):
        for i, (u, (origin, rotation)) in enumerate(sorted(frames.items())):
            ends = project(matrix, [origin, origin + NORMAL_M * rotation[:, 2]])
            ax.plot(ends[:, 0], ends[:, 1], color=colour, linewidth=1.5)
            ax.scatter(ends[:1, 0], ends[:1, 1], color=colour, s=14,
                       label=label if i == 0 else None)
            if colour == 'lime':
                ax.annotate(str(u), ends[0], color='white', fontsize=7,
                            xytext=(3, 3), textcoords='offset points')
    ax.legend(loc='lower right', fontsize=8)
    ax.set_axis_off()
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return path
