"""
The demo's scenes of a reflex a real arm accepts, on a strict sim.

The system is started again with kuka_sim strict (``strict_limits``: the first command
into a position bound, beyond a velocity or an acceleration limit stops the arm, as a
real arm's controller does) and the map's calibrated skin model as the tile source, so
that any pose has a tile:

1. **Near a bound**: joint 1 starts ``NEAR_BOUND_RAD`` below its upper bound, and the
   unit touched is one whose evasion without bounds turns joint 1 up
   (``bound_evading_unit``): joint 1 stays, the other joints evade.
2. **A task beside the reflex**: a task turns joint 1 at ``TASK_RAD_S``; a hand touches
   ``TASK_UNIT`` midway: the arm evades, then the task sweeps on; then the task goes
   silent and the arm stops.

Each scene records the task's and the command's velocity of joint 1 and the touched
unit's distance along its normal from where it began; the report gets a plot per scene
(``real_arm_<scene>.png``) and the figures the checks read.
"""

import os

import numpy as np

NEAR_BOUND_RAD = 0.05
MARGIN_RAD = 0.1              # the mixer's joint_limit_margin_rad default
TASK_RAD_S = -0.2
TASK_UNIT = 15
START = [0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0]


def bound_evading_unit(truth, positions, limits, margin_rad=MARGIN_RAD):
    """
    Return a unit whose evasion without bounds drives joint 1 into its bound, or None.

    Of those the other joints can still move away with joint 1 held, the one whose
    unbounded evasion turns joint 1 up the most. ``truth``: the sim's RobotModel (its
    skin); ``limits``: the arm's JointLimits.
    """
    from skin_reflex.core import bounded_command, reaction
    jacobians, _ = truth.unit_readings(truth.joint_names, positions)
    box = bounded_command.velocity_box(positions, limits, margin_rad)
    up = np.array([reaction.normal_velocities(c, reaction.DEFAULT_PSI)[0] for c in jacobians])
    away = np.array([-(c @ bounded_command.normal_command(c[None], [reaction.DEFAULT_PSI],
                                                          box)[0])[2] for c in jacobians])
    candidates = np.flatnonzero((up > 0.05) & (away > 0.02))
    if not len(candidates):
        return None
    return truth.su_ids[int(candidates[np.argmax(up[candidates])])]


def kuka_limits(urdf):
    """Return the JointLimits of the installed KUKA's files (the URDF and its yaml)."""
    from skin_reflex.ros.paths import default_joint_limits
    from skin_reflex.wire.joint_limits import joint_limits, read_limits_yaml, urdf_limits
    with open(urdf, encoding='utf-8') as f:
        text = f.read()
    with open(default_joint_limits(urdf), encoding='utf-8') as f:
        entries = read_limits_yaml(f.read())
    names = list(urdf_limits(text))
    return joint_limits(names, urdf_limits(text), entries, [1.0], 0.5)


