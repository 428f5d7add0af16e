"""The URDF's kinematic truth: each unit's Jacobian in its own frame, by finite differences."""

import numpy as np
import pytest
from skin_reflex.ros.paths import default_urdf
from skin_reflex.sim.kinematics import Kinematics
from skin_reflex.sim.robot import DEFAULT_POSE

pytestmark = pytest.mark.sim


@pytest.fixture(scope='module')
def kinematics():
    k = Kinematics(default_urdf())
    yield k
    k.close()


@pytest.mark.parametrize('pose', [list(DEFAULT_POSE), [0.4, 0.9, -0.5, -0.7, 0.6, 0.6, 1.0]])
def test_each_column_is_how_the_unit_origin_moves_in_its_own_frame(kinematics, pose):
    positions = dict(zip(kinematics.joint_names, pose))
    jacobians = kinematics.unit_jacobians(positions)
    frames = kinematics.unit_frames(positions)
    eps = 1e-3
    for d, name in enumerate(kinematics.joint_names):
        ahead, behind = dict(positions), dict(positions)
        ahead[name] += eps
        behind[name] -= eps
        plus, minus = kinematics.unit_frames(ahead), kinematics.unit_frames(behind)
        for unit in kinematics.su_ids:
            rotation = frames[unit][1]
            central = rotation.T @ (plus[unit][0] - minus[unit][0]) / (2 * eps)
            # central differences: an error of order eps^2 |C| (here under 1e-4 m/rad)
            np.testing.assert_allclose(jacobians[unit][:, d], central, atol=2e-4,
                                       err_msg=f'unit {unit}, {name}')


def test_a_joint_beyond_a_units_link_cannot_move_it(kinematics):
    jacobians = kinematics.unit_jacobians(dict(zip(kinematics.joint_names, DEFAULT_POSE)))
    # every unit moves with joint 1, and none with a joint that comes after its link:
    # the columns of a chain are zero from some joint on
    for unit, c in jacobians.items():
        moved = np.abs(c).sum(axis=0) > 1e-9
        assert moved[0], unit
        last = np.flatnonzero(moved).max()
        assert moved[:last + 1].sum() >= 1 and not moved[last + 1:].any(), (unit, moved)
