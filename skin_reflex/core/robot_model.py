"""
The robot's kinematics from its URDF, by Pinocchio: its moving bodies and their Jacobians.

``RobotModel`` builds Pinocchio's model of a URDF text. Its *bodies* are the rigid parts
a joint moves: the base (no joint) and, per moving joint, the link that is the joint's
child (its frame is the joint's frame); a link fixed to another belongs to that one's
body. At a pose (joint positions by name; joints not given at 0) it gives, per body, the
Jacobian of the body frame's origin in the body frame (Pinocchio's ``LOCAL``): the
linear part A (3 x n, m/rad) and the angular part B (3 x n, rad/rad), columns in the
order asked for, and the body's rotation in the world. A point at t in a body frame
moves at ``A + B x t``: what ``core.calibration`` fits each unit's Jacobians to.

With skin units in the URDF (links ``su_<id>``, ``wire.skin_urdf``), ``unit_jacobians``
gives each unit's Jacobian in its own frame (Pinocchio's frame Jacobian, ``LOCAL``):
the truth a tile's Jacobians estimate, and what the map server's model tile is made of.
The base is taken to stand still, upright as the URDF's root link says.
"""

import numpy as np
import pinocchio
from skin_reflex.wire.skin_urdf import parse, SkinUrdfError, unit_id

# what an accelerometer at rest reads in the world (the reaction to gravity), m/s^2
REST_READING_M_S2 = np.array([0.0, 0.0, 9.81])


def rotation_of_rpy(rpy):
    """Return the rotation (3 x 3) of a URDF roll, pitch and yaw (rad)."""
    return pinocchio.rpy.rpyToMatrix(np.asarray(rpy, dtype=np.float64))


def rpy_of(rotation):
    """Return a rotation's URDF roll, pitch and yaw (rad; the pitch within +-pi/2)."""
    return pinocchio.rpy.matrixToRpy(np.asarray(rotation, dtype=np.float64))


def turn(vector):
    """Return the rotation of a turn about vector's direction by its length (rad)."""
    return pinocchio.exp3(np.asarray(vector, dtype=np.float64))


class RobotModelError(ValueError):
    """A URDF Pinocchio cannot model, or a joint it does not have; the message says why."""


