"""
The explorer's records taken straight from the sim, in this process: no DDS, no nodes.

``InProcessExplorer`` resets the arm to a pose, plays a velocity pattern on it and reads
every unit's accelerometer as ``SimulatedSkin`` samples it (with its noise), then turns
the records into tiles by the core's own rules: eq. 6 and the regression, joint by joint
(``sequential``), or every joint at once (``simultaneous``, with the rest gravity of the
record's first frames: a map version 3 tile). The benches ``accuracy.py`` and
``calibration.py`` and the calibration's tests explore with it.
"""

import numpy as np
from skin_reflex.core.exploration import rest_gravity
from skin_reflex.core.pattern import (ExplorationPattern, SIMULTANEOUS_EDGE_S,
                                      simultaneous_patterns, SIMULTANEOUS_S)
from skin_reflex.core.regression import regress_jacobians, regress_simultaneous
from skin_reflex.core.smmap import Tile
from skin_reflex.core.weights import lateral_weights
from skin_reflex.sim.robot import SimulatedArm
from skin_reflex.sim.skin import SimulatedSkin
from skin_reflex.wire import datagram

RATE_HZ = 1000.0
SEQUENTIAL = {'pattern': ExplorationPattern(0.4, 2.0, 0.5, 'hann'), 'pre_s': 0.5,
              'post_s': 0.5}
MAX_ACCELERATION = 10.0
NOISE_FLOOR = 0.5


class InProcessExplorer:
    """The explorer's records, taken straight from the sim (reset to the pose each time)."""

    def __init__(self, urdf):
        self.arm = SimulatedArm(urdf)
        self.skin = SimulatedSkin(self.arm, seed=7)

    def record(self, pose, velocity_of):
        """Play velocity_of(t) -> joint velocities from the pose; return (t, q, accel)."""
        self.arm.reset(pose)
        self.skin.update()
        self.skin._previous_velocity = None    # no acceleration from the reset itself
        self.skin.update()
        steps = int(round(velocity_of.duration_s * RATE_HZ))
        t = np.arange(steps) / RATE_HZ
        q = np.zeros((steps, self.arm.n_joints))
        accel = np.zeros((steps, len(self.skin.su_ids), 3))
        for k in range(steps):
            self.arm.command_velocity(velocity_of(t[k]))
            self.arm.step()
            self.skin.update()
            accel[k] = self.skin.sample().accel_counts * datagram.ACCEL_M_S2_PER_COUNT
            q[k] = self.arm.positions
        return t, q, accel

    def joint_record(self, pose, d, extra_rest_s=0.0):
        """Return (t, q, accel) of joint d's pattern, ``extra_rest_s`` more at rest first."""
        n = self.arm.n_joints
        pattern, pre = SEQUENTIAL['pattern'], SEQUENTIAL['pre_s'] + extra_rest_s

        def velocity(t):
            v = np.zeros(n)
            v[d] = pattern.velocity(t - pre)
            return v
        velocity.duration_s = pre + pattern.duration_s + SEQUENTIAL['post_s']
        return self.record(pose, velocity)

    def simultaneous_record(self, pose, extra_rest_s=0.0):
        """Return (t, q, accel) of every joint's pattern at once, as joint_record's."""
        patterns = simultaneous_patterns(self.arm.n_joints, 0.4, MAX_ACCELERATION)
        pre = SIMULTANEOUS_EDGE_S + extra_rest_s

        def velocity(t):
            return np.array([p.velocity(t - pre) for p in patterns])
        velocity.duration_s = SIMULTANEOUS_S + SIMULTANEOUS_EDGE_S + pre
        return self.record(pose, velocity)

    def sequential(self, pose):
        """Return {method: (lateral, jacobian or None)} of joint-by-joint records."""
        n = self.arm.n_joints
        pattern = SEQUENTIAL['pattern']
        units = len(self.skin.su_ids)
        eq6, lateral, jacobian = np.zeros((units, n)), np.zeros((units, n)), \
            np.zeros((units, 3, n))
        for d in range(n):
            t, q, accel = self.joint_record(pose, d)
            eq6[:, d] = lateral_weights(accel, RATE_HZ, pattern.frequency_hz,
                                        noise_floor_m_s2=NOISE_FLOOR).weights
            result = regress_jacobians(t, q, accel)
            jacobian[:, :, d] = result.jacobian[:, :, d]
            lateral[:, d] = result.lateral[:, d]
        return {'paper_eq6': (eq6, None), 'regression': (lateral, jacobian)}

    def simultaneous(self, pose):
        """Return (lateral, jacobian) of one record with every joint excited at once."""
        result = regress_simultaneous(*self.simultaneous_record(pose))
        return result.lateral, result.jacobian

    def close(self):
        self.arm.close()

    def simultaneous_tile(self, pose):
        """Return the Tile of one simultaneous record at a pose, with its rest gravity."""
        t, q, accel = self.simultaneous_record(pose)
        result = regress_simultaneous(t, q, accel)
        gravity = rest_gravity([accel], int(round(SIMULTANEOUS_EDGE_S * RATE_HZ)))
        return Tile(self.skin.su_ids, self.arm.joint_names, pose, result.lateral,
                    method='regression', jacobian=result.jacobian, gravity=gravity)
