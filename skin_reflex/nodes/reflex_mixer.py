"""
reflex_mixer: every unit's reactions (eq. 7) through the active tile into joint velocities (eq. 8).

On every ``/skin/proximity`` frame (1 kHz) the mixer (``core.mixer``: rho per unit and
modality, psi, eq. 7, eq. 8 or ``normal_dls``, the clamp and the safety rules) gives the
command published on ``/velocity_controller/commands``. A thread of its own waits on the
frames (``skin_reflex.ros.polling``) and reacts to the newest good one; in
``reflex_path`` the bridge of the process hands the newest frame over instead. The unit list
and the tiles come through a thread that takes each with its publisher
(``skin_reflex.ros.sources``): the list only from the bridge whose frames the mixer
reads, the tile only from ``map_server_node``. The executor serves parameters
(``psi.<modality>`` and the others), ``~/react`` (SetBool: off is a quiet lease of
``quiet_lease_s``), ``~/<modality>/activate``, ``inhibit`` and ``invert`` (Trigger), the
watchdog and the RViz markers (``nodes.reflex_mixer_markers``). One lock keeps them all apart.

Every command is one the arm accepts (``core.bounded_command``): the joints' bounds and
velocity limits come from ``robot_urdf``, their acceleration and jerk limits from
``joint_limits_file`` (else ``acceleration_limits_rad_s2``), their positions from
``/joint_states``; a task's joint velocities come on ``~/task_commands``. The loop takes
the newest of both with each frame. What bounds the command goes on ``~/status`` (YAML,
on change and every second) and ``/diagnostics``.
"""

import functools
import threading
import time
import traceback

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from skin_reflex.core import bounded_command, reaction
from skin_reflex.core.frame_path import FramePath
from skin_reflex.core.mixer import check_psi, check_tile, FRAME_WAIT_S, Mixer  # noqa: F401
from skin_reflex.nodes.reflex_mixer_markers import SkinMarkers
from skin_reflex.ros import messages
from skin_reflex.ros.cdr import FixedLayout
from skin_reflex.ros.node_main import last_words, run, StartupError, use_sim_time_by_default
from skin_reflex.ros.parameters.schema import declare_row, declare_table, joint_names
from skin_reflex.ros.parameters.tables import MODALITIES_PARAMETER, REFLEX_MIXER
from skin_reflex.ros.paths import default_joint_limits
from skin_reflex.ros.polling import PolledReader
from skin_reflex.ros.skin_branches import SkinBranches
from skin_reflex.ros.sources import from_node, from_publisher_of, resolve_node, SourcedInputs
from skin_reflex.wire import mixer_status
from skin_reflex.wire.joint_limits import joint_limits, read_limits_yaml, urdf_limits
from skin_reflex.wire.tile_message import array_digest, parse_tile_info
from skin_reflex.wire.untrusted import read_text
from std_msgs.msg import Float64MultiArray, String, UInt16MultiArray
from std_srvs.srv import SetBool, Trigger

LOOP_HUNG_S = 0.5    # the reaction loop silent this long (sim time): the executor stops the arm
STATUS_PERIOD_S = 1.0
# a shutdown while the arm moves ramps it to a stop for this long (wall time) at the most
CLOSE_RAMP_S = 2.0
# the quiet lease and the reaction loop are looked at this often: every executor wake-up
# holds the GIL the reaction loop needs
WATCHDOG_PERIOD_S = 0.25


def holding_lock(method):
    """Run a method with the node's lock held (executor callbacks vs. the 1 kHz loop)."""
    @functools.wraps(method)
    def locked(self, *args):
        with self.lock:
            return method(self, *args)
    return locked


