"""
pose_explorer: explores poses and sends their tiles to the map server (II-B).

``~/explore`` (std_srvs/Trigger) explores the current pose, ``~/explore_key_poses`` moves
to each pose of ``key_poses_file`` (a YAML list of ``{joint name: position}``) and
explores it, ``~/return_to_pose`` drives the arm back to the last explored pose. The
exploration itself (the patterns, the records, eq. 6 or the regression, the retries and
aborts) is ``core.exploration``'s, over a port to the arm and the skin
(``nodes.pose_explorer_port``); the tile goes to the map server on
``/sensory_motor_map/new_tile`` and the answer says what was stored, or why nothing was.
Progress goes to ``~/progress`` (std_msgs/String) and the log.

While it explores, it alone commands the arm: it switches the reflex mixer off through
the mixer's ``~/react`` service first, renews that quiet lease every 0.2 s (of sim time
or of wall time, whichever comes first, and at once when the clock went back), and
restores the mixer afterwards; should the explorer die, the lease lapses and the mixer
reacts again by itself.

One session runs at a time, in an executor thread of its own: a request that comes
meanwhile is answered at once with success false and what the session is doing
(``already exploring (pose 2/3)``). The unit list is taken only from the node that
publishes the skin frames (``skin_reflex.ros.sources``).
"""

import math
import threading
import time
import uuid

import numpy as np
from rcl_interfaces.msg import ParameterType, SetParametersResult
from rcl_interfaces.srv import GetParameters
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from skin_reflex.core.exploration import (check_excitation, check_weight_method,
                                          Exploration, ExplorationAborted, pattern_of)
from skin_reflex.core.pattern import PatternError
from skin_reflex.nodes.pose_explorer_port import ExplorationPort
from skin_reflex.ros import messages
from skin_reflex.ros.node_main import last_words, run, StartupError, use_sim_time_by_default
from skin_reflex.ros.parameters.schema import declare_table, joint_names
from skin_reflex.ros.parameters.tables import POSE_EXPLORER
from skin_reflex.ros.polling import helper_arguments, helper_name, HELPER_OPTIONS
from skin_reflex.ros.skin_branches import SkinBranches
from skin_reflex.ros.sources import from_publisher_of, SourcedInputs
from skin_reflex.wire.exploration_trace import write_trace
from skin_reflex.wire.joint_limits import read_limits_yaml
from skin_reflex.wire.poses import load_poses
from skin_reflex.wire.progress import aborted_line
from skin_reflex.wire.tile_message import parse_tile_result, tile_to_yaml
from skin_reflex.wire.untrusted import read_text
from std_msgs.msg import Float64MultiArray, String, UInt16MultiArray
from std_srvs.srv import SetBool, Trigger

# how often the mixer's quiet lease is renewed while exploring (sim time; the lease is
# the mixer's quiet_lease_s, 1 s by default)
MIXER_RENEWAL_S = 0.2
# a react request the mixer does not answer within MIXER_ANSWER_S is sent again, up to
# MIXER_TRIES requests: one written before the middleware has matched the mixer's reader
# of them is lost (the graph says "ready" a little earlier), and a mixer that never
# heard it would send its zero commands among the patterns
MIXER_TRIES = 3
MIXER_ANSWER_S = 2.0
# a move sent as the mixer's task asks at most this share of the mixer's max_velocity_rad_s
TASK_SPEED_SHARE = 0.95
TILE_ANSWER_S = 5.0     # the map server's answer to a tile, at the most