class RobotModel:
    """A robot's moving bodies, posed on demand (not thread-safe: one pose at a time)."""

    def __init__(self, urdf_text, source='the URDF'):
        """Build the model of a URDF text; raise RobotModelError saying why not."""
        try:
            parse(urdf_text, source)      # its limits (size, depth, numbers, joints) first
        except SkinUrdfError as err:
            raise RobotModelError(str(err)) from None
        try:
            self.model = pinocchio.buildModelFromXML(urdf_text)
        except (RuntimeError, ValueError) as err:
            raise RobotModelError(f'{source}: Pinocchio cannot read it: {err}') from None
        model = self.model
        self.data = model.createData()
        # moving joints of one degree of freedom; Pinocchio's joint 0 is the world
        self.joint_ids, self.joint_names = [], []
        for j in range(1, model.njoints):
            if model.joints[j].nv != 1:
                raise RobotModelError(f'{source}: joint {model.names[j]!r} has '
                                      f'{model.joints[j].nv} degrees of freedom; only '
                                      'revolute, continuous and prismatic joints are modelled')
            self.joint_ids.append(j)
            self.joint_names.append(model.names[j])
        # per body (joint id, 0 the base): the link whose frame is the body's
        self.body_links = {}
        for frame in model.frames:
            if (frame.type == pinocchio.FrameType.BODY and frame.placement.isIdentity()
                    and unit_id(frame.name) is None):
                self.body_links.setdefault(frame.parentJoint, frame.name)
        self.bodies = sorted(self.body_links)
        self.unit_frames = {unit_id(f.name): i for i, f in enumerate(model.frames)
                            if f.type == pinocchio.FrameType.BODY and unit_id(f.name) is not None}
        self.su_ids = sorted(self.unit_frames)
        self.q = pinocchio.neutral(model)

    def link_of(self, body):
        """Return the link name of a body (a joint id; 0: the base)."""
        return self.body_links[body]

    def body_of_link(self, link):
        """Return the body (joint id) that moves a link, or raise RobotModelError."""
        if not self.model.existFrame(link):
            raise RobotModelError(f'the robot has no link {link!r}')
        return self.model.frames[self.model.getFrameId(link)].parentJoint

    def moved_by(self, body):
        """Return the names of the joints that move a body, base first."""
        joints = []
        while body:
            joints.append(self.model.names[body])
            body = self.model.parents[body]
        return joints[::-1]

    def columns(self, dof_names):
        """Return the velocity indices of joints by name; RobotModelError for unknown ones."""
        unknown = [n for n in dof_names if n not in self.joint_names]
        if unknown:
            raise RobotModelError(f'the robot has no joints {unknown}; it has '
                                  f'{self.joint_names}')
        return [self.model.joints[self.model.getJointId(n)].idx_v for n in dof_names]

    def set_pose(self, positions):
        """Pose the model: {joint name: position}; joints not given stay at 0."""
        model, q = self.model, pinocchio.neutral(self.model)
        for name, value in positions.items():
            joint = model.joints[model.getJointId(name)] if model.existJointName(name) \
                else None
            if joint is None:
                raise RobotModelError(f'the robot has no joint {name!r}; it has '
                                      f'{self.joint_names}')
            if joint.nq == 2:            # continuous: (cos, sin)
                q[joint.idx_q:joint.idx_q + 2] = np.cos(value), np.sin(value)
            else:
                q[joint.idx_q] = value
        self.q = q
        pinocchio.computeJointJacobians(model, self.data, q)
        pinocchio.updateFramePlacements(model, self.data)

    def body_jacobians(self, dof_names):
        """
        Return {body: (A 3 x n, B 3 x n, R_world_body 3 x 3)} at the pose set last.

        A and B: the body frame origin's linear and angular Jacobian in the body frame,
        columns in ``dof_names`` order.
        """
        columns = self.columns(dof_names)
        result = {}
        for body in self.bodies:
            if body == 0:
                n = len(columns)
                result[body] = (np.zeros((3, n)), np.zeros((3, n)), np.eye(3))
                continue
            jacobian = pinocchio.getJointJacobian(self.model, self.data, body,
                                                  pinocchio.ReferenceFrame.LOCAL)[:, columns]
            result[body] = (jacobian[:3], jacobian[3:],
                            self.data.oMi[body].rotation.copy())
        return result

    def unit_jacobians(self, dof_names, su_ids=None):
        """Return each skin unit's Jacobian in its own frame (units x 3 x n) at the pose."""
        columns = self.columns(dof_names)
        ids = self.su_ids if su_ids is None else su_ids
        return np.array([pinocchio.getFrameJacobian(
            self.model, self.data, self.unit_frames[u],
            pinocchio.ReferenceFrame.LOCAL)[:3, columns] for u in ids]).reshape(
            len(ids), 3, len(columns))

    def unit_frames_in_world(self, su_ids=None):
        """Return {unit id: (origin, rotation)} in the world at the pose set last."""
        ids = self.su_ids if su_ids is None else su_ids
        return {u: (self.data.oMf[self.unit_frames[u]].translation.copy(),
                    self.data.oMf[self.unit_frames[u]].rotation.copy()) for u in ids}

    def unit_mounts(self):
        """Return {unit id: (body, t 3, R 3 x 3)}: each unit's frame in its body's frame."""
        mounts = {}
        for u, f in self.unit_frames.items():
            frame = self.model.frames[f]
            mounts[u] = (frame.parentJoint, frame.placement.translation.copy(),
                         frame.placement.rotation.copy())
        return mounts

    def unit_readings(self, dof_names, pose, su_ids=None):
        """
        Return (Jacobians units x 3 x n, rest readings units x 3) of the skin at a pose.

        What an ideal exploration of the pose measures: each unit's Jacobian and what its
        accelerometer reads at rest, both in the unit's frame.
        """
        self.set_pose(dict(zip(dof_names, pose)))
        frames = self.unit_frames_in_world(su_ids)
        ids = self.su_ids if su_ids is None else su_ids
        return (self.unit_jacobians(dof_names, ids),
                np.array([frames[u][1].T @ REST_READING_M_S2 for u in ids]))

    def limits(self, dof_names):
        """Return (lower, upper) position limits of joints by name, rad."""
        ids = [self.model.joints[self.model.getJointId(n)].idx_q for n in dof_names]
        return (self.model.lowerPositionLimit[ids].copy(),
                self.model.upperPositionLimit[ids].copy())