class Recorder:
    """The commands, a task and one unit's distance along its normal, against sim time."""

    def __init__(self, client, trials, unit):
        from skin_reflex.demo.trials import SU_POSES
        from skin_reflex.ros import messages
        from std_msgs.msg import Float32MultiArray, Float64MultiArray
        self.client, self.trials, self.row = client, trials, trials.row[unit]
        self.commands, self.tasks, self.distances = [], [], []
        self.start = None
        self.subscriptions = [     # every command (a deep queue: none dropped)
            client.subscribe(Float64MultiArray, messages.COMMANDS, messages.RECORDING,
                             on_message=lambda m: self.commands.append(
                                 (self.now(), np.array(m.data)))),
            client.subscribe(Float32MultiArray, SU_POSES, 10, on_message=self.on_poses)]

    def close(self):
        for subscription in self.subscriptions:
            self.client.node.destroy_subscription(subscription)

    def largest_step(self):
        """Return the largest change of a joint between two consecutive commands, rad/s."""
        commands = [c for _, c in self.commands]
        return float(np.max(np.abs(np.diff(commands, axis=0)))) if len(commands) > 1 else 0.0

    def now(self):
        now = self.trials.sim_time()
        return 0.0 if now is None else now

    def on_poses(self, msg):
        from skin_reflex.ros.messages import from_multiarray
        pose = from_multiarray(msg, ('unit', 'value'))[self.row]
        if self.start is None:
            self.start = pose
        self.distances.append((self.now(), float(np.dot(pose[:3] - self.start[:3],
                                                        self.start[3:]))))

    def plot(self, title, path):
        """Write the scene's picture: joint 1's task and command, the unit's distance."""
        from matplotlib.figure import Figure
        t0 = self.commands[0][0] if self.commands else 0.0
        fig = Figure(figsize=(7, 5))
        top, bottom = fig.subplots(2, 1, sharex=True)
        if self.tasks:
            t, v = zip(*self.tasks)
            top.step(np.array(t) - t0, v, where='post', label='task, joint 1', ls='--')
        t, v = zip(*self.commands)
        top.plot(np.array(t) - t0, [c[0] for c in v], label='command, joint 1')
        others = [np.linalg.norm(c[1:]) for c in v]
        top.plot(np.array(t) - t0, others, label='command, joints 2-7 (norm)')
        top.set_ylabel('rad/s')
        top.legend(fontsize=8)
        top.set_title(title, fontsize=9)
        t, d = zip(*self.distances)
        bottom.plot(np.array(t) - t0, 1000.0 * np.array(d))
        bottom.set_ylabel('touched unit along its normal, mm')
        bottom.set_xlabel('sim time, s')
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        return path


class SimLimitCounts:
    """kuka_sim's counts of the commands that broke a limit, from its /diagnostics."""

    def __init__(self, client):
        from diagnostic_msgs.msg import DiagnosticArray
        from skin_reflex.ros import messages
        self.status = None      # the newest of kuka_sim's (other nodes publish there too)
        client.subscribe(DiagnosticArray, messages.DIAGNOSTICS, 10, on_message=self.on_message)

    def on_message(self, msg):
        for status in msg.status:
            if status.name.endswith('kuka_sim: command limits'):
                self.status = status

    def counts(self):
        """Return {kind: commands that broke it}, or None before kuka_sim said any."""
        if self.status is None:
            return None
        return {kv.key: int(kv.value) for kv in self.status.values}


