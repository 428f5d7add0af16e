"""
Touch trials on the running system, measured in the sim.

Virtual hands go on units through kuka_sim's ``~/touch``; ``~/su_poses`` tells how far
each unit then moved along its own normal.

Used by the system tests and by ``make demo``. The hand sits on the unit's +z side,
so evading is a negative displacement along the normal and following a positive one.
"""

import numpy as np
from rosgraph_msgs.msg import Clock
from skin_reflex.ros.messages import from_multiarray, stamp_to_s
from skin_reflex.wire.touch import touch_yaml
from std_msgs.msg import Float32MultiArray, String

SU_POSES = '/kuka_sim/su_poses'
TOUCH = '/kuka_sim/touch'


class TouchTrials:
    """Touches units and measures their motion, over a GraphClient."""

    def __init__(self, client, su_ids):
        self.client = client
        self.row = {u: i for i, u in enumerate(su_ids)}
        client.subscribe(Float32MultiArray, SU_POSES)
        client.subscribe(Clock, '/clock')
        self.publisher = client.node.create_publisher(String, TOUCH, 10)

    def wait_ready(self, timeout_s=60.0):
        self.client.wait_for_message(SU_POSES, timeout_s)
        self.client.wait_for_message('/clock', timeout_s)
        self.client.wait(lambda: self.publisher.get_subscription_count() > 0, timeout_s,
                         f'kuka_sim to subscribe {TOUCH}')

    def sim_time(self):
        return stamp_to_s(self.client.latest['/clock'].clock)

    def poses(self):
        """Return the next unit poses: rows x (x, y, z, nx, ny, nz), world frame."""
        return from_multiarray(self.client.wait_for_message(SU_POSES, 10.0), ('unit', 'value'))

    def touch(self, units, duration_s, distance_mm=1.0, settle_timeout_s=30.0,
              still_m=1e-4):
        """Touch units for duration_s of sim time; return {unit: displacement along normal}."""
        start = self.poses()
        hand_gone_s = self.sim_time() + duration_s + 0.05
        self.publisher.publish(String(data=touch_yaml(units, distance_mm, duration_s)))
        rows = [self.row[u] for u in units]
        # the hand goes after duration_s of sim time; then wait until the units are still
        # (moving less than still_m between two looks 0.2 s of wall time apart)
        self.client.wait(lambda: self.sim_time() > hand_gone_s, settle_timeout_s,
                         'the touch to end')
        previous, now = None, self.poses()
        for _ in range(int(settle_timeout_s / 0.2)):
            if previous is not None and np.max(np.linalg.norm(
                    now[rows, :3] - previous[rows, :3], axis=1)) < still_m:
                break
            self.client.spin_for(0.2)
            previous, now = now, self.poses()
        # the whole motion too: how much of it was straight away (-normal_fraction)
        self.moved = {u: (now[r, :3] - start[r, :3], start[r, 3:]) for u, r in zip(units, rows)}
        return {u: float(np.dot(now[r, :3] - start[r, :3], start[r, 3:]))
                for u, r in zip(units, rows)}

    def normal_fraction(self, unit):
        """Return how much of the unit's motion in the last touch was straight away."""
        displacement, normal = self.moved[unit]
        return float(-np.dot(displacement, normal) / np.linalg.norm(displacement))