class PoseExplorer(Node):
    """Explores poses on request and sends their tiles."""

    # a session runs in one executor thread, requests are answered in the other
    executor_threads = 2

    def __init__(self):
        super().__init__('pose_explorer')
        clock_source = use_sim_time_by_default(self)
        self.settings = p = declare_table(self, POSE_EXPLORER)
        self.arm_limits = self.read_arm_limits(p.joint_limits_file)
        self.joint_names = joint_names(self, p.joint_name_map)
        # a pattern or method it could not explore with is refused at `ros2 param set`
        self.add_on_set_parameters_callback(self.validate_parameters)
        # the answers (tile results, the mixer's) come through a second node with its own
        # executor, so that they keep flowing while a session runs. /clock comes through
        # this node's clock thread (skin_reflex.ros.sim_clock), which sets both nodes'
        # clocks. The 1 kHz streams are subscribed during a session only (the port)
        self.data = Node(helper_name(self, 'data'), context=self.context,
                         cli_args=helper_arguments(self, 'data'), **HELPER_OPTIONS)
        clock_source.attach_clock(self.data.get_clock())
        self.data_executor = SingleThreadedExecutor(context=self.context)
        self.data_executor.add_node(self.data)
        self.branches = SkinBranches()      # the union of the skin's branches
        self.units_lock = threading.Lock()  # the inputs' thread writes them, a session reads
        self.units_changed_s = -math.inf
        self.command_pub = self.create_publisher(Float64MultiArray, messages.COMMANDS,
                                                 messages.RELIABLE)
        self.last_command = []      # the last command an exploration sent
        self.command_lock = threading.Lock()    # a command, and the stop as the node closes
        self.closing = False
        self.tile_pub = self.create_publisher(String, messages.NEW_TILE, messages.RELIABLE)
        self.progress_pub = self.create_publisher(String, '~/progress', 10)
        self.results = {}
        # the unit list only from the node that sends the skin frames
        self.inputs = SourcedInputs(self, 'inputs')
        self.inputs.subscribe(UInt16MultiArray, messages.SKIN_UNITS, messages.UNIT_LISTS,
                              self.on_units, from_publisher_of(messages.SKIN_PROXIMITY,
                                                               'skin frames'), 'a unit list',
                              with_publisher=True)
        self.inputs.start()
        self.data.create_subscription(String, messages.TILE_RESULT, self.on_tile_result, 10)
        self.mixer = p.mixer_node
        self.react_client = self.data.create_client(SetBool, f'{self.mixer}/react')
        # ~/move_to and ~/return_to_pose move the arm as the mixer's task: its skin protects
        # the arm on the way
        self.task_pub = self.create_publisher(Float64MultiArray, f'{self.mixer}/task_commands',
                                              messages.RELIABLE)
        self.mixer_params = self.data.create_client(GetParameters,
                                                    f'{self.mixer}/get_parameters')
        # one session at a time; a request meanwhile is answered at once (another thread)
        self.session_lock = threading.Lock()
        self.activity = ''      # what the running session does, for those answers
        requests = ReentrantCallbackGroup()
        self.explore_srv = self.create_service(Trigger, '~/explore', self.on_explore,
                                               callback_group=requests)
        self.key_srv = self.create_service(Trigger, '~/explore_key_poses', self.on_key_poses,
                                           callback_group=requests)
        self.return_srv = self.create_service(Trigger, '~/return_to_pose', self.on_return,
                                              callback_group=requests)
        self.move_srv = self.create_service(Trigger, '~/move_to', self.on_move_to,
                                            callback_group=requests)
        self.exploration = None
        self.explored_pose = None
        self.mixer_quiet = False
        self.quiet_renewed_s = self.quiet_renewed_wall_s = -math.inf
        self.data_thread = threading.Thread(target=self.spin_data, daemon=True)
        self.data_thread.start()
        try:
            pattern_of(p)
            check_weight_method(p.weight_method)
            check_excitation(p.excitation, p.weight_method)
        except ValueError as err:      # a PatternError too
            raise StartupError(str(err)) from None

    def validate_parameters(self, parameters):
        """Refuse values the explorer could not explore with, saying why."""
        values = dict(vars(self.settings))
        values.update({p.name: p.value for p in parameters})
        try:
            pattern_of(values)
            check_weight_method(values['weight_method'])
            check_excitation(values['excitation'], values['weight_method'])
        except ValueError as err:      # a PatternError too
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    # --- answers ---------------------------------------------------------------------------

    def on_units(self, msg, publisher):
        with self.units_lock:
            try:
                if self.branches.on_units(msg):
                    self.units_changed_s = time.monotonic()
                    names = self.branches.names()
                    self.get_logger().info(f'{len(self.branches.su_ids)} skin units' + (
                        f' (branches {names})' if names != [''] else ''))
            except ValueError as err:
                self.get_logger().error(f'skin unit list from {publisher.node} refused: {err}')

    def on_tile_result(self, msg):
        try:
            result = parse_tile_result(msg.data)
            self.results[result['id']] = result
        except ValueError as err:
            self.get_logger().warn(f'tile result not understood: {err}',
                                   throttle_duration_sec=2.0)

    def spin_data(self):
        try:
            self.data_executor.spin()
        except Exception:  # noqa: B902  Ctrl-C shuts the context down under the executor
            if self.context.ok():
                raise

    def close(self):
        self.closing = True          # an exploration that runs commands nothing more
        with self.command_lock:
            moved = any(self.last_command)
        if moved:
            # a velocity controller keeps the last command it got: stopped on every way out
            last_words(self, self.command_pub,
                       Float64MultiArray(data=[0.0] * len(self.last_command)))
            print('[pose_explorer] shut down while commanding the arm: zero velocity sent',
                  flush=True)
        self.inputs.close()
        self.data_executor.shutdown(timeout_sec=1.0)
        # its thread out of the middleware before the node it waits on goes
        self.data_thread.join(timeout=1.0)
        self.data.destroy_node()

    def progress(self, text):
        self.get_logger().info(text)
        self.progress_pub.publish(String(data=text))

    def read_arm_limits(self, path):
        """Return {joint: (max acceleration, max jerk)} of a joint_limits.yaml (None: none)."""
        if not path:
            return {}
        try:
            entries = read_limits_yaml(read_text(path, 'joint_limits_file'),
                                       f'joint_limits_file {path}')
        except ValueError as err:
            raise StartupError(str(err)) from None
        return {joint: (entry.get('max_acceleration') if entry.get('has_acceleration_limits')
                        else None,
                        entry.get('max_jerk') if entry.get('has_jerk_limits') else None)
                for joint, entry in entries.items()}

    # --- the mixer, kept quiet while a session runs ------------------------------------------

    def set_mixer(self, react):
        """Switch the mixer's reactions; return True if it answered, None if there is none."""
        if not self.react_client.wait_for_service(timeout_sec=1.0):
            return None
        answered = False
        for _ in range(MIXER_TRIES):
            done = threading.Event()
            future = self.react_client.call_async(SetBool.Request(data=react))
            future.add_done_callback(lambda _: done.set())
            answered = done.wait(MIXER_ANSWER_S) and future.result() is not None
            if answered:
                break
            self.react_client.remove_pending_request(future)
        self.mixer_quiet = answered and not react
        self.quiet_renewed_s = messages.clock_s(self.data)
        self.quiet_renewed_wall_s = time.monotonic()
        return answered

    def keep_mixer_quiet(self):
        """
        Renew the mixer's quiet lease (its quiet_lease_s, 1 s by default) while exploring.

        Every MIXER_RENEWAL_S of sim time or of wall time, whichever comes first, and at
        once when the clock went back: no jump of the clock may let the lease lapse.
        """
        now, wall = messages.clock_s(self.data), time.monotonic()
        due = (now - self.quiet_renewed_s >= MIXER_RENEWAL_S or now < self.quiet_renewed_s
               or wall - self.quiet_renewed_wall_s >= MIXER_RENEWAL_S)
        if self.mixer_quiet and due:
            self.react_client.call_async(SetBool.Request(data=False))   # no need to wait
            self.quiet_renewed_s, self.quiet_renewed_wall_s = now, wall

    # --- sessions ------------------------------------------------------------------------------

    def session(self, body, activity, as_task=False):
        """
        Run body(exploration, joints) with the mixer quiet; return (ok, its text).

        ``as_task``: a move, sent to the reflex mixer as its task (the mixer reacts meanwhile)
        where a mixer takes tasks; else the explorer alone commands the arm, the mixer quiet.
        One at a time: while one runs, another is answered at once, saying what this one
        does (``activity``, kept up to date in ``self.activity``).
        """
        if not self.session_lock.acquire(blocking=False):
            return False, f'already {self.activity}: one request at a time'
        try:
            self.activity = activity
            if as_task and self.task_pub.get_subscription_count() > 0:
                return self.task_session(body)
            if as_task:
                self.get_logger().info(f'no reflex mixer takes {self.task_pub.topic_name}: '
                                       'moving the arm without one')
            return self.quiet_session(body)
        finally:
            self.activity = ''
            self.session_lock.release()

    def task_session(self, body):
        """Run body with the commands as the mixer's task; return (ok, text)."""
        speed = self.mixer_speed()
        port = ExplorationPort(self, self.branches, self.units_lock, lambda: None,
                               task_pub=self.task_pub,
                               task_speed=TASK_SPEED_SHARE * speed if speed else float('inf'))
        return self.run_session(body, port, mixer_quiet=False)

    def mixer_speed(self):
        """Return the mixer's max_velocity_rad_s (what it passes of a task), or None."""
        if not self.mixer_params.wait_for_service(timeout_sec=1.0):
            return None
        done = threading.Event()
        future = self.mixer_params.call_async(GetParameters.Request(
            names=['max_velocity_rad_s']))
        future.add_done_callback(lambda _: done.set())
        if not done.wait(MIXER_ANSWER_S) or future.result() is None:
            self.mixer_params.remove_pending_request(future)
            return None
        values = future.result().values
        return values[0].double_value if values and \
            values[0].type == ParameterType.PARAMETER_DOUBLE else None

    def quiet_session(self, body):
        """Run body with the skin subscribed and the mixer quiet; return (ok, text)."""
        mixer_quiet = self.set_mixer(False)
        if mixer_quiet is None:
            self.get_logger().info(f'no reflex mixer on {self.mixer}/react: exploring '
                                   'without one')
        elif not mixer_quiet:
            # it is there and may command the arm: exactly one node commands it
            text = (f'the reflex mixer does not answer on {self.mixer}/react '
                    f'({MIXER_TRIES} requests, {MIXER_ANSWER_S:g} s each): not moving the arm '
                    'while it may command it')
            self.progress(aborted_line(text))
            return False, f'nothing stored: {text}'
        port = ExplorationPort(self, self.branches, self.units_lock, self.keep_mixer_quiet)
        return self.run_session(body, port, mixer_quiet)

    def run_session(self, body, port, mixer_quiet):
        """Run body over a port; return (ok, text); the mixer reacts again after."""
        joints = None
        exploration = Exploration(port, self.settings, self.joint_names, self.get_logger())
        exploration.arm_limits = self.arm_limits
        try:
            port.wait_for_skin(10.0)
            port.next_tick(10.0)
            joints = list(self.settings.joints) or list(port.last_js.name)
            return True, body(exploration, joints)
        except (ExplorationAborted, PatternError, ValueError) as err:
            if joints is not None and not self.closing:    # (closing: close() stops it)
                port.command([0.0] * len(joints))
            self.progress(aborted_line(err))
            return False, f'nothing stored: {err}'
        except Exception:  # noqa: B902  Ctrl-C shuts the context down mid-exploration
            if self.context.ok():
                raise
            # the context is gone: close() sends the stop from a context of its own
            print('[pose_explorer] shut down while exploring: nothing stored', flush=True)
            return False, 'nothing stored: the node shut down'
        finally:
            port.close()
            if exploration.explored_pose is not None:
                self.explored_pose = exploration.explored_pose
            if mixer_quiet and self.context.ok():
                self.set_mixer(True)

    def store(self, exploration, joints, label):
        """Explore the pose; write its trace, send its tile; return what the server said."""
        tile, records = exploration.explore_pose(joints, label)
        if self.settings.trace_dir and records:
            write_trace(self.settings.trace_dir, tile, records, joints)
        return self.send_tile(tile)

    def send_tile(self, tile):
        request_id = uuid.uuid4().hex
        self.tile_pub.publish(String(data=tile_to_yaml(tile, request_id)))
        deadline = time.monotonic() + TILE_ANSWER_S
        while time.monotonic() < deadline:
            self.keep_mixer_quiet()
            if request_id in self.results:
                result = self.results.pop(request_id)
                self.progress(result['message'])
                if not result['stored']:
                    raise ExplorationAborted(result['message'])
                return result['message']
            time.sleep(0.01)
        raise ExplorationAborted('the map server did not answer (is map_server running?)')

    def on_explore(self, request, response):
        response.success, response.message = self.session(
            lambda exploration, joints: self.store(exploration, joints, 'pose'),
            'exploring the pose')
        return response

    def on_return(self, request, response):
        if self.explored_pose is None:
            response.success, response.message = False, 'no pose explored yet'
            return response

        def body(exploration, joints):
            exploration.move_to(joints, self.explored_pose)
            return 'back at the last explored pose'
        response.success, response.message = self.session(body, 'returning to the pose',
                                                          as_task=True)
        return response

    def on_move_to(self, request, response):
        target = [float(v) for v in self.settings.target_pose]
        if not target or not np.all(np.isfinite(target)):
            response.success = False
            response.message = ('no target_pose to move to: ros2 param set /pose_explorer '
                                'target_pose "[0.0, 0.5, ...]" (rad, in joint order)'
                                if not target else f'target_pose {target} is not finite')
            return response

        def body(exploration, joints):
            if len(target) != len(joints):
                raise ExplorationAborted(f'target_pose has {len(target)} positions for the '
                                         f'{len(joints)} joints {joints}')
            exploration.move_to(joints, dict(zip(joints, target)))
            return f'at the target pose {np.round(target, 3).tolist()}'
        response.success, response.message = self.session(body, 'moving to the target pose',
                                                          as_task=True)
        return response

    def on_key_poses(self, request, response):
        try:
            poses = load_poses(self.settings.key_poses_file)
        except ValueError as err:
            response.success, response.message = False, str(err)
            return response

        def body(exploration, joints):
            def activity(text):
                self.activity = text
            stored = []
            for n, (tile, records) in exploration.explore_key_poses(joints, poses, activity):
                if self.settings.trace_dir and records:
                    write_trace(self.settings.trace_dir, tile, records, joints)
                stored.append(self.send_tile(tile))
            return '; '.join(stored)
        response.success, response.message = self.session(
            body, f'exploring (pose 1/{len(poses)})')
        return response


def main(args=None):
    return run(PoseExplorer, args)


if __name__ == '__main__':
    raise SystemExit(main())
