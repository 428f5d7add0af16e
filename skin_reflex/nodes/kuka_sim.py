"""
kuka_sim: the pybullet stand-in for the KUKA's joint velocity interface and its skin.

Subscribes ``/velocity_controller/commands`` (Float64MultiArray, ``data[i]`` for
``joints[i]``), publishes ``/joint_states`` and ``/clock``, sends every skin unit's
sample as a UDP datagram to the skin bridge, and offers virtual touches:
``~/touch`` (std_msgs/String, YAML such as ``{units: [11], distance_mm: 1.0,
duration_s: 2.0}``; what became of it on ``~/touch_result``, std_msgs/String YAML,
latched: ``accepted``, ``touches``, ``error``, the robot's units ``robot_units``),
``~/release_touch`` and ``~/play_touch_script`` (std_srvs/Trigger).
Ground truth for tests and the demo report: ``~/su_poses`` (Float32MultiArray, dims
``unit`` x ``value``: x, y, z, nx, ny, nz in the world frame).
"""

import socket
import threading
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from skin_reflex.core.bounded_command import CommandCheck, VIOLATIONS
from skin_reflex.ros import messages
from skin_reflex.ros.cdr import FixedLayout
from skin_reflex.ros.node_main import run, StartupError
from skin_reflex.ros.parameters.schema import declare_table
from skin_reflex.ros.parameters.tables import KUKA_SIM
from skin_reflex.ros.paths import default_joint_limits, is_default_urdf
from skin_reflex.ros.polling import PolledReader
from skin_reflex.sim.robot import SimError, SimulatedArm
from skin_reflex.sim.skin import SimulatedSkin, StuckSensors, TouchScriptPlayer
from skin_reflex.sim.whole_body import WholeBodySkin
from skin_reflex.wire import datagram
from skin_reflex.wire.joint_limits import joint_limits, read_limits_yaml, urdf_limits
from skin_reflex.wire.touch import load_touch_script, touch_result_yaml, TouchScriptError
from skin_reflex.wire.udp import DatagramSender
from skin_reflex.wire.untrusted import read_text
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger


