"""
pose_explorer: explores poses and sends their tiles to the map server (II-B).

``~/explore`` (std_srvs/Trigger) explores the current pose: each joint in turn plays
the pattern (``amplitude_rad_s``, ``frequency_hz``, ``duration_s``, ``window``) while
``/skin/accel`` and ``/joint_states`` are recorded from ``pre_s`` before to ``post_s``
after it; eq. 6 (``weight_method`` paper_eq6) or the regression turns each record into
one column of lateral weights, and the regression into one column of the units'
Jacobians, which every tile keeps (``normal_dls``, ``map compare``); the tile goes to the
map server on ``/sensory_motor_map/new_tile``. With ``excitation`` simultaneous (and
weight_method regression) every joint plays a pattern of its own at once, 2 s a pose,
and one record gives every column (``regress_simultaneous``). ``~/explore_key_poses`` moves to
each pose of ``key_poses_file`` (a YAML list of ``{joint name: position}``), explores it
and moves on; ``~/return_to_pose`` drives the arm back to the last explored pose.
Progress goes to ``~/progress`` (std_msgs/String) and the log; the answer says what was
stored, or why nothing was.

While it explores, it alone commands the arm: it switches the reflex mixer off through
the mixer's ``~/react`` service first, renews that quiet lease every 0.2 s (of sim time
or of wall time, whichever comes first, and at once when the clock went back), and
restores the mixer afterwards; should the explorer die, the lease lapses and the mixer
reacts again by itself.

One session (an exploration, the key poses, a return to the pose) runs at a time, in an
executor thread of its own: a request that comes meanwhile is answered at once with
success false and what the session is doing (``already exploring (pose 2/3)``). The unit
list is taken only from the node that publishes the skin frames
(``skin_reflex.ros.sources``); joint states that name a joint twice are ignored, and a
second publisher of ``/joint_states`` aborts the session, naming both.

When no skin frame comes for ``skin_timeout_s`` of sim time while a pattern plays, the
arm is stopped at once (an arm moving without its skin cannot tell a touch); should the
frames come back within ``SKIN_RESUME_S`` of wall time (a bridge that fell behind on a
busy machine), the joint's pattern is played again. An exploration aborts (no tile
stored, a zero command sent) when they do not, when fewer than 98 % of a record's frames
at ``skin_rate_hz`` arrive in the end, when a unit is touched (proximity above
``touch_threshold_ticks``) or a unit dies; a joint whose pattern was interrupted, or that
does not come back to the pose within ``return_tolerance_rad``, is retried up to
``max_retries`` times, then the exploration aborts.
"""

import math
import os
import threading
import time
import uuid

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from skin_reflex.core.pattern import (EXCITATIONS, ExplorationPattern, PatternError,
                                      SIMULTANEOUS_EDGE_S, simultaneous_patterns, WINDOWS)
from skin_reflex.core.regression import (METHOD_REGRESSION, regress_jacobians,
                                         regress_simultaneous)
from skin_reflex.core.smmap import Tile
from skin_reflex.core.weights import lateral_weights, METHOD_PAPER
from skin_reflex.core.yaml_file import load_yaml_text, read_yaml_file
from skin_reflex.nodes.map_server import tile_to_yaml
from skin_reflex.paths import share_path
from skin_reflex.ros import messages
from skin_reflex.ros.node_main import run, StartupError, use_sim_time_by_default
from skin_reflex.ros.params import (declare_table, JOINT_NAME_MAP, joint_names, Param,
                                    SCHEDULING, STRING_ARRAY)
from skin_reflex.ros.polling import (helper_arguments, helper_name, HELPER_OPTIONS,
                                     PolledReader)
from skin_reflex.ros.skin_branches import SkinBranches
from skin_reflex.ros.sources import from_publisher_of, SourcedInputs
from std_msgs.msg import Float64MultiArray, String, UInt16MultiArray
from std_srvs.srv import SetBool, Trigger


class ExplorationAborted(RuntimeError):
    """An exploration that had to stop; the message says why."""


class PatternInterrupted(ExplorationAborted):
    """A joint's pattern stopped half-way for a reason that has passed: play it again."""


