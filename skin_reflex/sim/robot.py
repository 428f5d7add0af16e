"""
The simulated arm: a pybullet multibody with a joint velocity interface like the KUKA's.

Any URDF works whose skin units are links named ``su_<id>``; the movable joints and the
units are found by name, never assumed. Velocity commands are clamped to the URDF
limits, pass a first-order lag (``velocity_lag_s``, the real arm's tracking delay) and
drive pybullet velocity motors whose force is a fraction of the URDF effort
(``max_force_scale``): below 1 the joints yield under load and the dynamics of the
distributed mass couple them, as the paper's compliant arm does (its Fig. 3). Once a
zero command has brought the joints to a stop, they hold the pose where they stopped,
as a real arm's velocity interface does (a velocity motor alone lets gravity creep).
"""

import os
import re

import numpy as np
import pybullet
import pybullet_data  # noqa: F401  (pybullet_data ships the assets pybullet may look for)
from skin_reflex.wire.skin_urdf import parse, SkinUrdfError
from skin_reflex.wire.untrusted import read_text

SU_LINK = re.compile(r'^su_(\d+)$')

# the default robot's pose for the demo and the tests: elbow bent, gripper frame level
DEFAULT_POSE = (0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0)
# a zero command whose lagged target has come below this has stopped the arm: it is held
HOLD_BELOW_RAD_S = 1e-4


class SimError(RuntimeError):
    """A robot description the simulation cannot use; the message says why."""


