"""
map_server: holds the sensory-motor map and selects the active tile every 100 ms.

Loads ``map_file`` at start (a damaged file is refused with its reason and the server
starts empty, leaving the file untouched), stores tiles that arrive on
``/sensory_motor_map/new_tile`` (std_msgs/String, YAML: the tile with its su_ids and
dof_names) and answers each on ``/sensory_motor_map/tile_result`` (String, YAML:
``id``, ``stored``, ``message``), saving the map atomically after every new tile and on
``~/save``; ``~/clear`` empties it. Every ``select_period_s`` it picks the tile nearest to
``/joint_states`` (joints by name) and publishes, transient local:
``/sensory_motor_map/active_tile`` (Float32MultiArray, dims ``unit`` x ``dof``) and
``/sensory_motor_map/active_tile_info`` (String, YAML: index, distance, pose by joint name,
su_ids and dof_names: the row and column labels of the table). When no new joint state
has come for ``joint_state_timeout_s`` it stops publishing, so that the mixer's tile goes
stale and the arm stops.

``/joint_states`` comes at 1 kHz and only the newest matters every 100 ms: it is read
with a polled subscription (``skin_reflex.ros.polling``), so the executor does not wake
for every message.
"""

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from skin_reflex.core.smmap import MapError, SensoryMotorMap, Tile
from skin_reflex.ros import messages
from skin_reflex.ros.node_main import run
from skin_reflex.ros.params import declare
from skin_reflex.ros.polling import PolledReader
from std_msgs.msg import String
from std_srvs.srv import Trigger
import yaml


def tile_to_yaml(tile, request_id=''):
    """Return the new_tile message text of a tile."""
    return yaml.safe_dump({
        'id': request_id, 'su_ids': list(tile.su_ids), 'dof_names': list(tile.dof_names),
        'pose': tile.pose.tolist(), 'lateral': tile.lateral.tolist(),
        'duration_s': float(tile.duration_s), 'created': tile.created, 'method': tile.method,
    }, default_flow_style=None)