PARAMETERS = (
    Param('joints', [], "joints to explore, in command order, the robot's names (empty: every "
          'joint of /joint_states)', read_only=True, list_type=STRING_ARRAY),
    JOINT_NAME_MAP,
    *SCHEDULING,
    Param('amplitude_rad_s', 0.4, 'pattern amplitude A', (0.01, 5.0)),
    Param('frequency_hz', 2.0, 'pattern frequency f', (0.1, 50.0)),
    Param('duration_s', 0.5, 'pattern length (whole periods)', (0.01, 10.0)),
    Param('window', 'rectangular', f'window F(t), one of {", ".join(WINDOWS)}'),
    Param('weight_method', METHOD_PAPER, f"{METHOD_PAPER} (the paper's eq. 6) or "
          f"{METHOD_REGRESSION} (least squares on the measured joint motion: each unit's "
          'Jacobian too, stored in the tile; best with window hann)'),
    Param('excitation', 'sequential', "sequential (each joint in turn, the paper's) or "
          'simultaneous (every joint at once, each at a frequency of its own, 2 s a pose; '
          'needs weight_method regression)'),
    Param('pre_s', 0.5, 'recording before the pattern', (0.0, 5.0)),
    Param('post_s', 0.5, 'recording after the pattern', (0.0, 5.0)),
    Param('max_velocity_rad_s', 1.0, 'the pattern must stay below this velocity',
          (0.01, 10.0)),
    Param('max_acceleration_rad_s2', 10.0, 'the pattern must stay below this acceleration',
          (0.01, 100.0)),
    Param('noise_floor_m_s2', 0.5, 'Ax + Ay + Az below this: the joint does not move the '
          'unit, weight 0', (0.0, 100.0)),
    Param('return_tolerance_rad', 0.02, 'a joint must come back this close to the pose',
          (1e-4, 1.0)),
    Param('max_retries', 1, 'retries of a joint that did not come back or whose pattern '
          'the skin interrupted', (0, 10)),
    Param('move_speed_rad_s', 0.4, 'speed of moves between poses', (0.01, 2.0)),
    Param('move_tolerance_rad', 0.003, 'a move ends this close to its target', (1e-4, 0.1)),
    Param('touch_threshold_ticks', 350.0, 'a touched unit aborts the exploration',
          (0.0, 1023.0)),
    Param('skin_rate_hz', 1000.0, "skin frame rate (the sim's 1 / time_step_s)",
          (10.0, 100000.0), read_only=True),
    Param('skin_timeout_s', 0.25, 'no skin frame for this long (sim time) while a pattern '
          'plays: stop the arm; play it again if the frames come back, else abort',
          (0.01, 10.0), read_only=True),
    Param('key_poses_file', '', 'YAML list of {joint: position} poses for '
          "~/explore_key_poses ('': the installed config/key_poses.yaml)",
          resolve=lambda node: share_path('config', 'key_poses.yaml')),
    Param('mixer_node', 'reflex_mixer', 'the reflex mixer to keep quiet while exploring '
          "(relative: in this node's namespace)", read_only=True),
    Param('trace_dir', '', "where to write each exploration's records (npz), for reports; "
          "'': none"),
)
# how often the mixer's quiet lease is renewed while exploring (sim time; the lease is
# the mixer's quiet_lease_s, 1 s by default)
MIXER_RENEWAL_S = 0.2
# a react request the mixer does not answer within MIXER_ANSWER_S is sent again, up to
# MIXER_TRIES requests: one written before the middleware has matched the mixer's reader
# of them is lost (the graph says "ready" a little earlier), and the demo once explored
# both poses beside a mixer that never heard it, its zero commands among the patterns
MIXER_TRIES = 3
MIXER_ANSWER_S = 2.0
# how long (wall time) skin frames that stopped mid-pattern are waited for before the
# exploration aborts: a bridge starved of the CPU for a moment catches up well within it
SKIN_RESUME_S = 2.0
# a session begins once no skin branch's unit list has come for this long (wall time):
# the bridges' latched lists arrive as each is discovered, a moment apart
UNITS_SETTLE_S = 0.5
WEIGHT_METHODS = (METHOD_PAPER, METHOD_REGRESSION)
# a record whose frames lagged its joint states this much says so (a busy machine)
LAG_SAID_S = 0.01
# the publishers of /joint_states are counted this often (wall time) while a session runs
JOINT_STATE_PUBLISHERS_S = 0.5
# parameter -> attribute, for the values read at start and those applied live
ATTRIBUTES = {
    'joints': 'joints', 'amplitude_rad_s': 'amplitude', 'frequency_hz': 'frequency',
    'duration_s': 'duration', 'window': 'window', 'pre_s': 'pre_s', 'post_s': 'post_s',
    'weight_method': 'weight_method', 'excitation': 'excitation',
    'max_velocity_rad_s': 'max_velocity', 'max_acceleration_rad_s2': 'max_acceleration',
    'noise_floor_m_s2': 'noise_floor', 'return_tolerance_rad': 'return_tolerance',
    'max_retries': 'max_retries', 'move_speed_rad_s': 'move_speed',
    'move_tolerance_rad': 'move_tolerance', 'touch_threshold_ticks': 'touch_threshold',
    'skin_rate_hz': 'skin_rate_hz', 'skin_timeout_s': 'skin_timeout_s',
    'key_poses_file': 'key_poses_file', 'mixer_node': 'mixer', 'trace_dir': 'trace_dir'}