class SimulatedArm:
    """A fixed-base arm in its own pybullet world, stepped at ``time_step_s``."""

    def __init__(self, urdf_path, time_step_s=0.001, velocity_lag_s=0.02,
                 max_force_scale=1.0, gui=False):
        # an untrusted file: a regular one, within the URDF limits, before pybullet sees it
        try:
            parse(read_text(os.fspath(urdf_path), 'URDF', SimError), f'URDF {urdf_path}')
        except SkinUrdfError as err:
            raise SimError(str(err)) from None
        self.client = pybullet.connect(pybullet.GUI if gui else pybullet.DIRECT)
        self.time_step_s = float(time_step_s)
        self.velocity_lag_s = max(float(velocity_lag_s), 0.0)
        try:
            self.body = pybullet.loadURDF(
                str(urdf_path), useFixedBase=True, physicsClientId=self.client,
                flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
        except pybullet.error as err:
            pybullet.disconnect(self.client)
            raise SimError(f'cannot load URDF {urdf_path}: {err}') from None
        pybullet.setGravity(0, 0, -9.81, physicsClientId=self.client)
        pybullet.setTimeStep(self.time_step_s, physicsClientId=self.client)
        self.joint_indices, self.joint_names = [], []
        lower, upper, vmax, effort = [], [], [], []
        self.su_ids, self.su_links = [], []
        for j in range(pybullet.getNumJoints(self.body, physicsClientId=self.client)):
            info = pybullet.getJointInfo(self.body, j, physicsClientId=self.client)
            link = info[12].decode()
            match = SU_LINK.match(link)
            if match:
                self.su_ids.append(int(match.group(1)))
                self.su_links.append(j)
            if info[2] in (pybullet.JOINT_REVOLUTE, pybullet.JOINT_PRISMATIC):
                self.joint_indices.append(j)
                self.joint_names.append(info[1].decode())
                lo, hi = (info[8], info[9]) if info[8] < info[9] else (-np.inf, np.inf)
                lower.append(lo)
                upper.append(hi)
                vmax.append(info[11] if info[11] > 0 else 1.0)
                effort.append(info[10] if info[10] > 0 else 100.0)
        if not self.joint_indices:
            self.close()
            raise SimError(f'URDF {urdf_path} has no movable joint')
        if not self.su_links:
            self.close()
            raise SimError(f'URDF {urdf_path} has no skin unit (links named su_<id>)')
        if len(set(self.su_ids)) != len(self.su_ids):
            self.close()
            raise SimError(f'URDF {urdf_path} names a skin unit id twice: {self.su_ids}')
        order = np.argsort(self.su_ids)
        self.su_ids = [self.su_ids[i] for i in order]
        self.su_links = [self.su_links[i] for i in order]
        self.lower_limits = np.array(lower)
        self.upper_limits = np.array(upper)
        self.velocity_limits = np.array(vmax)
        self.max_forces = np.array(effort) * float(max_force_scale)
        n = len(self.joint_indices)
        self.command = np.zeros(n)
        self.target = np.zeros(n)
        self.held = np.zeros(n, dtype=bool)     # joints held at their velocity limit
        self.hold_positions = None              # stopped: the pose the joints hold
        self.time_s = 0.0
        self._hold_velocity_limits()
        self._apply_motors()

    @property
    def n_joints(self):
        return len(self.joint_indices)

    def reset(self, positions):
        """Put the joints at positions (joint order), at rest, and drop any command."""
        for index, q in zip(self.joint_indices, positions):
            pybullet.resetJointState(self.body, index, float(q), 0.0, physicsClientId=self.client)
        self.command[:] = 0.0
        self.target[:] = 0.0
        self.hold_positions = None
        self._hold_velocity_limits()
        self._apply_motors()

    def command_velocity(self, velocities):
        """Take a velocity command (rad/s, joint order), clamped to the limits; return it."""
        velocities = np.asarray(velocities, dtype=np.float64)
        if velocities.shape != (self.n_joints,) or not np.all(np.isfinite(velocities)):
            raise ValueError(f'a command needs {self.n_joints} finite velocities')
        # np.minimum/maximum: what np.clip does, at a fraction of its cost on 7 values
        self.command = np.minimum(np.maximum(velocities, -self.velocity_limits),
                                  self.velocity_limits)
        return self.command

    def stop(self):
        """Command zero velocity on every joint."""
        self.command = np.zeros(self.n_joints)

    def step(self):
        """Advance the world by one time step."""
        if self.velocity_lag_s > 0.0:
            gain = self.time_step_s / (self.velocity_lag_s + self.time_step_s)
            self.target += gain * (self.command - self.target)
        else:
            self.target = self.command.copy()
        if not np.count_nonzero(self.command) and \
                np.max(np.abs(self.target)) < HOLD_BELOW_RAD_S:
            self.target[:] = 0.0
        else:
            self.hold_positions = None
        # a joint at its position limit may only move back from it
        q = self.positions
        low, high = q <= self.lower_limits, q >= self.upper_limits
        if np.count_nonzero(low | high):
            self.target = np.where((low & (self.target < 0)) | (high & (self.target > 0)),
                                   0.0, self.target)
        self._apply_motors()
        pybullet.stepSimulation(physicsClientId=self.client)
        self.time_s += self.time_step_s
        self._hold_velocity_limits()

    def start_pose(self, joints, default_robot):
        """
        Return the start pose of some joints (indices), rad.

        The default robot's is DEFAULT_POSE, another robot's the middle of each joint's
        range (0 for a joint without one).
        """
        if default_robot and len(joints) == len(DEFAULT_POSE):
            return list(DEFAULT_POSE)
        from skin_reflex.core.key_poses import middle_pose
        return middle_pose(self.lower_limits[joints], self.upper_limits[joints]).tolist()

    def _hold_velocity_limits(self):
        """Keep every joint within its URDF velocity limit, as the KUKA's controller does."""
        positions, velocities, _, efforts = zip(*pybullet.getJointStates(
            self.body, self.joint_indices, physicsClientId=self.client))
        self.positions = np.array(positions)
        self.velocities = np.array(velocities)
        self.efforts = np.array(efforts)
        # the motors' force keeps a joint at its target, but the other joints' motion can
        # drive a compliant one past its limit (2.8 times, seen): cap it there
        over = np.abs(self.velocities) > self.velocity_limits
        self.held = over
        if np.count_nonzero(over):
            for k in np.flatnonzero(over):
                self.velocities[k] = np.sign(self.velocities[k]) * self.velocity_limits[k]
                pybullet.resetJointState(self.body, self.joint_indices[k], self.positions[k],
                                         float(self.velocities[k]),
                                         physicsClientId=self.client)

    def _apply_motors(self):
        if self.hold_positions is None and not np.count_nonzero(self.target) and \
                not np.count_nonzero(self.command):
            self.hold_positions = self.positions.copy()    # stopped: hold it here
        if self.hold_positions is not None:
            pybullet.setJointMotorControlArray(
                self.body, self.joint_indices, pybullet.POSITION_CONTROL,
                targetPositions=self.hold_positions.tolist(), forces=self.max_forces.tolist(),
                physicsClientId=self.client)
            return
        pybullet.setJointMotorControlArray(
            self.body, self.joint_indices, pybullet.VELOCITY_CONTROL,
            targetVelocities=self.target.tolist(), forces=self.max_forces.tolist(),
            physicsClientId=self.client)

    def joint_states(self):
        """Return (positions, velocities, efforts) of the movable joints, after the last step."""
        return self.positions, self.velocities, self.efforts

    def close(self):
        """Disconnect from pybullet."""
        if self.client is not None and pybullet.isConnected(self.client):
            pybullet.disconnect(self.client)
        self.client = None


def rest_drift(urdf_path, pose, seconds, moved_first=False, **arm_options):
    """
    Return how far any joint moves in seconds of zero commands at a pose (rad).

    ``moved_first``: every joint moves at 0.3 rad/s for 0.3 s and stops first, so that
    the arm holds where it stopped, not where it was put.
    """
    arm = SimulatedArm(urdf_path, **arm_options)
    try:
        arm.reset(pose)
        if moved_first:
            arm.command_velocity(np.full(arm.n_joints, 0.3))
            for _ in range(300):
                arm.step()
            arm.stop()
            for _ in range(300):
                arm.step()
        start = arm.positions.copy()
        for _ in range(int(round(seconds / arm.time_step_s))):
            arm.step()
        return float(np.max(np.abs(arm.positions - start)))
    finally:
        arm.close()