def time_msg(t_s):
    """Return a builtin_interfaces Time of seconds (rounded to whole nanoseconds)."""
    # split the rounded nanoseconds, not the seconds: 11.9999999996 s is 12 s, not 11 s
    sec, nanosec = divmod(int(round(t_s * 1e9)), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


class KukaSim(Node):
    """The simulated arm with skin, stepped in its own thread at 1 kHz of sim time."""

    def __init__(self):
        super().__init__('kuka_sim')
        # live ones (command_timeout_s, real_time_factor) read by the loop as they change
        self.settings = p = declare_table(self, KUKA_SIM)
        try:
            self.arm = SimulatedArm(p.urdf, p.time_step_s, p.velocity_lag_s,
                                    p.max_force_scale, p.gui)
        except SimError as err:
            raise StartupError(str(err)) from None
        joints = list(p.joints) or list(self.arm.joint_names)
        unknown = [j for j in joints if j not in self.arm.joint_names]
        if unknown:
            self.arm.close()
            raise StartupError(f'joints {unknown} are not movable joints of {p.urdf} '
                               f'({self.arm.joint_names})')
        self.joints = joints
        self.command_index = np.array([self.arm.joint_names.index(j) for j in joints])
        self.command_limits = self.arm.velocity_limits[self.command_index]
        self.check = self.limits_check(p, joints)
        self.violations = dict.fromkeys(VIOLATIONS, 0)
        self.tripped = None       # strict_limits: what stopped the arm, until ~/recover
        self.follows = True       # the command taken follows the last one of its publisher
        start = list(p.initial_positions)
        if not start:
            start = self.arm.start_pose(self.command_index, is_default_urdf(p.urdf))
        if len(start) != len(joints):
            self.arm.close()
            raise StartupError(f'initial_positions has {len(start)} values for '
                               f'{len(joints)} joints')
        pose = np.zeros(self.arm.n_joints)
        pose[self.command_index] = start
        self.arm.reset(pose)
        self.skin = SimulatedSkin(self.arm, accel_noise_m_s2=p.accel_noise_m_s2,
                                  seed=p.seed)
        if p.whole_body_units:
            try:
                self.skin = WholeBodySkin(self.skin, p.whole_body_units, p.seed)
            except ValueError as err:
                self.arm.close()
                raise StartupError(f'whole_body_units: {err}') from None
        self.skin.update()
        self.stuck = StuckSensors(self.skin.su_ids)
        if p.stuck_unit and self.stuck.unknown([p.stuck_unit]):
            self.arm.close()
            raise StartupError(f'stuck_unit {p.stuck_unit} is no unit of this skin')
        self.add_on_set_parameters_callback(self.check_stuck_unit)
        self.lock = threading.Lock()
        self.last_command = np.zeros(self.arm.n_joints)
        self.applied_command = None     # the last_command the arm has taken
        self.last_command_s = -np.inf
        self.last_publication = None
        self.last_reversal_s = -np.inf
        self.stopped_by_timeout = True
        self.player = None
        self.sequence = 0
        self.commander_waited = False     # lockstep: wait for a command before each step

        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # each unit's bridge: one port, or blocks of units to several (skin branches)
        ports = list(p.skin_ports) or [p.skin_port]
        if not all(0 < port < 65536 for port in ports):
            raise StartupError(f'skin_ports must be UDP ports, got {ports}')
        su_ids = self.skin.su_ids
        port_of = [ports[k * len(ports) // len(su_ids)] for k in range(len(su_ids))]
        if p.datagram_version == 1:
            # one datagram a unit and step
            self.datagrams = datagram.DatagramBatch(su_ids)
            skin_targets = [(p.skin_address, port) for port in port_of]
        else:
            # one section datagram a section and step, each section within one port's block
            sections, skin_targets = [], []
            for port in dict.fromkeys(ports):
                block = [u for u, at in zip(su_ids, port_of) if at == port]
                count = min(p.skin_sections or 1, len(block))
                for k in range(count):
                    part = block[k * len(block) // count:(k + 1) * len(block) // count]
                    sections.append((len(sections), part))
                    skin_targets.append((p.skin_address, port))
            try:
                self.datagrams = datagram.SectionBatch(sections)
            except ValueError as err:          # more units than a section holds
                raise StartupError(f'{err}: give skin_sections') from None
        # all sent in one system call
        try:
            self.sender = DatagramSender(self.socket, self.datagrams, skin_targets)
        except OSError as err:
            raise StartupError(f'skin_address {p.skin_address!r}: {err}') from None
        self.joint_state_pub = self.create_publisher(JointState, messages.JOINT_STATES,
                                                     messages.RELIABLE)
        self.clock_pub = self.create_publisher(Clock, messages.CLOCK, 10)
        self.poses_pub = self.create_publisher(messages.Float32MultiArray, '~/su_poses', 10)
        # the commands are taken by the physics loop before each step (no executor
        # wake-up per command); the last valid one holds, as in ros2_control. Every
        # command is checked, in order, also after a late step (a queue of COMMAND_QUEUE)
        self.reader = PolledReader(self, 'commands')
        self.command_sub = self.reader.subscribe(Float64MultiArray, messages.COMMANDS,
                                                 messages.COMMAND_QUEUE, raw=True)
        # 1 kHz both ways: the CDR bytes of the usual layouts are read and written directly
        self.command_layout = FixedLayout(Float64MultiArray(), {'data': ('<f8', len(joints))})
        self.state_layout = FixedLayout(JointState(name=list(joints)), {
            field: ('<f8', len(joints)) for field in ('position', 'velocity', 'effort')},
            stamped=True)
        self.touch_sub = self.create_subscription(String, '~/touch', self.on_touch, 10)
        # what became of the last touch, for whoever sent it with ros2 topic pub
        self.touch_result_pub = self.create_publisher(String, '~/touch_result',
                                                      messages.LATCHED)
        self.release_srv = self.create_service(Trigger, '~/release_touch', self.on_release)
        self.recover_srv = self.create_service(Trigger, '~/recover', self.on_recover)
        self.diag_pub = self.create_publisher(DiagnosticArray, messages.DIAGNOSTICS, 10)
        self.diag_timer = self.create_timer(1.0, self.publish_diagnostics)
        self.script_srv = self.create_service(Trigger, '~/play_touch_script', self.on_script)
        units = (f'{su_ids}' if not p.whole_body_units else
                 f'{su_ids[:self.skin.real]} and synthetic {su_ids[self.skin.real]}..'
                 f'{su_ids[-1]}')
        sent = ('version 1, one a unit' if p.datagram_version == 1 else
                f'version 2, {len(self.datagrams.rows)} section'
                f'{"s" if len(self.datagrams.rows) > 1 else ""}')
        self.get_logger().info(
            f'from {p.urdf}: {len(joints)} joints {joints}, {len(su_ids)} skin units {units}, '
            f'skin datagrams to {p.skin_address} port{"s" if len(ports) > 1 else ""} '
            f'{", ".join(str(port) for port in ports)} ({sent})')
        self.running = True
        self.loop_thread = threading.Thread(target=self.loop, daemon=True)
        self.loop_thread.start()

    def limits_check(self, p, joints):
        """Return the CommandCheck of the arm's limits (its URDF, joint_limits_file)."""
        path = p.joint_limits_file or default_joint_limits(p.urdf)
        try:
            entries = None if not path else read_limits_yaml(
                read_text(path, 'joint_limits_file'), f'joint_limits_file {path}')
            limits = joint_limits(joints, urdf_limits(read_text(p.urdf, 'urdf'), p.urdf),
                                  entries, [float('inf')], float('inf'), 'urdf')
        except ValueError as err:
            self.arm.close()
            raise StartupError(str(err)) from None
        self.get_logger().info(f'every command is checked against {limits.describe()}'
                               + ('' if path else ' (no acceleration limits: no '
                                  'joint_limits_file)'))
        return CommandCheck(limits)

    # --- inputs --------------------------------------------------------------------------

    def on_command(self, raw, info=None):
        """Take a command's CDR bytes: the usual layout directly, any other deserialized."""
        stamp_s = None if info is None else info['source_timestamp'] * 1e-9
        fields = self.command_layout.decode(raw)
        if fields is not None:
            self.on_command_values(fields['data'], stamp_s)
            return
        try:
            msg = messages.deserialize(raw, Float64MultiArray)
        except ValueError as err:
            self.get_logger().warn(f'command rejected: {err}', throttle_duration_sec=1.0)
            return
        self.on_command_values(np.asarray(msg.data, dtype=np.float64), stamp_s)

    def on_command_values(self, data, stamp_s=None):
        if data.shape != (len(self.joints),):
            self.get_logger().warn(
                f'command of {data.size} values rejected: expected {len(self.joints)} for '
                f'{self.joints}', throttle_duration_sec=1.0)
            return
        # np.count_nonzero, not np.all / np.any or their methods: a command comes every
        # millisecond
        if np.count_nonzero(np.isfinite(data)) != data.size:
            self.get_logger().warn(f'command with NaN or infinity rejected: {data.tolist()}',
                                   throttle_duration_sec=1.0)
            return
        limits = self.command_limits
        over = np.abs(data) > limits
        if np.count_nonzero(over):
            names = np.asarray(self.joints)[over].tolist()
            self.get_logger().warn(
                f'command {np.round(data[over], 3).tolist()} for {names} beyond their '
                f'velocity limits {limits[over].tolist()} rad/s: clamped',
                throttle_duration_sec=1.0)
        if not self.checked(data, time.time() if stamp_s is None else stamp_s):
            data = np.zeros(len(self.joints))     # strict: stopped until ~/recover
        command = np.zeros(self.arm.n_joints)
        command[self.command_index] = data
        with self.lock:
            self.last_command = command
            self.last_command_s = self.arm.time_s

    def checked(self, data, stamp_s):
        """Check a command as a real arm's controller does; return False to refuse it."""
        if self.tripped:
            self.check.held(np.zeros(len(self.joints)), stamp_s)
            return False
        broken = self.check.check(data, stamp_s, self.arm.positions[self.command_index],
                                  follows=self.follows)
        for kind in broken:
            if not self.violations[kind]:
                self.get_logger().warn(
                    f'a command broke the {kind} limits: {np.round(data, 4).tolist()} at '
                    f'{np.round(self.arm.positions[self.command_index], 3).tolist()} rad (said '
                    'once; /diagnostics counts them)')
            self.violations[kind] += 1
        if broken and self.settings.strict_limits:
            self.tripped = sorted(broken)
            self.check.held(np.zeros(len(self.joints)), stamp_s)
            self.get_logger().error(f'strict_limits: the arm stopped ({", ".join(self.tripped)} '
                                    'limit broken); commands are refused until ~/recover')
            return False
        return True

    def on_recover(self, request, response):
        """~/recover: accept commands again after strict_limits stopped the arm."""
        response.success = True
        response.message = (f'recovered from {", ".join(self.tripped)}' if self.tripped
                            else 'nothing to recover from')
        self.tripped = None
        self.get_logger().info(response.message)
        return response

    def publish_diagnostics(self):
        """Publish the counts of commands that broke each limit."""
        broken = sum(self.violations.values())
        msg = DiagnosticArray(status=[DiagnosticStatus(
            level=DiagnosticStatus.ERROR if self.tripped else
            DiagnosticStatus.WARN if broken else DiagnosticStatus.OK,
            name=f'{self.get_fully_qualified_name()}: command limits',
            message=(f'stopped: {", ".join(self.tripped)}; ~/recover' if self.tripped else
                     f'{broken} commands broke a limit'),
            values=[KeyValue(key=k, value=str(v)) for k, v in self.violations.items()])])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(msg)

    def check_source(self, info):
        """Warn when the commands come from more than one publisher at once."""
        # each publisher counts its own messages up: numbers that go back twice within
        # 0.1 s interleave two (the explorer and the mixer both commanding, say); once is
        # a publisher that started again
        number = info.get('publication_sequence_number')
        if number is None:
            return
        # a command that does not follow the last one taken (one lost on the way, or
        # another publisher's) is not judged against it
        self.follows = self.last_publication is not None and number == self.last_publication + 1
        if self.last_publication is not None and number <= self.last_publication:
            if self.arm.time_s - self.last_reversal_s < 0.1:
                self.get_logger().warn(
                    f'{self.count_publishers(messages.COMMANDS)} publishers of '
                    f'{self.command_sub.subscription.topic_name}: commands from two at once',
                    throttle_duration_sec=1.0)
            self.last_reversal_s = self.arm.time_s
        self.last_publication = number

    def on_touch(self, msg):
        try:
            events = load_touch_script('[' + msg.data + ']' if not msg.data.lstrip()
                                       .startswith('[') else msg.data, self.skin.su_ids)
        except TouchScriptError as err:
            self.get_logger().error(f'touch rejected: {err}')
            self.touch_result_pub.publish(String(data=touch_result_yaml(
                False, self.skin.su_ids, error=f'touch rejected: {err}')))
            return
        with self.lock:
            self.player = TouchScriptPlayer(self.skin, events, self.arm.time_s)
        self.get_logger().info(f'touch: {msg.data}')
        self.touch_result_pub.publish(String(data=touch_result_yaml(True, self.skin.su_ids,
                                                                    len(events))))

    def on_release(self, request, response):
        with self.lock:
            self.player = None
            self.skin.release()
        response.success, response.message = True, 'all hands taken away'
        return response

    def on_script(self, request, response):
        path = self.settings.touch_script
        if not path:
            response.success = False
            response.message = ('no touch_script set: ros2 param set /kuka_sim touch_script '
                                'FILE')
            return response
        try:
            events = load_touch_script(path, self.skin.su_ids)
        except TouchScriptError as err:
            response.success, response.message = False, str(err)
            return response
        with self.lock:
            self.player = TouchScriptPlayer(self.skin, events, self.arm.time_s)
        response.success = True
        response.message = f'playing {len(events)} touches from {path}'
        return response

    # --- the loop ------------------------------------------------------------------------

    def loop(self):
        """Step the world at the sim's pace until the node shuts down."""
        dt = self.arm.time_step_s
        self.js_every = max(1, round(1.0 / (self.settings.joint_state_rate_hz * dt)))
        self.clock_every = max(1, round(1.0 / (self.settings.clock_rate_hz * dt)))
        self.poses_every = max(1, round(0.01 / dt))
        wall_start, sim_start = time.monotonic(), self.arm.time_s
        step = 0
        while self.running and rclpy.ok():
            step += 1
            try:
                # the commander answers joint states: wait after each one published
                if self.commander_waited and (step - 1) % self.js_every == 0:
                    self.wait_for_answer()
                self.step_once()
                self.publish_step(step)
            except Exception:  # noqa: B902  the context may go away while shutting down
                if not rclpy.ok() or not self.running:
                    return
                raise
            rtf = self.settings.real_time_factor
            if rtf > 0.0:
                ahead = (self.arm.time_s - sim_start) / rtf - (time.monotonic() - wall_start)
                if ahead > 0.0:
                    time.sleep(ahead)
                elif ahead < -0.05:
                    # far behind: do not try to catch up in a burst
                    wall_start, sim_start = time.monotonic(), self.arm.time_s

    def publish_step(self, step):
        """Publish /clock, /joint_states and the unit poses when their turn has come."""
        now = self.arm.time_s
        if step % self.clock_every == 0:
            self.clock_pub.publish(Clock(clock=time_msg(now)))
        if step % self.js_every == 0:
            q, v, e = self.arm.joint_states()
            index = self.command_index
            self.joint_state_pub.publish(self.state_layout.encode(
                stamp_ns=round(now * 1e9), position=q[index], velocity=v[index],
                effort=e[index]))
        if step % self.poses_every == 0:
            values = np.hstack([self.skin.positions, self.skin.normals()])
            self.poses_pub.publish(messages.to_multiarray(values, ('unit', 'value')))

    def wait_for_answer(self):
        """
        Lockstep: wait (wall time) for the commander's answer to the last joint state.

        Whoever commanded the arm answers each joint state with a command (the explorer,
        the mixer on each skin frame); should none come within ``lockstep_timeout_s``,
        the commander is taken to be gone and the sim runs free until the next command.
        """
        deadline = time.monotonic() + self.settings.lockstep_timeout_s
        while self.running:
            left = deadline - time.monotonic()
            if left <= 0.0:
                self.commander_waited = False
                self.get_logger().info(
                    f'lockstep: no command for {self.settings.lockstep_timeout_s:g} s of wall '
                    'time: running free until the next one')
                return
            # a wait set may wake without a message: only a command taken is an answer
            if self.command_sub.wait(min(left, 0.1)) and self.take_commands():
                return

    def take_commands(self):
        """Take every command that came, in order; return how many."""
        count = 0
        taken = self.command_sub.take_with_info()
        while taken is not None:
            count += 1
            self.check_source(taken[1])
            self.on_command(taken[0], taken[1])   # in order: each bad one is rejected and logged
            # in lockstep, a commander is waited for from now on
            self.commander_waited = self.settings.lockstep
            taken = self.command_sub.take_with_info()
        return count

    def step_once(self):
        """Apply the command (or stop on timeout), step physics, send the skin's samples."""
        timeout = self.settings.command_timeout_s
        self.take_commands()
        with self.lock:
            if self.arm.time_s - self.last_command_s > timeout:
                if not self.stopped_by_timeout and np.any(self.last_command):
                    # said when it stops a moving arm, not when a still one stays still
                    self.get_logger().warn(f'no command for {timeout:g} s: stopping the arm')
                self.stopped_by_timeout = True
                self.arm.stop()
                self.applied_command = None
            elif self.last_command is not self.applied_command:
                # each command is a new array (on_command_values), checked and clamped
                # once, not again on every step it stays the last
                self.stopped_by_timeout = False
                self.arm.command_velocity(self.last_command)
                self.applied_command = self.last_command
            if self.player is not None:
                self.player.step(self.arm.time_s)
            self.arm.step()
            if np.count_nonzero(self.arm.held):
                self.get_logger().warn(
                    f'joints {[self.arm.joint_names[k] for k in np.flatnonzero(self.arm.held)]}'
                    ' driven past their velocity limits by the others: held at them',
                    throttle_duration_sec=1.0)
            self.skin.update()
            frame = self.skin.sample()
            stuck = self.settings.stuck_unit
            if stuck or self.stuck.units:
                self.stick(frame, (stuck,) if stuck else ())
        self.sequence += 1
        self.datagrams.encode(self.sequence, int(round(self.arm.time_s * 1e6)),
                              frame.accel_counts, frame.proximity_ticks, frame.temperature_counts)
        try:
            self.sender.send()
        except OSError as err:
            self.get_logger().error(f'skin datagram not sent: {err}', throttle_duration_sec=5.0)

    def check_stuck_unit(self, parameters):
        """Refuse a stuck_unit that is no unit of this skin (0: none)."""
        for parameter in parameters:
            if parameter.name == 'stuck_unit' and parameter.value and self.stuck.unknown(
                    [parameter.value]):
                return SetParametersResult(
                    successful=False, reason=f'stuck_unit {parameter.value} is no unit of '
                    f'this skin (units {self.skin.su_ids[0]}..{self.skin.su_ids[-1]}; 0: none)')
        return SetParametersResult(successful=True)

    def stick(self, frame, units):
        """Hold the stuck unit's samples in frame (stuck_unit); say a change once."""
        if units != self.stuck.units:
            self.get_logger().info(f'stuck_unit: the sensors of unit {units[0]} are stuck'
                                   if units else 'stuck_unit: no sensor is stuck')
        self.stuck.apply(frame, units)

    def close(self):
        self.running = False
        if self.loop_thread.is_alive():
            self.loop_thread.join(timeout=2.0)
        self.socket.close()
        self.reader.close()
        self.arm.close()


def main(args=None):
    return run(KukaSim, args)


if __name__ == '__main__':
    raise SystemExit(main())