def real_arm_scenes(map_file, out, running_system):
    """Play both scenes on a strict sim; return their figures (and write the plots)."""
    from sensor_msgs.msg import JointState
    from skin_reflex.core.robot_model import RobotModel
    from skin_reflex.demo.trials import TouchTrials
    from skin_reflex.ros import messages
    from skin_reflex.ros.paths import default_urdf
    from skin_reflex.wire.tile_message import parse_tile_info
    from skin_reflex.wire.touch import touch_yaml
    from std_msgs.msg import Float64MultiArray, String
    os.makedirs(out, exist_ok=True)
    urdf = default_urdf()
    limits = kuka_limits(urdf)
    with open(urdf, encoding='utf-8') as f:
        truth = RobotModel(f.read())
    start = np.array(START)
    start[0] = limits.upper[0] - NEAR_BOUND_RAD
    results = {}
    print('a reflex a real arm accepts: a strict sim, the skin model everywhere', flush=True)
    with running_system(out, map_file=map_file, initial_positions=start.tolist(),
                        strict_limits=True) as (bringup, client):
        trials = TouchTrials(client, list(range(1, 16)))
        trials.wait_ready()
        client.subscribe(JointState, messages.JOINT_STATES, messages.SENSOR)
        sim_limits = SimLimitCounts(client)
        if not client.set_parameters('map_server', tile_source='skin_model')[0].successful:
            raise RuntimeError('map_server tile_source skin_model not set')
        client.subscribe(String, messages.ACTIVE_TILE_INFO, messages.LATCHED)
        client.wait(lambda: messages.ACTIVE_TILE_INFO in client.latest and parse_tile_info(
            client.latest[messages.ACTIVE_TILE_INFO].data).get('source') == 'skin_model',
            60.0, "the skin model's tile")
        if not client.set_parameters('reflex_mixer', reaction='normal_dls')[0].successful:
            raise RuntimeError('reaction normal_dls not set')
        client.spin_for(1.0)
        # 1. near a bound
        q = np.array(client.wait_for_message(messages.JOINT_STATES).position)
        unit = bound_evading_unit(truth, q, limits)
        if unit is None:
            raise RuntimeError('no unit to touch near the bound')
        recorder = Recorder(client, trials, unit)
        moved = trials.touch([unit], duration_s=0.5)[unit]
        q_after = np.array(client.wait_for_message(messages.JOINT_STATES).position)
        recorder.plot(f'near a bound: unit {unit} touched, joint 1 '
                      f'{NEAR_BOUND_RAD:g} rad below its upper bound',
                      os.path.join(out, 'real_arm_near_bound.png'))
        recorder.close()
        results['near_bound'] = {
            'unit': unit, 'displacement_mm': round(1000.0 * moved, 2),
            'joint_1_rad': round(float(q_after[0]), 4),
            'joint_1_upper_rad': round(float(limits.upper[0]), 4),
            'largest_step_rad_s': round(recorder.largest_step(), 5)}
        # 2. a task beside the reflex
        task_pub = client.node.create_publisher(Float64MultiArray,
                                                '/reflex_mixer/task_commands',
                                                messages.RELIABLE)
        client.wait(lambda: task_pub.get_subscription_count() > 0, 30.0, 'the task input')
        recorder = Recorder(client, trials, TASK_UNIT)
        task = np.zeros(len(limits.names))
        task[0] = TASK_RAD_S

        def drive(seconds):
            end = trials.sim_time() + seconds
            while trials.sim_time() < end:
                task_pub.publish(Float64MultiArray(data=task.tolist()))
                recorder.tasks.append((trials.sim_time(), task[0]))
                client.spin_for(0.01)
        drive(0.6)
        before_touch = recorder.distances[-1][1] if recorder.distances else 0.0
        trials.publisher.publish(String(data=touch_yaml([TASK_UNIT], 1.0, 0.3)))
        drive(0.3)
        touched_mm = 1000.0 * ((recorder.distances[-1][1] if recorder.distances else 0.0)
                               - before_touch)
        q_before = np.array(client.latest[messages.JOINT_STATES].position)
        drive(0.6)
        q_swept = np.array(client.latest[messages.JOINT_STATES].position)
        recorder.tasks.append((trials.sim_time(), 0.0))
        client.spin_for(1.0)
        velocity = np.array(client.latest[messages.JOINT_STATES].velocity)
        recorder.plot(f'a task turns joint 1 at {TASK_RAD_S:g} rad/s; unit {TASK_UNIT} '
                      'touched midway, then the task goes silent',
                      os.path.join(out, 'real_arm_task.png'))
        recorder.close()
        results['task'] = {
            'unit': TASK_UNIT, 'evaded_mm': round(touched_mm, 2),
            'joint_1_swept_after_touch_rad': round(float(q_before[0] - q_swept[0]), 4),
            'speed_after_silence_rad_s': round(float(np.max(np.abs(velocity))), 5),
            'largest_step_rad_s': round(recorder.largest_step(), 5)}
        results['limit_breaks'] = sim_limits.counts()
        bringup.check_alive()
    results['step_limit_rad_s'] = float(np.min(limits.acceleration) * 0.001)
    return results


def checks(results):
    """Return the demo's checks of the two scenes."""
    near, task, step = results['near_bound'], results['task'], results['step_limit_rad_s']
    breaks = results['limit_breaks']
    return {
        'near a bound: the touched unit evades (the other joints)':
            near['displacement_mm'] < -1.0,
        'near a bound: joint 1 does not move on toward its bound':
            near['joint_1_rad'] <= near['joint_1_upper_rad'] - MARGIN_RAD + NEAR_BOUND_RAD,
        'a task and a touch: the unit evades, then the task sweeps on':
            task['evaded_mm'] < -1.0 and task['joint_1_swept_after_touch_rad'] > 0.05,
        'the task silent: the arm stops': task['speed_after_silence_rad_s'] < 0.01,
        'no step between commands beyond the acceleration limit':
            max(near['largest_step_rad_s'], task['largest_step_rad_s']) <= step + 1e-9,
        'the strict sim refused no command': breaks is not None and not any(breaks.values()),
    }