class PoseExplorer(Node):
    """Plays the exploration pattern joint by joint and extracts the tile."""

    # a session runs in one executor thread, requests are answered in the other
    executor_threads = 2

    def __init__(self):
        super().__init__('pose_explorer')
        clock_source = use_sim_time_by_default(self)
        p = declare_table(self, PARAMETERS)
        for name, attribute in ATTRIBUTES.items():
            setattr(self, attribute, p[name])
        self.joints = list(self.joints)
        self.joint_names = joint_names(self, p['joint_name_map'])
        # a pattern or method it could not explore with is refused at `ros2 param set`
        self.add_on_set_parameters_callback(self.validate_parameters)
        self.add_post_set_parameters_callback(self.on_parameters)

        # the answers (unit list, tile results, the mixer's) come through a second node
        # with its own single-threaded executor, so that they keep flowing
        # while a service callback of this node runs a whole exploration. /clock comes
        # through this node's clock thread (skin_reflex.ros.sim_clock), which sets both
        # nodes' clocks. The 1 kHz streams are polled (skin_reflex.ros.polling) and only
        # subscribed during a session: an idle explorer costs nothing
        self.data = Node(helper_name(self, 'data'), context=self.context,
                         cli_args=helper_arguments(self, 'data'), **HELPER_OPTIONS)
        clock_source.attach_clock(self.data.get_clock())
        self.data_executor = SingleThreadedExecutor(context=self.context)
        self.data_executor.add_node(self.data)
        self.streams = None
        self.last_js = None
        self.su_ids = None
        self.branches = SkinBranches()      # the union of the skin's branches
        self.units_lock = threading.Lock()  # the data thread writes them, the session reads
        self.units_changed_s = -math.inf
        self.recording = None
        self.max_prox = None
        self.command_pub = self.create_publisher(Float64MultiArray, messages.COMMANDS,
                                                 messages.RELIABLE)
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
        self.react_client = self.data.create_client(SetBool, f'{self.mixer}/react')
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
        self.explored_pose = None
        self.moves_s = 0.0      # sim time of the moves to the pose (move_to)
        self.mixer_quiet = False
        self.quiet_renewed_s = -math.inf
        self.quiet_renewed_wall_s = -math.inf
        self.publishers_counted_s = -math.inf
        self.data_thread = threading.Thread(target=self.spin_data, daemon=True)
        self.data_thread.start()
        try:
            self.pattern()
        except PatternError as err:
            raise StartupError(str(err)) from None
        try:
            check_weight_method(self.weight_method)
            check_excitation(self.excitation, self.weight_method)
        except ValueError as err:
            raise StartupError(str(err)) from None

    def validate_parameters(self, parameters):
        """Refuse values the explorer could not explore with, saying why."""
        values = {name: getattr(self, attribute) for name, attribute in ATTRIBUTES.items()}
        values.update({p.name: p.value for p in parameters if p.name in ATTRIBUTES})
        try:
            pattern_of(values)
            check_weight_method(values['weight_method'])
            check_excitation(values['excitation'], values['weight_method'])
        except ValueError as err:      # a PatternError too
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def on_parameters(self, parameters):
        for p in parameters:
            if p.name in ATTRIBUTES and not self.describe_parameter(p.name).read_only:
                setattr(self, ATTRIBUTES[p.name], p.value)

    def pattern(self):
        """Return the exploration pattern of the parameters, checked against the limits."""
        return pattern_of({name: getattr(self, attribute)
                           for name, attribute in ATTRIBUTES.items()})

    # --- data --------------------------------------------------------------------------------

    def on_units(self, msg, publisher):
        with self.units_lock:
            try:
                if self.branches.on_units(msg):
                    self.su_ids = list(self.branches.su_ids)
                    self.units_changed_s = time.monotonic()
                    names = self.branches.names()
                    self.get_logger().info(f'{len(self.su_ids)} skin units' + (
                        f' (branches {names})' if names != [''] else ''))
            except ValueError as err:
                self.get_logger().error(f'skin unit list from {publisher.node} refused: {err}')

    def on_tile_result(self, msg):
        try:
            result = load_yaml_text(msg.data, 'tile result')
            self.results[str(result['id'])] = result
        except (ValueError, KeyError, TypeError) as err:
            self.get_logger().warn(f'tile result not understood: {err}',
                                   throttle_duration_sec=2.0)

    def spin_data(self):
        try:
            self.data_executor.spin()
        except Exception:  # noqa: B902  Ctrl-C shuts the context down under the executor
            if self.context.ok():
                raise

    def close(self):
        self.close_streams()
        self.inputs.close()
        self.data_executor.shutdown(timeout_sec=1.0)
        self.data.destroy_node()

    # --- the 1 kHz streams, polled during a session -----------------------------------------

    def open_streams(self):
        """Subscribe to joint states and skin frames (polled) for one session."""
        reader = PolledReader(self, 'streams')
        # every accelerometer frame is needed (a deep queue: none is lost between two
        # polls); every proximity frame too, for touch detection; of joint states the newest
        self.streams = {
            'reader': reader,
            'js': reader.subscribe(JointState, messages.JOINT_STATES, messages.LATEST,
                                   raw=True),
            'accel': reader.subscribe(messages.Float32MultiArray, messages.SKIN_ACCEL,
                                      messages.RECORDING, raw=True),
            'prox': reader.subscribe(messages.Float32MultiArray, messages.SKIN_PROXIMITY,
                                     messages.RECORDING, raw=True),
            'counts': {}, 'state_reader': messages.JointStateReader()}

    def close_streams(self):
        if self.streams is not None:
            self.streams['reader'].close()
            self.streams = None

    def frame_count(self):
        """Return how many accelerometer frames the stalest skin branch sent this session."""
        counts = self.streams['counts']
        return min((counts.get(name, 0) for name in self.branches.names()), default=0)

    def collect_frames(self):
        """Take the skin frames that arrived; keep them if a record is running."""
        accel_msgs = self.streams['accel'].take_all()
        prox_msgs = self.streams['prox'].take_all()
        with self.units_lock:
            if not len(self.branches):
                return
            counts, recording = self.streams['counts'], self.recording
            for msg in accel_msgs:
                try:
                    branch, values = self.branches.read(msg, ('unit', 'axis'))
                except ValueError as err:
                    self.get_logger().warn(f'skin frame ignored: {err}',
                                           throttle_duration_sec=2.0)
                    continue
                counts[branch.name] = counts.get(branch.name, 0) + 1
                if recording is not None:
                    recording['accel'].setdefault(branch.name, []).append(values)
            if recording is None:
                return
            for msg in prox_msgs:
                try:
                    branch, prox = self.branches.read(msg, ('unit',))
                except ValueError:
                    continue
                if self.max_prox is None or len(self.max_prox) != len(self.su_ids):
                    self.max_prox = np.full(len(self.su_ids), np.nan)
                self.max_prox[branch.rows] = np.fmax(self.max_prox[branch.rows], prox)

    def recorded_frames(self):
        """Return how many frames the running record holds of its stalest branch."""
        per_branch = self.recording['accel']
        return min((len(per_branch.get(name, ())) for name in self.branches.names()),
                   default=0)

    def next_tick(self, timeout_s=2.0):
        """
        Wait for the next /joint_states; return (sim time, {name: position}).

        The skin frames that arrived meanwhile are collected on the way.
        """
        deadline = time.monotonic() + timeout_s
        while True:
            self.keep_mixer_quiet()
            self.collect_frames()
            self.check_joint_state_publishers()
            raw = self.streams['js'].newest()
            if raw is not None:
                try:
                    state = self.streams['state_reader'].read(raw)
                    positions = messages.positions_by_name(state)
                    break
                except ValueError as err:
                    self.get_logger().warn(f'joint state ignored: {err}',
                                           throttle_duration_sec=2.0)
            left = deadline - time.monotonic()
            if left <= 0.0:
                raise ExplorationAborted('no /joint_states: is the arm running?')
            self.streams['js'].wait(min(left, 0.1))
        self.last_js = state
        if self.recording is not None:
            self.recording['js'].append((state.stamp_s, list(state.name),
                                         state.position.tolist()))
        return state.stamp_s, positions

    def check_joint_state_publishers(self):
        """Abort when /joint_states has more than one publisher (which one is the arm)."""
        now = time.monotonic()
        if now - self.publishers_counted_s < JOINT_STATE_PUBLISHERS_S:
            return
        self.publishers_counted_s = now
        topic = self.streams['js'].subscription.topic_name
        if self.count_publishers(topic) <= 1:
            return
        names = sorted({f'{info.node_namespace.rstrip("/")}/{info.node_name}'
                        for info in self.get_publishers_info_by_topic(topic)})
        raise ExplorationAborted(f'{topic} has {len(names)} publishers ({", ".join(names)}): '
                                 'the arm is moved by what one of them says, and the other '
                                 'may say something else; stop the other one')

    def wait_for_skin(self, timeout_s):
        """Wait (wall time) until the unit list is known and skin frames arrive."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.keep_mixer_quiet()
            self.collect_frames()
            # and no branch's unit list came for a moment: the others' are in too
            if self.su_ids and self.frame_count() and \
                    time.monotonic() - self.units_changed_s >= UNITS_SETTLE_S:
                return
            time.sleep(0.01)
        raise ExplorationAborted('no skin frames (/skin/units, /skin/accel): is the skin '
                                 'bridge running?')

    def command(self, velocities):
        self.command_pub.publish(Float64MultiArray(data=[float(v) for v in velocities]))

    def stop_arm(self, joints):
        self.command(np.zeros(len(joints)))

    # --- the procedure ---------------------------------------------------------------------------

    def progress(self, text):
        self.get_logger().info(text)
        self.progress_pub.publish(String(data=text))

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

    def session(self, body, activity):
        """
        Run body(joints) with the skin subscribed and the mixer quiet; return (ok, its text).

        One at a time: while one runs, another is answered at once, saying what this one
        does (``activity``, kept up to date in ``self.activity``).
        """
        if not self.session_lock.acquire(blocking=False):
            return False, f'already {self.activity}: one request at a time'
        try:
            self.activity = activity
            return self.quiet_session(body)
        finally:
            self.activity = ''
            self.session_lock.release()

    def quiet_session(self, body):
        """Run body(joints) with the skin subscribed and the mixer quiet; return (ok, text)."""
        mixer_quiet = self.set_mixer(False)
        if mixer_quiet is None:
            self.get_logger().info(f'no reflex mixer on {self.mixer}/react: exploring '
                                   'without one')
        elif not mixer_quiet:
            # it is there and may command the arm: exactly one node commands it
            text = (f'the reflex mixer does not answer on {self.mixer}/react '
                    f'({MIXER_TRIES} requests, {MIXER_ANSWER_S:g} s each): not moving the arm '
                    'while it may command it')
            self.progress(f'aborted: {text}')
            return False, f'nothing stored: {text}'
        joints = None
        self.open_streams()
        try:
            self.wait_for_skin(10.0)
            self.next_tick(10.0)
            joints = self.joints or list(self.last_js.name)
            return True, body(joints)
        except (ExplorationAborted, PatternError, ValueError) as err:
            if joints is not None:
                self.stop_arm(joints)
            self.progress(f'aborted: {err}')
            return False, f'nothing stored: {err}'
        except Exception:  # noqa: B902  Ctrl-C shuts the context down mid-exploration
            if self.context.ok():
                raise
            # nothing can be published any more: the arm's command timeout stops it
            print('[pose_explorer] shut down while exploring: nothing stored', flush=True)
            return False, 'nothing stored: the node shut down'
        finally:
            self.recording = None
            self.close_streams()
            if mixer_quiet and self.context.ok():
                self.set_mixer(True)

    def on_explore(self, request, response):
        response.success, response.message = self.session(
            lambda joints: self.explore_pose(joints, 'pose'), 'exploring the pose')
        return response

    def on_return(self, request, response):
        if self.explored_pose is None:
            response.success, response.message = False, 'no pose explored yet'
            return response

        def body(joints):
            self.move_to(joints, self.explored_pose)
            return 'back at the last explored pose'
        response.success, response.message = self.session(body, 'returning to the pose')
        return response

    def on_key_poses(self, request, response):
        try:
            poses = load_poses(self.key_poses_file)
        except ValueError as err:
            response.success, response.message = False, str(err)
            return response

        def body(joints):
            stored = []
            for n, pose in enumerate(poses, start=1):
                self.activity = f'exploring (pose {n}/{len(poses)})'
                # written with the map's names or the robot's
                pose = {self.joint_names.to_robot(j): v for j, v in pose.items()}
                unknown = sorted(set(pose) - set(joints))
                if unknown:
                    raise ExplorationAborted(f'pose {n} names unknown joints {unknown}')
                self.progress(f'pose {n}/{len(poses)}: moving there')
                self.move_to(joints, pose)
                stored.append(self.explore_pose(joints, f'pose {n}/{len(poses)}'))
            return '; '.join(stored)
        response.success, response.message = self.session(
            body, f'exploring (pose 1/{len(poses)})')
        return response

    def move_to(self, joints, pose, timeout_s=60.0):
        """
        Drive the joints to a pose ({name: position}) with a clamped P-controller.

        The sim time it took, the hold at the pose included, adds to ``moves_s``.
        """
        t0, q = self.next_tick()
        while True:
            error = np.array([pose.get(j, q[j]) - q[j] for j in joints])
            if np.max(np.abs(error)) < self.move_tolerance:
                break
            velocity = np.clip(3.0 * error, -self.move_speed, self.move_speed)
            self.command(velocity)
            t, q = self.next_tick()
            if t - t0 > timeout_s:
                raise ExplorationAborted(f'did not reach the pose in {timeout_s:g} s '
                                         f'(error {np.max(np.abs(error)):.3f} rad)')
        self.moves_s += self.hold(joints, 0.2) - t0

    def hold(self, joints, duration_s):
        """Hold the joints still for duration_s of sim time; return the sim time then."""
        t0, _ = self.next_tick()
        t = t0
        while t - t0 < duration_s:
            self.stop_arm(joints)
            t, _ = self.next_tick()
        return t

    def explore_pose(self, joints, label):
        """Explore the current pose; send its tile; return what the map server said."""
        if not self.su_ids:
            raise ExplorationAborted('no /skin/units: is the skin bridge running?')
        su_ids = list(self.su_ids)
        pattern = self.pattern()
        method, excitation = self.weight_method, self.excitation
        try:
            check_weight_method(method)     # live: set since the start
            check_excitation(excitation, method)
        except ValueError as err:
            raise ExplorationAborted(str(err)) from None
        # sim time from the arm's joint states: what a stray /clock says counts for nothing
        (started, q0), self.moves_s = self.next_tick(), 0.0
        pose = {j: q0[j] for j in joints}
        self.explored_pose = pose
        if excitation == 'simultaneous':
            lateral, jacobian, traces = self.explore_at_once(joints, pose, su_ids, label)
        else:
            lateral, jacobian, traces = self.explore_in_turn(joints, pose, su_ids, label,
                                                             pattern, method)
        # what the pose took, the moves back to it after each pattern excluded (issue #10)
        duration = max(self.last_js.stamp_s - started - self.moves_s, 0.0)
        # the map's names: a map explored on one robot serves another (joint_name_map)
        tile = Tile(su_ids, [self.joint_names.to_map(j) for j in joints],
                    [pose[j] for j in joints], lateral, duration,
                    method=method, jacobian=jacobian)
        self.write_trace(tile, traces, joints)
        return self.send_tile(tile)

    def explore_at_once(self, joints, pose, su_ids, label):
        """Every joint at once, each at its own frequency: one record, every column."""
        patterns = simultaneous_patterns(len(joints), self.amplitude, self.max_acceleration)
        record = self.play_until_back(joints, pose, dict(enumerate(patterns)),
                                      SIMULTANEOUS_EDGE_S, SIMULTANEOUS_EDGE_S,
                                      f'{label}: all {len(joints)} dofs at once')
        accel = fill_gaps(self.union_record(record, su_ids), su_ids, 'every joint')
        result = regress_simultaneous(*record_motion(record, joints, accel,
                                                     self.skin_rate_hz))
        self.say_lag(result, 'every joint')
        self.move_to(joints, pose)
        return result.lateral, result.jacobian, {}

    def explore_in_turn(self, joints, pose, su_ids, label, pattern, method):
        """Each joint in turn, the paper's: a record and a column of the tile each."""
        lateral = np.zeros((len(su_ids), len(joints)))
        jacobian = np.zeros((len(su_ids), 3, len(joints)))
        traces = {}
        for d, joint in enumerate(joints):
            record = self.play_until_back(joints, pose, {d: pattern}, self.pre_s,
                                          self.post_s, f'{label}: dof {d + 1}/{len(joints)} '
                                          f'{joint}')
            accel = fill_gaps(self.union_record(record, su_ids), su_ids, joint)
            # the Jacobian column of the joint that was excited (the others moved little),
            # by either method: the tile keeps it beside the lateral weights, so that a
            # map of the paper's weights serves normal_dls too and shows both against a URDF
            result = regress_jacobians(*record_motion(record, joints, accel,
                                                      self.skin_rate_hz))
            jacobian[:, :, d] = result.jacobian[:, :, d]
            self.say_lag(result, joint)
            if method == METHOD_REGRESSION:
                lateral[:, d] = result.lateral[:, d]
            else:
                lateral[:, d] = lateral_weights(accel, self.skin_rate_hz,
                                                pattern.frequency_hz,
                                                noise_floor_m_s2=self.noise_floor).weights
            traces[joint] = record
            self.move_to(joints, pose)
        return lateral, jacobian, traces

    def play_until_back(self, joints, pose, patterns, pre_s, post_s, line):
        """
        Play patterns {joint index: pattern} once the progress line is out; return the record.

        A pattern the skin interrupted, or one after which a joint did not come back to
        the pose, is played again (max_retries times), then the exploration aborts.
        """
        for attempt in range(self.max_retries + 1):
            self.progress(line + (f' (retry {attempt})' if attempt else ''))
            try:
                record = self.play(joints, patterns, pre_s, post_s)
            except PatternInterrupted as err:
                failure = str(err)
                self.get_logger().warn(failure)
                self.move_to(joints, pose)
                continue
            back = {joints[d]: abs(record['q_end'][joints[d]] - pose[joints[d]])
                    for d in patterns}
            worst = max(back, key=back.get)
            if back[worst] <= self.return_tolerance:
                return record
            failure = (f'{worst} did not come back to the pose within '
                       f'{self.return_tolerance:g} rad')
            self.get_logger().warn(f'{worst} ended {back[worst]:.4f} rad from the pose')
            self.move_to(joints, pose)
        raise ExplorationAborted(f'{failure} ({self.max_retries + 1} tries)')

    def union_record(self, record, su_ids):
        """Return a record's frames (frames x units x 3); abort if the units changed."""
        if record['accel'].shape[1] != len(su_ids):
            raise ExplorationAborted(
                f'the skin units changed while exploring ({len(su_ids)}, then '
                f'{record["accel"].shape[1]}): a skin branch came or went; explore again')
        return record['accel']

    def say_lag(self, result, what):
        if result.lag_s >= LAG_SAID_S:
            self.get_logger().info(f'{what}: the skin frames were {1000 * result.lag_s:.0f}'
                                   ' ms behind the joint states (aligned)')

    def play(self, joints, patterns, pre_s, post_s):
        """
        Play {joint index: pattern} with recording around it; return the record.

        Each pattern starts ``pre_s`` after the record does; the record ends ``post_s``
        after the longest.
        """
        self.collect_frames()   # older frames are not part of the record
        # the accelerometer frames of each branch; the union is made once it is done
        self.recording = {'accel': {}, 'js': [], 'command': []}
        self.max_prox = None
        t0, _ = self.next_tick()
        t = t0
        total = pre_s + max(p.duration_s for p in patterns.values()) + post_s
        velocity = np.zeros(len(joints))
        moving = ', '.join(joints[d] for d in patterns)
        last_frame_t, frames = t0, self.frame_count()
        while t - t0 < total:
            velocity[:] = 0.0
            for d, pattern in patterns.items():
                velocity[d] = pattern.velocity(t - t0 - pre_s)
            self.command(velocity)
            self.recording['command'].append((t, *velocity[list(patterns)].tolist()))
            t, q = self.next_tick()
            if self.frame_count() > frames:
                last_frame_t, frames = t, self.frame_count()
            elif t - last_frame_t > self.skin_timeout_s:
                self.stop_arm(joints)
                self.recording = None
                stopped = (f'skin frames stopped: none for {t - last_frame_t:.2f} s of sim '
                           f'time while {moving} moved')
                if not self.frames_resume(joints, frames):
                    raise ExplorationAborted(f'{stopped}, nor in {SKIN_RESUME_S:g} s after')
                raise PatternInterrupted(f'{stopped}; they came back: the pattern is '
                                         'played again')
            touched = (self.max_prox is not None
                       and np.nanmax(self.max_prox, initial=0.0) > self.touch_threshold)
            if touched:
                units = [u for u, p in zip(self.su_ids, self.max_prox)
                         if p > self.touch_threshold]
                raise ExplorationAborted(f'units {units} were touched while exploring')
        self.stop_arm(joints)
        expected = int(round(total * self.skin_rate_hz))
        deadline = time.monotonic() + 10.0
        while self.recorded_frames() < expected and time.monotonic() < deadline:
            self.keep_mixer_quiet()
            time.sleep(0.005)   # frames still on their way
            self.collect_frames()
        got = min(self.recorded_frames(), expected)
        record, self.recording = self.recording, None
        record['q_end'] = q
        if got < 0.98 * expected:
            raise ExplorationAborted(f'skin frames stopped: only {got} of {expected} in '
                                     f'{total:g} s')
        # frame k of every branch, side by side in the union's unit order
        per_branch = record['accel']
        record['accel'] = np.concatenate([np.stack(per_branch[name][:got])
                                          for name in self.branches.names()], axis=1)
        return record

    def frames_resume(self, joints, frames):
        """Hold the arm still; return True if skin frames come within SKIN_RESUME_S."""
        deadline = time.monotonic() + SKIN_RESUME_S
        while time.monotonic() < deadline:
            self.stop_arm(joints)      # a command a tick: a sim in lockstep goes on
            self.next_tick()
            if self.frame_count() > frames:
                return True
        return False

    def send_tile(self, tile):
        request_id = uuid.uuid4().hex
        self.tile_pub.publish(String(data=tile_to_yaml(tile, request_id)))
        deadline = time.monotonic() + 5.0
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

    def write_trace(self, tile, traces, joints):
        """Write each joint's record (the robot's joints, in tile.dof_names order)."""
        if not self.trace_dir:
            return
        os.makedirs(self.trace_dir, exist_ok=True)
        stamp = f'{int(time.time() * 1000)}'
        arrays = {'su_ids': np.array(tile.su_ids), 'joints': np.array(tile.dof_names),
                  'pose': tile.pose, 'lateral': tile.lateral}
        for d, (joint, record) in enumerate(traces.items()):
            arrays[f'accel_{d}'] = np.stack(record['accel']).astype(np.float32)
            arrays[f'command_{d}'] = np.array(record['command'])
            names = record['js'][0][1]
            # the record's joint states name the robot's joints, the tile the map's
            arrays[f'q_{d}'] = np.array([[t] + [pos[names.index(j)] for j in joints]
                                         for t, _, pos in record['js']])
        np.savez_compressed(os.path.join(self.trace_dir, f'exploration_{stamp}.npz'), **arrays)


