"""A robot's own key poses: inside its joint ranges, spread apart, away from singular poses."""

from pathlib import Path

import numpy as np
import pybullet_data
import pytest
from skin_reflex.core.key_poses import joint_ranges, key_poses, tip_dexterity
from skin_reflex.core.robot_model import RobotModel
from skin_reflex.ros.paths import default_urdf
from skin_reflex.wire.skin_urdf import strip_skin

pytestmark = pytest.mark.sim

DATA = Path(__file__).resolve().parents[1] / 'data' / 'urdf'


def robots():
    panda = Path(pybullet_data.getDataPath(), 'franka_panda', 'panda.urdf').read_text()
    return {'kuka': strip_skin(Path(default_urdf()).read_text())[0], 'panda': panda,
            'xarm6': (DATA / 'xarm6.urdf').read_text()}


@pytest.mark.parametrize('name', ['kuka', 'panda', 'xarm6'])
def test_three_poses_inside_the_ranges_apart_and_dexterous(name):
    model = RobotModel(robots()[name], name)
    joints = list(model.joint_names)
    poses = np.array(key_poses(model, joints, rng=np.random.default_rng(1)))
    assert poses.shape == (3, len(joints))
    low, high = joint_ranges(model, joints, margin=0.2)
    assert np.all(poses >= low - 1e-9) and np.all(poses <= high + 1e-9)
    assert min(np.linalg.norm(a - b) for k, a in enumerate(poses) for b in poses[k + 1:]) > 0.5
    # each at least as dexterous as the median pose drawn the same way
    rng = np.random.default_rng(2)
    drawn = low + (high - low) * rng.uniform(size=(200, len(joints)))
    median = np.median([tip_dexterity(model, joints, q) for q in drawn])
    assert min(tip_dexterity(model, joints, q) for q in poses) >= median


def test_a_singular_pose_is_judged_so():
    # the KUKA stretched out straight: its tip cannot move along the arm
    model = RobotModel(robots()['kuka'], 'kuka')
    joints = list(model.joint_names)
    chosen = key_poses(model, joints, rng=np.random.default_rng(1))
    straight = tip_dexterity(model, joints, np.zeros(len(joints)))
    assert straight < 1e-6 < 0.05 * min(tip_dexterity(model, joints, q) for q in chosen)
