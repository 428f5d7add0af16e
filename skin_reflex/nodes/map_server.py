"""
map_server: holds the sensory-motor map and selects the active tile every 100 ms.

Loads ``map_file`` at start (default ``$ROS_HOME/skin_reflex/map.yaml``; no file there
is an empty map, a damaged or unreadable one is refused with its reason and the server
starts empty, never saving over it), stores tiles that arrive on
``/sensory_motor_map/new_tile`` (std_msgs/String, YAML: the tile with its su_ids and
dof_names) from ``explorer_node`` only (a tile from any other node is refused, with a
line naming it: ``skin_reflex.ros.sources``) and answers each on
``/sensory_motor_map/tile_result`` (String, YAML: ``id``, ``stored``, ``message``),
saving the map atomically after every new tile and on ``~/save``; ``~/clear`` empties
it and says what became of the file. Every ``select_period_s`` it picks the tile nearest to
``/joint_states`` (joints by name; ``joint_name_map`` says what a map joint is called on
this robot, see ``skin_reflex.core.joint_names``) and publishes, transient local:
``/sensory_motor_map/active_tile`` (Float32MultiArray, dims ``unit`` x ``dof``) and
``/sensory_motor_map/active_tile_info`` (String, YAML: index, distance, pose by joint name,
su_ids and dof_names: the row and column labels of the table, the tile's method and
whether it has Jacobians), and for a tile that has them
``/sensory_motor_map/active_tile_jacobian`` (dims ``unit`` x ``axis`` x ``dof``, m/rad,
each unit's frame). When no new joint state
has come for ``joint_state_timeout_s`` it stops publishing, so that the mixer's tile goes
stale and the arm stops.

With ``tile_blending`` (beyond the paper, off by default) the published table is the
blend of the ``blend_tiles`` nearest tiles (``SensoryMotorMap.blend``: inverse distance,
continuous in the pose), and the info lists them with their weights under ``blend``;
``index`` and ``distance`` stay the nearest tile's.

``tile_source`` (``explored`` by default, ``skin_model``, ``auto``) says where the
active tile comes from: with a calibrated skin model (``skin_model_file``, or what
``~/calibrate`` makes from the map's tiles and ``robot_urdf``, written beside the map
file) the server computes the model's tile at the newest joint state every period
(``core.model_tile``) and publishes it on the same topics, ``source: skin_model``,
index -1 and distance 0 in the info; ``auto`` does so only where no explored tile is
within ``model_distance_rad``. The model never comes from ``robot_description``: under
RViz that topic carries the sim's URDF, whose skin is the sim's ground truth.
``~/calibrate`` runs in an executor thread of its own, its work in a child process
(``nodes.map_server_skin_model``), beside the selection; a call while it runs is answered at
once ("busy"). A model that contradicts the explored tiles at some units gives those
no reflex (``silenced`` in the info, and ``/diagnostics``); one that does at most is
refused.

``/joint_states`` comes at 1 kHz and only the newest matters every 100 ms: it is read
with a polled subscription (``skin_reflex.ros.polling``), so the executor does not wake
for every message.
"""

import os
import threading

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from skin_reflex.core import bounded_command
from skin_reflex.core.counted_log import CountedWarning
from skin_reflex.core.smmap import EXPLORED, MapError, SensoryMotorMap, SKIN_MODEL
from skin_reflex.nodes import map_server_skin_model
from skin_reflex.ros import messages
from skin_reflex.ros.node_main import run, StartupError, use_sim_time_by_default
from skin_reflex.ros.parameters.schema import declare_table, joint_names
from skin_reflex.ros.parameters.tables import MAP_SERVER
from skin_reflex.ros.paths import default_map_file, default_urdf
from skin_reflex.ros.polling import PolledReader
from skin_reflex.ros.sources import from_node, resolve_node, SourcedInputs
from skin_reflex.wire.tile_message import tile_from_yaml, tile_result_text, TileInfoTexts
from std_msgs.msg import String
from std_srvs.srv import Trigger


# a change of the active tile is said at once, then at most this often with its count
TILE_CHANGES_S = 5.0


def plural(count, noun):
    """Return '1 tile' or '3 tiles'."""
    return f'{count} {noun}{"" if count == 1 else "s"}'