def pattern_of(values):
    """Return the pattern of {parameter name: value}, checked against the limits."""
    return ExplorationPattern(values['amplitude_rad_s'], values['frequency_hz'],
                              values['duration_s'], values['window']).check_limits(
        values['max_velocity_rad_s'], values['max_acceleration_rad_s2'])


def check_excitation(excitation, method):
    """Raise ValueError for an excitation the explorer cannot explore with."""
    if excitation not in EXCITATIONS:
        raise ValueError(f'excitation {excitation!r} is not one of {list(EXCITATIONS)}')
    if excitation == 'simultaneous' and method != METHOD_REGRESSION:
        raise ValueError(f'excitation simultaneous needs weight_method {METHOD_REGRESSION} '
                         f'(eq. 6 takes one joint at a time), not {method!r}')


def check_weight_method(method):
    """Raise ValueError unless method is one the explorer knows."""
    if method not in WEIGHT_METHODS:
        raise ValueError(f'weight_method {method!r} is not one of {list(WEIGHT_METHODS)}')


def record_motion(record, joints, accel, rate_hz):
    """
    Return (times, joint positions, accel) of a record on the skin frames' time base.

    The frames carry no stamps: they are taken to follow each other at ``rate_hz`` from
    the record's first joint state on. The joint states (stamped; under load some are
    skipped, the explorer taking the newest) are interpolated onto those times.
    """
    t_js = np.array([t for t, _, _ in record['js']])
    names = record['js'][0][1]
    columns = [names.index(j) for j in joints]
    q_js = np.array([[positions[c] for c in columns] for _, _, positions in record['js']])
    t = t_js[0] + np.arange(len(accel)) / rate_hz
    q = np.column_stack([np.interp(t, t_js, q_js[:, k]) for k in range(len(joints))])
    return t, q, accel