class ReflexMixer(Node):
    """The paper's reaction controller of every unit, superposed and mapped."""

    def __init__(self, in_process_skin=False, **node_options):
        """
        Create the mixer, its subscriptions and its reaction loop.

        ``in_process_skin``: the skin bridge of the same process hands the frames over
        (``reflex_path``'s InProcessMixer); no skin frame subscription. ``node_options``
        go to rclpy's Node (``context``, ``parameter_overrides``).
        """
        super().__init__('reflex_mixer', **node_options)
        if bounded_command.missing_solver():
            raise StartupError(bounded_command.missing_solver())
        self.in_process_skin = in_process_skin
        use_sim_time_by_default(self)
        modalities = list(declare_row(self, MODALITIES_PARAMETER))
        self.settings = p = declare_table(self, [
            row for row in REFLEX_MIXER if row is not MODALITIES_PARAMETER
            and (not row.name.startswith('psi.') or row.name[4:] in modalities)])
        self.modalities = modalities
        # what a live change is refused for is refused at start too (but the number of
        # psi values, which waits for /skin/units)
        for m in modalities:
            problem = check_psi(f'psi.{m}', p[f'psi.{m}'], None)
            if problem:
                raise StartupError(problem)
        self.add_on_set_parameters_callback(self.validate_parameters)
        self.add_post_set_parameters_callback(self.apply_parameters)
        self.lock = threading.RLock()
        self.mixer = Mixer(p, modalities, {m: p[f'psi.{m}'] for m in modalities}, p.joints,
                           joint_names(self, p.joint_name_map), self.get_logger(),
                           self.get_fully_qualified_name())
        self.mixer.sim_time = self.get_clock().ros_time_is_active
        self.mixer.limits_for = self.limits_reader()
        self.branches = SkinBranches()      # the skin's branches: their lists and layouts
        self.path = FramePath(self.mixer)   # every frame's one way to a command
        self.tile_info = self.tile_info_text = None   # the last info parsed, and its text
        self.command_pub = self.create_publisher(Float64MultiArray, messages.COMMANDS,
                                                 messages.RELIABLE)
        self.command_layouts = {}
        self.markers = SkinMarkers(self, self.lock, self.mixer)
        # the unit list from the bridge the frames come from, the tile from the map server
        # only: the thread of these inputs takes each message with its publisher
        self.inputs = SourcedInputs(self, 'inputs')
        self.own_bridge = None   # reflex_path: the bridge of this process, handing its list
        self.inputs.subscribe(UInt16MultiArray, messages.SKIN_UNITS, messages.UNIT_LISTS,
                              self.on_units_topic, from_publisher_of(messages.SKIN_PROXIMITY,
                                                                     'skin frames'),
                              'a unit list', with_publisher=True)
        from_map_server = from_node(resolve_node(self, p.map_server_node))
        for msg_type, topic, callback, what in (
                (messages.Float32MultiArray, messages.ACTIVE_TILE, self.on_tile, 'a tile'),
                (String, messages.ACTIVE_TILE_INFO, self.on_tile_info, "a tile's info"),
                (messages.Float32MultiArray, messages.ACTIVE_TILE_JACOBIAN, self.on_jacobian,
                 "a tile's Jacobians")):
            self.inputs.subscribe(msg_type, topic, messages.LATCHED, callback, from_map_server,
                                  what)
        if not in_process_skin:
            self.inputs.start()     # in reflex_path, once the process's bridge is known
        # the 1 kHz skin frames (CDR bytes, read in place), polled by the reaction loop; the
        # accelerometer frames are taken with each proximity frame
        self.reader = PolledReader(self, 'skin')
        self.prox_sub = self.accel_sub = None
        if not in_process_skin:
            self.prox_sub = self.reader.subscribe(messages.Float32MultiArray,
                                                  messages.SKIN_PROXIMITY, messages.SENSOR,
                                                  raw=True)
            if 'vibration' in modalities:
                self.accel_sub = self.reader.subscribe(messages.Float32MultiArray,
                                                       messages.SKIN_ACCEL, messages.SENSOR,
                                                       raw=True)
        if 'temperature' in modalities:
            self.create_subscription(messages.Float32MultiArray, messages.SKIN_TEMPERATURE,
                                     self.on_temperature, messages.RELIABLE)
        # the arm's positions and a task's joint velocities, the newest taken with each frame
        # (the joint states as CDR bytes: only the newest is read, in place)
        self.js_sub = self.reader.subscribe(JointState, messages.JOINT_STATES, messages.SENSOR,
                                            raw=True)
        self.state_reader = messages.JointStateReader()
        # (~ of this node, not of the reader's own node)
        self.task_sub = self.reader.subscribe(
            Float64MultiArray, self.resolve_topic_name('~/task_commands'), messages.RELIABLE)
        self.status_pub = self.create_publisher(String, '~/status', messages.LATCHED)
        self.diag_pub = self.create_publisher(DiagnosticArray, messages.DIAGNOSTICS, 10)
        self.status_sent = None
        self.status_timer = self.create_timer(STATUS_PERIOD_S, self.on_status_timer)
        self.react_srv = self.create_service(SetBool, '~/react', self.on_react)
        self.psi_srvs = [self.create_service(Trigger, f'~/{m}/{action}',
                                             lambda req, resp, m=m, a=action:
                                             self.on_psi_action(m, a, resp))
                         for m in modalities for action in reaction.PSI_ACTIONS]
        self.time_jump = messages.on_time_jump_back(self, self.on_time_jump)
        self.watchdog = self.create_timer(WATCHDOG_PERIOD_S, self.on_watchdog)
        self.running = True
        self.loop_thread = threading.Thread(target=self.reaction_loop, daemon=True)
        self.loop_thread.start()
        self.get_logger().info(f'modalities {modalities}, reacting: {self.mixer.reacting}')

    def limits_reader(self):
        """
        Return limits_for(joints) of the robot's files, read once, now.

        A file that cannot be read makes every call raise, saying why: no motion.
        """
        p = self.settings
        try:
            urdf = urdf_limits(read_text(p.robot_urdf, 'robot_urdf'),
                               f'robot_urdf {p.robot_urdf}')
            entries, path = None, p.joint_limits_file or default_joint_limits(p.robot_urdf)
            if path:
                entries = read_limits_yaml(read_text(path, 'joint_limits_file'),
                                           f'joint_limits_file {path}')
        except ValueError as err:
            problem = str(err)
            self.get_logger().error(f'no motion: {problem}')
            self.mixer.limits_said = problem

            def refuse(joints):
                raise ValueError(problem)
            return refuse

        def limits_for(joints):
            limits = joint_limits(joints, urdf, entries, p.acceleration_limits_rad_s2,
                                  p.max_velocity_rad_s)
            self.get_logger().info(f'joint limits: {limits.describe()}')
            return limits
        return limits_for

    # --- parameters and services -----------------------------------------------------------

    def validate_parameters(self, parameters):
        # (a psi of another modality is not declared, one of another type not typed so:
        # rclpy refuses both)
        n = len(self.mixer.su_ids) if self.mixer.su_ids else None
        for p in parameters:
            problem = check_psi(p.name, p.value, n) if p.name.startswith('psi.') else None
            if problem:
                return SetParametersResult(successful=False, reason=problem)
        return SetParametersResult(successful=True)

    @holding_lock
    def apply_parameters(self, parameters):
        for p in parameters:
            if p.name.startswith('psi.'):
                self.mixer.set_psi(p.name[4:], p.value)
            elif p.name == 'react' and p.value:
                self.mixer.fresh_baselines(messages.clock_s(self))

    @holding_lock
    def on_time_jump(self, back_s):
        self.get_logger().warn(f'time jumped back {back_s:.3f} s (a bag played again?): '
                               'skin data and tile forgotten until fresh ones come')
        self.mixer.time_jumped(messages.clock_s(self))

    @holding_lock
    def on_psi_action(self, modality, action, response):
        values = self.mixer.psi_for(modality, action)
        result = self.set_parameters([Parameter(f'psi.{modality}', value=values.tolist())])[0]
        response.success = result.successful
        response.message = (f'{modality} {reaction.PSI_ACTION_DONE[action]}: psi = '
                            f'{np.round(values, 3).tolist()}'
                            if result.successful else result.reason)
        self.get_logger().info(response.message)
        return response

    @holding_lock
    def on_react(self, request, response):
        now = messages.clock_s(self)
        response.success = True
        if request.data:
            self.mixer.react_again(now)
            self.set_parameters([Parameter('react', value=True)])
            response.message = 'reacting'
        else:
            command, renewed = self.mixer.quiet(now)
            self.publish_command(command)
            response.message = (f'quiet: not commanding the arm for '
                                f'{self.settings.quiet_lease_s:g} s unless asked again')
            if renewed:
                return response        # a renewal: no log line every quarter second
        self.get_logger().info(response.message)
        return response

    @holding_lock
    def on_watchdog(self):
        self.mixer.sim_time = self.get_clock().ros_time_is_active
        if self.branches.held and self.branches.take_held():
            self.units_changed()      # a bridge's new list, once its old frames stopped
        self.publish_command(self.mixer.watchdog(messages.clock_s(self), LOOP_HUNG_S))

    @holding_lock
    def on_status_timer(self):
        self.publish_status(force=True)

    def publish_status(self, force=False):
        """Publish ~/status when it changed (force: also when not), with /diagnostics."""
        status = self.mixer.status()
        if status == self.status_sent and not force:
            return
        self.status_sent = status
        self.status_pub.publish(String(data=mixer_status.status_text(status)))
        if force:
            calm = status['state'] in ('still', 'quiet', 'reflex', 'task', 'reflex and task')
            msg = DiagnosticArray(status=[DiagnosticStatus(
                level=DiagnosticStatus.OK if calm else DiagnosticStatus.WARN,
                name=f'{self.get_fully_qualified_name()}: command',
                message=status['state'] + (f': {status["why"]}' if status['why'] else ''),
                values=[KeyValue(key=k, value=str(v)) for k, v in status.items()])])
            msg.header.stamp = self.get_clock().now().to_msg()
            self.diag_pub.publish(msg)

    # --- inputs ------------------------------------------------------------------------------

    def on_units_topic(self, msg, publisher):
        """Take a bridge's unit list from /skin/units (in reflex_path, another bridge's)."""
        if publisher.node != self.own_bridge:
            self.on_units(msg, publisher.node)

    @holding_lock
    def on_units(self, msg, source=None):
        """Take a bridge's unit list (from ``source``, a node, when it came on the topic)."""
        try:
            changed = self.branches.on_units(msg)
        except ValueError as err:
            self.get_logger().error(f'skin unit list{f" from {source}" if source else ""} '
                                    f'refused: {err}')
            return
        if changed:
            self.units_changed()

    def units_changed(self):
        """Take the union of the branches' unit lists, as it is now."""
        su_ids, names = self.branches.su_ids, self.branches.names()
        self.path.set_units(su_ids, names, messages.clock_s(self))
        self.get_logger().info(f'{len(su_ids)} skin units: {su_ids}' + (
            f' (branches {names})' if names != [''] else ''))

    def frames(self, msgs, labels):
        """Return [(branch, array)] of the skin frames that fit (each other one said)."""
        if self.mixer.su_ids is None:
            return []
        return self.branches.read_each(msgs, labels, self.mixer.frame_warnings)

    @holding_lock
    def on_temperature(self, msg):
        self.path.on_temperature(self.frames([msg], ('unit',)), messages.clock_s(self))

    def on_tile(self, msg):
        # read, checked and digested outside the lock: the reaction loop goes on meanwhile
        try:
            tile = messages.from_multiarray(msg, ('unit', 'dof')).astype(np.float64)
            check_tile(tile)
            digest = array_digest(tile)
        except ValueError as err:
            self.get_logger().error(f'active tile refused, no motion from it: {err}',
                                    throttle_duration_sec=2.0)
            tile = digest = None
        with self.lock:
            self.mixer.set_tile(tile, messages.clock_s(self), digest)

    def on_jacobian(self, msg):
        try:
            jacobian = messages.from_multiarray(msg, ('unit', 'axis', 'dof')).astype(np.float64)
            digest = array_digest(jacobian)
            with self.lock:
                self.mixer.set_jacobian(jacobian, messages.clock_s(self), digest)
        except ValueError as err:     # MapError is one
            self.get_logger().error(f'active tile jacobian refused: {err}',
                                    throttle_duration_sec=2.0)
            with self.lock:
                self.mixer.set_jacobian(None, messages.clock_s(self))

    def on_tile_info(self, msg):
        if msg.data == self.tile_info_text:
            info = self.tile_info   # the same info again (each selection): YAML is slow to parse
        else:
            try:
                info = parse_tile_info(msg.data)
            except ValueError as err:
                self.get_logger().warn(f'active tile info ignored: {err}',
                                       throttle_duration_sec=2.0)
                info = None   # no tile info: the last complete tile, until it is too old
            self.tile_info, self.tile_info_text = info, msg.data if info is not None else None
        with self.lock:
            self.mixer.set_tile_info(info, messages.clock_s(self))

    # --- the 1 kHz loop --------------------------------------------------------------------

    def reaction_loop(self):
        """
        Wait for proximity frames and react to the newest; until the node closes.

        Whether the skin data are stale is judged here too, when no frame has come for
        ``stale_timeout_s``: a thread that was only late (a busy machine) finds its
        frames waiting and reacts to the newest, so no zero command falls between two
        reactions while frames arrive.
        """
        while self.running and self.context.ok():
            try:
                self.loop_once(self.mixer.loop_timeout_s())
            except Exception:  # noqa: B902  one bad frame must not end the reflexes
                if not (self.running and self.context.ok()):
                    return   # the context went away while shutting down
                # the watchdog sees no fresh frame and stops the arm
                self.get_logger().error(f'reaction failed:\n{traceback.format_exc()}',
                                        throttle_duration_sec=2.0)

    def loop_once(self, timeout_s):
        """Wait up to timeout_s for frames; react to them, or see whether they are stale."""
        if self.prox_sub.wait(timeout_s):
            frames = self.prox_sub.take_all()
            with self.lock:
                self.take_arm_inputs()
                self.on_proximity_frames(frames)
        else:
            self.no_frame()

    @holding_lock
    def no_frame(self):
        self.take_arm_inputs()
        self.publish_command(self.mixer.between_frames(messages.clock_s(self)))

    def take_arm_inputs(self):
        """Give the mixer the newest joint positions and task command (lock held)."""
        now = messages.clock_s(self)
        raw = self.js_sub.newest()
        if raw is not None:
            try:
                state = self.state_reader.read(raw)
            except ValueError as err:
                self.get_logger().warn(f'/joint_states ignored: {err}',
                                       throttle_duration_sec=2.0)
            else:
                self.mixer.set_joint_state(state.name, state.position, now)
        task = self.task_sub.newest()
        if task is not None:
            self.mixer.set_task(task.data, now)

    def on_proximity_frames(self, frames):
        """React to the newest good frame of those that came (each bad one is logged)."""
        # taken now, read only if the mixer reacts: quiet, the frames are dropped unread
        accel = self.accel_sub.take_all() if self.accel_sub is not None else None
        self.publish_command(self.path.on_frames(
            messages.clock_s(self), lambda: self.frames(frames, ('unit',)),
            None if accel is None else lambda: self.frames(accel, ('unit', 'axis')),
            len(frames)))

    def publish_command(self, command):
        """Publish a command (None: nothing), as CDR bytes of its layout."""
        if command is None:
            return
        self.publish_status()
        layout = self.command_layouts.get(command.size)
        if layout is None:
            layout = self.command_layouts[command.size] = FixedLayout(
                Float64MultiArray(), {'data': ('<f8', command.size)})
        self.command_pub.publish(layout.encode(data=command))

    def close(self):
        self.running = False
        self.loop_thread.join(timeout=1.0)
        self.ramp_to_stop()
        with self.lock:
            moving, zeros = self.mixer.moving(), self.mixer.zeros()
        if moving:
            # a velocity controller keeps the last command it got: the arm stops before
            # the mixer goes, on every way out (node_main calls this in its finally)
            last_words(self, self.command_pub, Float64MultiArray(data=zeros.tolist()))
            print('[reflex_mixer] shut down while commanding the arm: zero velocity sent',
                  flush=True)
        self.inputs.close()
        self.reader.close()

    def ramp_to_stop(self):
        """On the way out, ramp a moving arm to a stop at the loop's 1 kHz (while DDS lasts)."""
        end = time.monotonic() + CLOSE_RAMP_S
        while self.context.ok() and time.monotonic() < end:
            with self.lock:
                if self.mixer.ramp is None or not self.mixer.ramp.moving():
                    return
                self.mixer.settle('stopping', 'shutting down')
                self.mixer.box = None
                self.publish_command(self.mixer.output(self.mixer.zeros(), messages.clock_s(self),
                                                       force=True))
            time.sleep(0.001)


def main(args=None):
    return run(ReflexMixer, args)


if __name__ == '__main__':
    raise SystemExit(main())
