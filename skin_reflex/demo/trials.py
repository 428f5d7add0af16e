"""
Touch trials on the running system, measured in the sim.

Virtual hands go on units through kuka_sim's ``~/touch``; ``~/su_poses`` tells how far
each unit then moved along its own normal.

Used by the system tests and by ``make demo``. The hand sits on the unit's +z side,
so evading is a negative displacement along the normal and following a positive one.
"""

import numpy as np
from rosgraph_msgs.msg import Clock
from skin_reflex.ros.messages import CLOCK, COMMANDS, from_multiarray, RELIABLE, \
    SKIN_TEMPERATURE, stamp_to_s
from skin_reflex.wire.touch import touch_yaml
from std_msgs.msg import Float32MultiArray, Float64MultiArray, String
import yaml

SU_POSES = '/kuka_sim/su_poses'
TOUCH = '/kuka_sim/touch'
TEMPERATURE = '/' + SKIN_TEMPERATURE
# at rest: every unit's temperature within this of what it read before the touches, then
# no command for AT_REST_S, and the units still (moving less than STILL_AT_REST_MM)
NORMAL_K = 1.0
AT_REST_S = 2.0
STILL_AT_REST_MM = 1.0
# eq. 8 sums the units' reactions: units touched together react more when their fastest
# command is this much faster than one unit's alone. How far a short touch moves a unit
# is no measure of it: both ramps are at the acceleration limit for much of the touch,
# and on a busy machine a reaction that ends early (stale inputs stop it) moves less
STRONGER = 1.2


class TouchTrials:
    """Touches units and measures their motion, over a GraphClient."""

    def __init__(self, client, su_ids):
        self.client = client
        self.row = {u: i for i, u in enumerate(su_ids)}
        client.subscribe(Float32MultiArray, SU_POSES)
        client.subscribe(Clock, CLOCK)
        self.publisher = client.node.create_publisher(String, TOUCH, 10)

    def wait_ready(self, timeout_s=60.0):
        self.client.wait_for_message(SU_POSES, timeout_s)
        self.client.wait_for_message(CLOCK, timeout_s)
        self.client.wait(lambda: self.publisher.get_subscription_count() > 0, timeout_s,
                         f'kuka_sim to subscribe {TOUCH}')

    def sim_time(self):
        """
        Return the sim's time (s) as far as the client has spun, None before its first.

        The clock comes through the client's executor, in turn with the other topics it
        serves: a wait on sim time is a wait for the executor to get there, so that the
        newest message of another topic (``client.latest``) is as fresh as the time.
        """
        latest = self.client.latest.get(CLOCK)
        return None if latest is None else stamp_to_s(latest.clock)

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

    def touch_commanded(self, units, duration_s):
        """Return touch(), and the fastest joint velocity the mixer commanded in it (rad/s)."""
        fastest = [0.0]

        def on_command(msg):
            fastest[0] = max([fastest[0]] + [abs(v) for v in msg.data])
        with self.client.subscribed(Float64MultiArray, '/' + COMMANDS, RELIABLE, on_command):
            # a keepalive zero of the reacting mixer: the subscription is matched
            self.client.wait_for_message('/' + COMMANDS, 10.0)
            moved = self.touch(units, duration_s)
        return moved, fastest[0]

    def temperatures(self):
        """Return the next temperature frame of the skin (deg C, /skin/units order)."""
        return from_multiarray(self.client.wait_for_message(TEMPERATURE, 10.0), ('unit',))

    def at_rest_after(self, events, watch_s=3.0, normal_timeout_s=90.0):
        """
        Play touch events (YAML mappings, ``wire.touch``); return how the arm rests after.

        Once the last touch has ended and every unit's temperature is within NORMAL_K of
        what it read before, AT_REST_S of sim time are given to stop; then for watch_s the
        nonzero commands are counted and the units' motion measured: {'rest_s': sim
        seconds from the last touch's end to normal readings, 'nonzero_commands',
        'commands', 'moved_mm': the most any unit moved}.
        """
        client = self.client
        with client.subscribed(Float32MultiArray, TEMPERATURE, RELIABLE):
            before = self.temperatures()
            end_s = self.sim_time() + max(e['at_s'] + e['duration_s'] for e in events) + 0.1
            self.publisher.publish(String(data=yaml.safe_dump(events, default_flow_style=True,
                                                              width=1 << 16)))
            client.wait(lambda: self.sim_time() > end_s, normal_timeout_s, 'the touches to end')
            client.wait(lambda: np.all(np.abs(self.temperatures() - before) <= NORMAL_K),
                        normal_timeout_s, 'every unit to read its normal temperature')
        rest_s = self.sim_time() - end_s
        quiet_from = self.sim_time() + AT_REST_S
        client.wait(lambda: self.sim_time() > quiet_from, 30.0, 'the time to stop')
        commands = []
        with client.subscribed(Float64MultiArray, '/' + COMMANDS, RELIABLE,
                               lambda msg: commands.append(bool(np.any(msg.data)))):
            start = self.poses()
            watch_end = self.sim_time() + watch_s
            client.wait(lambda: self.sim_time() > watch_end, 30.0, 'the watch to end')
            end = self.poses()
        return {'rest_s': round(rest_s, 2), 'nonzero_commands': int(sum(commands)),
                'commands': len(commands),
                'moved_mm': float(1000.0 * np.max(np.linalg.norm(end[:, :3] - start[:, :3],
                                                                 axis=1)))}

    def normal_fraction(self, unit):
        """Return how much of the unit's motion in the last touch was straight away."""
        displacement, normal = self.moved[unit]
        return float(-np.dot(displacement, normal) / np.linalg.norm(displacement))