def fill_gaps(accel, su_ids, joint, max_gap_fraction=0.02):
    """
    Return a record with its few NaN samples (a late frame) held from the one before.

    A unit missing from more than ``max_gap_fraction`` of the frames died: abort.
    """
    valid = np.isfinite(accel).all(axis=2)
    missing = 1.0 - valid.mean(axis=0)
    dead = [u for u, m in zip(su_ids, missing) if m > max_gap_fraction]
    if dead:
        raise ExplorationAborted(f'skin units {dead} died while exploring {joint} '
                                 f'(missing in {100 * missing.max():.0f} % of the frames)')
    filled = accel.copy()
    for n in range(len(filled)):
        gap = ~valid[n]
        if gap.any():
            filled[n, gap] = filled[n - 1, gap] if n else np.nanmean(accel[:, gap], axis=0)
    return filled


def load_poses(path):
    """Return the poses of a YAML file (a list of {joint: position}), or raise ValueError."""
    if not path:
        raise ValueError('no key_poses_file set')
    data = read_yaml_file(path, 'poses file')
    if isinstance(data, dict) and 'poses' in data:
        data = data['poses']
    if not isinstance(data, list) or not data:
        raise ValueError(f'poses file {path} must hold a non-empty list of '
                         '{joint name: position} maps')
    poses = []
    for n, pose in enumerate(data, start=1):
        if not isinstance(pose, dict) or not pose:
            raise ValueError(f'pose {n} of {path} is not a {{joint name: position}} map')
        try:
            values = {str(k): float(v) for k, v in pose.items()}
        except (TypeError, ValueError):
            raise ValueError(f'pose {n} of {path} holds a position that is not a number') \
                from None
        if not all(np.isfinite(list(values.values()))):
            raise ValueError(f'pose {n} of {path} holds NaN or infinity')
        poses.append(values)
    return poses


def main(args=None):
    return run(PoseExplorer, args)


if __name__ == '__main__':
    raise SystemExit(main())