def tile_from_yaml(text):
    """Return (request id, Tile) of a new_tile message, or raise MapError saying why not."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise MapError(f'tile message is not valid YAML: {err}') from None
    if not isinstance(data, dict):
        raise MapError('tile message is not a YAML mapping')
    missing = [k for k in ('su_ids', 'dof_names', 'pose', 'lateral') if k not in data]
    if missing:
        raise MapError(f'tile message lacks {missing}')
    try:
        tile = Tile(data['su_ids'], data['dof_names'], np.array(data['pose'], dtype=float),
                    np.array(data['lateral'], dtype=float), float(data.get('duration_s', 0.0)),
                    str(data.get('created', '')), str(data.get('method', 'unknown')))
    except (TypeError, ValueError) as err:
        raise MapError(f'tile message holds a bad value: {err}') from None
    return str(data.get('id', '')), tile


class MapServer(Node):
    """The sensory-motor map as a ROS node."""

    def __init__(self):
        super().__init__('map_server')
        self.map_file = declare(self, 'map_file', '', 'map YAML to load at start and save to '
                                '(empty: keep the map in memory only)', read_only=True)
        period = declare(self, 'select_period_s', 0.1, 'how often the nearest tile is '
                         'selected', (0.001, 10.0), read_only=True)
        self.joint_state_timeout_s = declare(
            self, 'joint_state_timeout_s', 0.5, 'no new /joint_states for this long: stop '
            'publishing the active tile', (0.001, 60.0), read_only=True)
        self.smmap = SensoryMotorMap()
        if self.map_file:
            try:
                self.smmap = SensoryMotorMap.load(self.map_file)
                self.get_logger().info(f'loaded {len(self.smmap)} tiles from {self.map_file}')
            except MapError as err:
                if 'cannot read' in str(err):
                    self.get_logger().info(f'no map yet at {self.map_file}: starting empty')
                else:
                    # keep the damaged file for a human to look at; never overwrite it
                    self.get_logger().error(f'{err}; starting with an empty map and not '
                                            'saving over the damaged file')
                    self.map_file = ''
        self.positions = None
        self.positions_s = None
        self.stale = False
        self.active = None
        self.tile_pub = self.create_publisher(messages.Float32MultiArray, messages.ACTIVE_TILE,
                                              messages.LATCHED)
        self.info_pub = self.create_publisher(String, messages.ACTIVE_TILE_INFO,
                                              messages.LATCHED)
        self.result_pub = self.create_publisher(String, messages.TILE_RESULT, 10)
        self.reader = PolledReader('map_server_joint_states', context=self.context)
        self.js_sub = self.reader.subscribe(JointState, messages.JOINT_STATES, messages.LATEST)
        self.tile_sub = self.create_subscription(String, messages.NEW_TILE, self.on_new_tile,
                                                 messages.RELIABLE)
        self.save_srv = self.create_service(Trigger, '~/save', self.on_save)
        self.clear_srv = self.create_service(Trigger, '~/clear', self.on_clear)
        self.timer = self.create_timer(period, self.select)

    def read_joint_states(self):
        """Take the newest joint state; return False when there is none fresh enough."""
        now = messages.clock_s(self)
        msg = self.js_sub.newest()
        if msg is not None:
            try:
                self.positions = messages.positions_by_name(msg)
                self.positions_s = now
            except ValueError as err:
                self.get_logger().warn(f'joint state ignored: {err}', throttle_duration_sec=5.0)
        if self.positions_s is None:
            return False
        stale = now - self.positions_s > self.joint_state_timeout_s
        if stale and not self.stale:
            self.get_logger().warn(f'no /joint_states for {self.joint_state_timeout_s:g} s: '
                                   'active tile no longer published')
        elif self.stale and not stale:
            self.get_logger().info('/joint_states back: publishing the active tile')
        self.stale = stale
        return not stale

    def select(self):
        if not self.read_joint_states() or not len(self.smmap):
            return
        try:
            index, tile, distance = self.smmap.nearest(self.positions)
        except MapError as err:
            self.get_logger().warn(f'cannot select a tile: {err}', throttle_duration_sec=5.0)
            return
        if self.active != index:
            self.get_logger().info(f'active tile {index} at distance {distance:.3f} rad')
            self.active = index
        self.tile_pub.publish(messages.to_multiarray(tile.lateral, ('unit', 'dof')))
        self.info_pub.publish(String(data=yaml.safe_dump({
            'index': index, 'distance': distance, 'pose': tile.pose_by_name(),
            'su_ids': list(self.smmap.su_ids), 'dof_names': list(self.smmap.dof_names),
            'tiles': len(self.smmap)}, default_flow_style=None)))

    def on_new_tile(self, msg):
        request_id = ''
        try:
            request_id, tile = tile_from_yaml(msg.data)
            index, replaced = self.smmap.add(tile)
            self.save()
            text = (f'{"replaced" if replaced else "stored"} tile {index} '
                    f'({len(self.smmap)} in the map)')
            stored = True
        except (MapError, OSError) as err:
            text, stored = f'tile refused: {err}', False
        (self.get_logger().info if stored else self.get_logger().error)(text)
        self.result_pub.publish(String(data=yaml.safe_dump(
            {'id': request_id, 'stored': stored, 'message': text})))

    def save(self):
        if self.map_file:
            self.smmap.save(self.map_file)

    def on_save(self, request, response):
        if not self.map_file:
            response.success, response.message = False, 'no map_file to save to'
            return response
        try:
            self.save()
            response.success = True
            response.message = f'saved {len(self.smmap)} tiles to {self.map_file}'
        except OSError as err:
            response.success, response.message = False, f'cannot save: {err}'
        return response

    def on_clear(self, request, response):
        self.smmap.clear()
        self.active = None
        try:
            self.save()
        except OSError as err:
            response.success, response.message = False, f'cleared, but cannot save: {err}'
            return response
        response.success, response.message = True, 'map cleared'
        return response

    def close(self):
        self.reader.close()


def main(args=None):
    return run(MapServer, args)


if __name__ == '__main__':
    raise SystemExit(main())