class MapServer(Node):
    """The sensory-motor map as a ROS node."""

    # ~/calibrate in one, the selection and the rest in another, and a third that answers
    # a second ~/calibrate at once ("busy") while the first runs
    executor_threads = 3

    def __init__(self):
        super().__init__('map_server')
        if bounded_command.missing_solver():    # the skin model is judged by normal_dls
            raise StartupError(bounded_command.missing_solver())
        use_sim_time_by_default(self)
        self.settings = p = declare_table(self, MAP_SERVER)
        self.joint_names = joint_names(self, p.joint_name_map)
        self.robot_joints = None      # the names of the last /joint_states
        self.smmap = SensoryMotorMap()
        # a file that exists but could not be loaded is never saved over
        self.unreadable_file = None
        self.load(p.map_file)
        self.add_pre_set_parameters_callback(self.default_parameters)
        self.add_post_set_parameters_callback(self.apply_parameters)
        # the joint state read and the map, written by the timer, a time jump (the clock
        # thread) and a new tile (the inputs' thread)
        self.state_lock = threading.Lock()
        self.save_lock = threading.Lock()     # one save at a time, of the newest map
        self.positions = None
        self.positions_s = None
        self.stale = False
        self.active = None
        self.tile_changes = CountedWarning(self.get_logger(), TILE_CHANGES_S,
                                           gap_s=TILE_CHANGES_S, level='info')
        self.tile_pub = self.create_publisher(messages.Float32MultiArray, messages.ACTIVE_TILE,
                                              messages.LATCHED)
        # the tile's Jacobians, units x axes x dofs, when it has them (normal_dls)
        self.jacobian_pub = self.create_publisher(
            messages.Float32MultiArray, messages.ACTIVE_TILE_JACOBIAN, messages.LATCHED)
        self.info_pub = self.create_publisher(String, messages.ACTIVE_TILE_INFO,
                                              messages.LATCHED)
        self.info_texts = TileInfoTexts()
        self.result_pub = self.create_publisher(String, messages.TILE_RESULT, 10)
        self.reader = PolledReader(self, 'joint_states')
        self.js_sub = self.reader.subscribe(JointState, messages.JOINT_STATES,
                                            messages.SENSOR_LATEST)
        self.inputs = SourcedInputs(self, 'inputs')
        self.inputs.subscribe(String, messages.NEW_TILE, messages.RELIABLE, self.on_new_tile,
                              from_node(resolve_node(self, p.explorer_node)), 'a new tile')
        self.inputs.start()
        self.save_srv = self.create_service(Trigger, '~/save', self.on_save)
        self.clear_srv = self.create_service(Trigger, '~/clear', self.on_clear)
        self.time_jump = messages.on_time_jump_back(self, self.on_time_jump)
        self.skin_model = map_server_skin_model.MapServerSkinModel(self)
        self.calibrate_srv = self.create_service(
            Trigger, '~/calibrate', self.skin_model.on_calibrate,
            callback_group=ReentrantCallbackGroup())
        self.timer = self.create_timer(p.select_period_s, self.select)

    def on_time_jump(self, back_s):
        """Forget the last joint state: the clock went back (a bag played again)."""
        self.get_logger().warn(f'time jumped back {back_s:.3f} s (a bag played again?): '
                               'waiting for fresh /joint_states')
        with self.state_lock:
            self.positions = self.positions_s = None
            self.stale = False

    def load(self, path):
        """Load the map file at start: none there is an empty map, an unreadable one an error."""
        removed = SensoryMotorMap.remove_temporary_files(path)
        if removed:
            self.get_logger().warn(f'removed {plural(len(removed), "temporary file")} an '
                                   f'interrupted save left beside {path}')
        if not os.path.lexists(path):
            self.get_logger().info(f'no map yet at {path}: starting empty')
            return
        try:
            self.smmap = SensoryMotorMap.load(path)
            self.get_logger().info(f'loaded {plural(len(self.smmap), "tile")} from {path}')
        except MapError as err:
            # keep the file for a human to look at; never overwrite it
            self.unreadable_file = os.path.realpath(path)
            self.get_logger().error(f'{err}; starting with an empty map, and not saving over '
                                    f'{path} (set map_file to save elsewhere)')

    def default_parameters(self, parameters):
        """Return the parameters to set: '' is the default path, as at start."""
        defaults = {'map_file': default_map_file, 'robot_urdf': default_urdf}
        return [Parameter(p.name, value=defaults[p.name]())
                if p.name in defaults and p.value == '' else p for p in parameters]

    def apply_parameters(self, parameters):
        for p in parameters:
            if p.name == 'tile_source':
                self.skin_model.say_source(p.value)
            # (before the settings take the new value: this callback was added after theirs)
            if p.name == 'map_file' and p.value != self.settings.map_file:
                self.get_logger().info(f'map_file is now {p.value}: the next save writes '
                                       f'{plural(len(self.smmap), "tile")} there')

    def read_joint_states(self):
        """Take the newest joint state; return False when there is none fresh enough."""
        now = messages.clock_s(self)
        msg = self.js_sub.newest()
        if msg is not None:
            try:
                robot = messages.positions_by_name(msg)
                self.positions = self.joint_names.positions_to_map(robot)
                self.robot_joints = list(robot)
                self.positions_s = now
            except ValueError as err:
                self.get_logger().warn(f'joint state ignored: {err}', throttle_duration_sec=5.0)
        if self.positions_s is None:
            return False
        stale = now - self.positions_s > self.settings.joint_state_timeout_s
        if stale and not self.stale:
            self.get_logger().warn(f'no /joint_states for '
                                   f'{self.settings.joint_state_timeout_s:g} s'
                                   + (': active tile no longer published'
                                      if self.active is not None else ''))
        elif self.stale and not stale:
            self.get_logger().info('/joint_states back: publishing the active tile')
        self.stale = stale
        return not stale

    def select(self):
        with self.state_lock:
            self.select_tile()

    def select_tile(self):
        """Publish the tile of the newest joint state (or the blend of the nearest)."""
        if not self.read_joint_states() or not len(self.smmap):
            return
        try:
            chosen = self.skin_model.choose(self.positions)
        except MapError as err:
            self.get_logger().warn(
                f'cannot select a tile: {err}; /joint_states names {self.robot_joints}, the map '
                f'{list(self.smmap.dof_names)} ({self.joint_names.describe()}; or rename the '
                "map's joints: python -m skin_reflex map rename-joints)",
                throttle_duration_sec=5.0)
            return
        if chosen is None:
            return
        index, tile, distance, source = chosen
        if self.active != index:
            # once as it changes, then at most every TILE_CHANGES_S with how often it did
            # (an arm between two tiles switches back and forth)
            if source == EXPLORED:
                self.tile_changes(f'active tile {index} at distance {{}} rad', distance)
            else:
                self.tile_changes("active tile: the skin model's at the current pose")
            self.active = index
        lateral, jacobian, info = tile.lateral, tile.jacobian, {'source': source}
        model = self.skin_model.info()
        if source == SKIN_MODEL:
            info.update(model)     # its units without a reflex, and those it cannot place
        elif 'unobservable' in model:
            info['unobservable'] = model['unobservable']    # the picture is the model's
        if self.settings.tile_blending and len(self.smmap) > 1 and source == EXPLORED:
            blend = self.smmap.blend(self.positions, self.settings.blend_tiles)
            lateral, jacobian = blend.lateral, blend.jacobian
            info['blend'] = [{'index': i, 'weight': round(w, 6)}
                             for i, w in zip(blend.indices, blend.weights)]
        self.tile_pub.publish(messages.to_multiarray(lateral, ('unit', 'dof')))
        if jacobian is not None:
            self.jacobian_pub.publish(messages.to_multiarray(jacobian,
                                                             ('unit', 'axis', 'dof')))
        self.info_pub.publish(String(data=self.info_texts.text(
            index, distance, tile, self.smmap.su_ids, self.smmap.dof_names, len(self.smmap),
            lateral, jacobian, **info)))

    def on_new_tile(self, msg):
        request_id, saved = '', False
        try:
            request_id, tile = tile_from_yaml(msg.data)
            with self.state_lock:
                index, replaced = self.smmap.add(tile)
            stored = True
            text = (f'{"replaced" if replaced else "stored"} tile {index} '
                    f'({plural(len(self.smmap), "tile")} in the map)')
            self.save()
            saved = True
        except MapError as err:
            text, stored = f'tile refused: {err}', False
            request_id = getattr(err, 'request_id', request_id)
        except OSError as err:
            text += f', in memory only: cannot save: {err}'
        # two call sites: rclpy's logger refuses one call site that changes its severity
        if saved:
            self.get_logger().info(text)
        else:
            self.get_logger().error(text)
        self.result_pub.publish(String(data=tile_result_text(request_id, stored, text)))

    def save(self):
        """Save the map to map_file atomically; raise OSError saying why it cannot be."""
        with self.save_lock:
            path = self.settings.map_file
            if os.path.realpath(path) == self.unreadable_file:
                raise OSError(f'{path} holds a map that could not be loaded; it is kept as it '
                              'is (set map_file to save elsewhere)')
            with self.state_lock:
                snapshot = self.smmap.copy()
            snapshot.save(path)

    def on_save(self, request, response):
        try:
            self.save()
            response.success = True
            response.message = (f'saved {plural(len(self.smmap), "tile")} to '
                                f'{self.settings.map_file}')
            self.get_logger().info(response.message)
        except OSError as err:
            response.success, response.message = False, f'cannot save: {err}'
            self.get_logger().error(response.message)
        return response

    def on_clear(self, request, response):
        with self.state_lock:
            count = len(self.smmap)
            self.smmap.clear()
            self.active = None
        try:
            self.save()
        except OSError as err:
            response.success = False
            response.message = (f'map cleared in memory ({plural(count, "tile")} gone), but '
                                f'{self.settings.map_file} could not be saved and still holds '
                                f'what it held: {err}')
            self.get_logger().error(response.message)
            return response
        response.success = True
        response.message = (f'map cleared: {plural(count, "tile")} gone, and '
                            f'{self.settings.map_file} now holds the empty map')
        self.get_logger().info(response.message)
        return response

    def close(self):
        self.skin_model.close()
        self.inputs.close()
        self.reader.close()


def main(args=None):
    return run(MapServer, args)


if __name__ == '__main__':
    raise SystemExit(main())
