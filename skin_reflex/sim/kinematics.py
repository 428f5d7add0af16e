"""
The kinematic truth of a URDF: each skin unit's translational Jacobian in its own frame.

For a check of a learned map against the robot it was learned on (``python -m
skin_reflex map compare``): at a pose, unit ``su_<id>``'s Jacobian C (3 x n_dof, m/rad)
maps joint velocities to the velocity of the unit's origin, in the unit's frame (x, y
along the skin, z its normal). pybullet computes it from the URDF
(``calculateJacobian``), in the joint order of ``SimulatedArm.joint_names``.
"""

import numpy as np
import pybullet
from skin_reflex.sim.robot import SimulatedArm


class Kinematics:
    """The URDF's arm, posed on demand; ``close`` it when done."""

    def __init__(self, urdf_path):
        self.arm = SimulatedArm(urdf_path)
        self.joint_names = list(self.arm.joint_names)
        self.su_ids = list(self.arm.su_ids)

    def unit_jacobians(self, positions):
        """
        Return {unit id: C (3 x n_joints, unit frame, m/rad)} at joint positions.

        ``positions``: {joint name: rad}; joints left out are at 0.
        """
        arm = self.arm
        q = [float(positions.get(name, 0.0)) for name in self.joint_names]
        arm.reset(q)
        zeros = [0.0] * len(q)
        states = pybullet.getLinkStates(arm.body, arm.su_links, computeForwardKinematics=1,
                                        physicsClientId=arm.client)
        jacobians = {}
        for unit, link, state in zip(arm.su_ids, arm.su_links, states):
            # the point is the link frame's origin, where the unit's accelerometer sits
            # (pybullet's documentation says "around its center of mass", but a point of
            # (0, 0, 0) moves as the link frame's origin does: test_kinematics.py checks
            # it against finite differences)
            linear, _ = pybullet.calculateJacobian(arm.body, link, [0.0, 0.0, 0.0], q, zeros,
                                                   zeros, physicsClientId=arm.client)
            r_unit = np.array(pybullet.getMatrixFromQuaternion(state[5])).reshape(3, 3)
            jacobians[unit] = r_unit.T @ np.array(linear)
        return jacobians

    def tile_truth(self, positions, su_ids, dof_names):
        """Return the units' Jacobians at positions as a tile holds them: units x 3 x dofs."""
        jacobians = self.unit_jacobians(positions)
        columns = [self.joint_names.index(name) for name in dof_names]
        return np.array([jacobians[unit][:, columns] for unit in su_ids])

    def unit_frames(self, positions):
        """Return {unit id: (origin, rotation)} in the world frame at joint positions."""
        arm = self.arm
        arm.reset([float(positions.get(name, 0.0)) for name in self.joint_names])
        states = pybullet.getLinkStates(arm.body, arm.su_links, computeForwardKinematics=1,
                                        physicsClientId=arm.client)
        return {unit: (np.array(state[4]), np.array(
            pybullet.getMatrixFromQuaternion(state[5])).reshape(3, 3))
            for unit, state in zip(arm.su_ids, states)}

    def close(self):
        self.arm.close()
