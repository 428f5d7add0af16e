"""
reflex_mixer: every unit's reactions (eq. 7) through the active tile into joint velocities (eq. 8).

On every ``/skin/proximity`` frame (1 kHz) it computes rho per unit and modality, the
psi-weighted sum per unit, and the tile-weighted sum per joint, clamps it to the
velocity limits and publishes it on ``/velocity_controller/commands`` (``data[i]`` for
``joints[i]``). The skin frames are read by a thread of their own that waits on them
(``skin_reflex.ros.polling``) and reacts to the newest good one, not by the executor,
which serves everything slow (tiles, parameters, services, timers); one lock keeps the
two apart.

Modalities: ``proximity`` (raw ticks over a threshold, the paper's), ``temperature`` (a
chill: colder than the unit's slow baseline) and ``vibration`` (an impact: a jump in the
acceleration); the list is the ``modalities`` parameter.

Gains: ``psi.<modality>`` (one value per unit in ``/skin/units`` order, or one for all;
default 0.4), set live with ``ros2 param set``; ``~/<modality>/activate``, ``inhibit`` and
``invert`` (std_srvs/Trigger) set every unit to +|psi|, 0 and -|psi|.

``~/react`` (std_srvs/SetBool) switches reacting on and off. Off, the mixer publishes
nothing at all (one zero command as it turns off) and drops the skin frames unread, so
that the pose explorer is the only node commanding the arm while it explores. Off is a
lease: it lasts ``quiet_lease_s`` unless asked again (the explorer renews it while it
explores), so that the reflexes come back by themselves, with a log line, when whoever
asked for quiet is gone. For quiet that lasts, set the ``react`` parameter false. On,
with nothing touched it sends zero commands at ``keepalive_period_s`` only.

Safety: skin frames older than ``stale_timeout_s``, no tile (or one not refreshed for
``tile_timeout_s``), or a tile farther than ``max_tile_distance_rad`` from the pose give
zero velocity and a warning (once as the state begins, then every 10 s). On sim time, a
clock that stops while skin frames still come (more of them than ``skin_rate_hz`` /
``clock_rate_hz`` allow between two clock ticks, with a margin) gives zero velocity
too: the timeouts run on that clock. The unit list is taken only from the bridge whose
frames the mixer reads (the node that publishes them; in ``reflex_path`` the bridge of
the process), the tile only from ``map_server_node`` (``skin_reflex.ros.sources``).

``/skin_reflex/markers`` shows each unit's normal, coloured by its reaction, in the
unit's own frame ``su_<id>`` for RViz.
"""

import functools
import math
import threading
import time
import traceback

from geometry_msgs.msg import Point, Quaternion
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from skin_reflex.core import reaction
from skin_reflex.core.smmap import check_jacobian_values, MAX_ABS_LATERAL_WEIGHT
from skin_reflex.core.yaml_file import load_yaml_text
from skin_reflex.ros import messages
from skin_reflex.ros.cdr import FixedLayout
from skin_reflex.ros.counted_log import CountedWarning, CountedWarnings
from skin_reflex.ros.node_main import run, StartupError, use_sim_time_by_default
from skin_reflex.ros.params import (declare_row, declare_table, DOUBLE_ARRAY, JOINT_NAME_MAP,
                                    joint_names, Param, SCHEDULING, STRING_ARRAY)
from skin_reflex.ros.polling import PolledReader
from skin_reflex.ros.skin_branches import SkinBranches
from skin_reflex.ros.sources import from_node, from_publisher_of, resolve_node, SourcedInputs
from std_msgs.msg import Float64MultiArray, String, UInt16MultiArray
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import Marker, MarkerArray

MODALITIES = ('proximity', 'temperature', 'vibration')
SKIN_GONE_S = 0.5    # no skin frame for this long: said even while the arm stands still
MARKER_PERIOD_S = 0.2    # markers are looked at this often, while someone reads them
# the markers a reader has not had yet (a new reader, a new unit list) go this many a
# tick: rclpy converts a MarkerArray in one C call that holds the GIL, and a whole skin
# of 1260 at once (every 2 s, until this) stalled the reaction loop up to 230 ms
MARKER_CHUNK = 100
LOOP_HUNG_S = 0.5    # the reaction loop silent this long (sim time): the executor stops the arm
# the quiet lease and the reaction loop are looked at this often: every executor wake-up
# holds the GIL the reaction loop needs for about half a millisecond (it was 20 Hz, with
# the keep-alive period: 0.4-2.2 % of the touched frames were commanded over 1 ms late)
WATCHDOG_PERIOD_S = 0.25
JACOBIAN_WITH_TILE_S = 0.05   # a tile's Jacobians come within this of the tile itself
# a state's warning (stale data, no usable tile) is said as it begins, then this often
STATE_PERIOD_S = 10.0
STATE_GAP_S = 1.0      # none for this long: the state has ended
# a clock that has not moved for this many times the skin frames it should take has
# stopped (a frame or two of its rate come between two ticks; a busy machine delays one)
CLOCK_STOP_MARGIN = 5
# parameters applied live: parameter name -> attribute
LIVE_PARAMETERS = {
    'max_velocity_rad_s': 'max_velocity', 'proximity_threshold_ticks': 'threshold_ticks',
    'proximity_mode': 'proximity_mode', 'stale_timeout_s': 'stale_timeout_s',
    'tile_timeout_s': 'tile_timeout_s', 'max_tile_distance_rad': 'max_tile_distance',
    'react': 'react_param', 'quiet_lease_s': 'quiet_lease_s', 'reaction': 'reaction'}
REACTIONS = ('lateral_eq8', 'normal_dls')


MODALITIES_PARAMETER = Param(
    'modalities', list(MODALITIES), f'modalities to react to, of {", ".join(MODALITIES)}',
    read_only=True, list_type=STRING_ARRAY)
PARAMETERS = (
    Param('joints', [], "command order, the robot's names (empty: the active tile's joint "
          'order)', read_only=True, list_type=STRING_ARRAY),
    JOINT_NAME_MAP,
    *SCHEDULING,
    Param('max_velocity_rad_s', 0.5, 'clamp on every joint velocity command', (0.0, 10.0)),
    MODALITIES_PARAMETER,
) + tuple(
    Param(f'psi.{m}', [reaction.DEFAULT_PSI], f'{m} gain per unit in /skin/units order '
          '(+ activates, 0 inhibits, - inverts); one value: every unit',
          list_type=DOUBLE_ARRAY) for m in MODALITIES) + (
    Param('proximity_threshold_ticks', reaction.PROXIMITY_THRESHOLD_TICKS, 'proximity ticks '
          'above which a unit is touched', (0.0, 1023.0)),
    Param('proximity_mode', 'switch', "switch (the paper's) or proportional"),
    Param('reaction', 'lateral_eq8', "lateral_eq8 (the paper's eq. 8 on the lateral weights) "
          'or normal_dls (each touched unit moved straight along its normal, by damped least '
          "squares on the tile's Jacobians; eq. 8 for a tile without them)"),
    Param('stale_timeout_s', 0.02, 'older skin data stops the arm', (0.001, 1.0)),
    Param('tile_timeout_s', 0.5, 'a tile not refreshed for this long counts as none',
          (0.01, 60.0)),
    Param('max_tile_distance_rad', 0.6, 'farther from the nearest tile, no motion',
          (0.0, 100.0)),
    Param('keepalive_period_s', 0.05, 'zero commands are repeated this often', (0.001, 0.09),
          read_only=True),
    Param('map_server_node', 'map_server', 'the map server whose tiles count; tiles from any '
          "other node are refused (relative: in this node's namespace)", read_only=True),
    Param('skin_rate_hz', 1000.0, "skin frames a second of sim time (the sim's 1 / "
          'time_step_s)', (1.0, 100000.0), read_only=True),
    Param('clock_rate_hz', 100.0, "/clock messages a second of sim time (kuka_sim's "
          'clock_rate_hz): on sim time, far more skin frames than skin_rate_hz / '
          'clock_rate_hz between two ticks mean the clock has stopped: zero velocity',
          (0.1, 100000.0), read_only=True),
    Param('react', True, 'react at all (false: quiet until set true again; ~/react true sets '
          'it)'),
    Param('quiet_lease_s', 1.0, 'how long a ~/react false lasts unless asked again (sim '
          'time)', (0.05, 3600.0)),
    Param('chill_threshold_k', 1.0, 'a unit this much colder than its baseline feels a chill',
          (0.01, 50.0), read_only=True),
    Param('impact_threshold_m_s2', 40.0, 'a jump in acceleration this large between samples '
          'is an impact', (0.1, 100.0), read_only=True),
)


def unit_marker(unit):
    """Return the RViz arrow of a unit: along its normal, in its own frame su_<id>."""
    marker = Marker(ns='skin_units', id=int(unit), type=Marker.ARROW, action=Marker.ADD)
    marker.header.frame_id = f'su_{unit}'
    # an arrow points along its pose's x: turn x onto the unit's z (its normal)
    marker.pose.orientation = Quaternion(x=0.0, y=-math.sqrt(0.5), z=0.0, w=math.sqrt(0.5))
    marker.pose.position = Point()
    marker.scale.y = marker.scale.z = 0.006
    marker.color.a, marker.color.g = 1.0, 0.2
    return marker


def holding_lock(method):
    """Run a method with the node's lock held (executor callbacks vs. the 1 kHz loop)."""
    @functools.wraps(method)
    def locked(self, *args):
        with self.lock:
            return method(self, *args)
    return locked


class ReflexMixer(Node):
    """The paper's reaction controller of every unit, superposed and mapped."""

    def __init__(self, in_process_skin=False):
        """
        Create the mixer, its subscriptions and its reaction loop.

        ``in_process_skin``: the skin bridge of the same process hands each frame to
        ``on_skin_frame`` (``reflex_path``); no skin frame subscription.
        """
        super().__init__('reflex_mixer')
        self.in_process_skin = in_process_skin
        use_sim_time_by_default(self)
        self.su_ids = None
        self.branches = SkinBranches()      # the union of the skin's branches
        self.branch_rx_s = {}
        self.modalities = list(declare_row(self, MODALITIES_PARAMETER))
        unknown = [m for m in self.modalities if m not in MODALITIES]
        if unknown:
            raise StartupError(f'unknown modalities {unknown}; known: {list(MODALITIES)}')
        p = declare_table(self, [row for row in PARAMETERS if row is not MODALITIES_PARAMETER
                                 and (not row.name.startswith('psi.')
                                      or row.name[4:] in self.modalities)])
        # what a live change is refused for is refused at start too (but the number of
        # psi values, which waits for /skin/units)
        for name in ('proximity_mode', 'reaction') + tuple(
                f'psi.{m}' for m in self.modalities):
            result = self.validate_parameters([self.get_parameter(name)])
            if not result.successful:
                raise StartupError(result.reason)
        for name, attribute in LIVE_PARAMETERS.items():
            setattr(self, attribute, p[name])
        self.joints = list(p['joints'])
        self.joint_names = joint_names(self, p['joint_name_map'])
        self.keepalive_period_s = p['keepalive_period_s']
        self.map_server = resolve_node(self, p['map_server_node'])
        # on sim time: more frames than this without a clock tick, the clock has stopped
        self.clock_stop_frames = int(math.ceil(
            CLOCK_STOP_MARGIN * p['skin_rate_hz'] / p['clock_rate_hz']))
        self.clock_frames = 0
        self.clock_seen_s = None
        chill_k, impact = p['chill_threshold_k'], p['impact_threshold_m_s2']
        self.psi = {}
        self.psi_magnitude = {}
        for m in self.modalities:
            self.psi[m] = np.array(p[f'psi.{m}'], dtype=float)
            self.psi_magnitude[m] = np.where(np.abs(self.psi[m]) > 0, np.abs(self.psi[m]),
                                             reaction.DEFAULT_PSI)
        self.add_on_set_parameters_callback(self.validate_parameters)
        self.add_post_set_parameters_callback(self.apply_parameters)
        self.chill_k, self.impact_m_s2 = chill_k, impact

        self.lock = threading.RLock()
        self.quiet_until_s = None     # the end of a ~/react false lease (sim time)
        # and in wall time: a lease lapses only when both have passed, so that no jump of
        # the clock, ahead or back, ends it
        self.quiet_until_wall_s = None
        self.rho = {}
        self.rx_s = {}
        self.mapping = self.mapped = None
        self.psi_cache = None
        self.tile = None
        self.jacobian = self.mapped_jacobian = None
        self.jacobian_rx_s = -math.inf
        self.fallback_said = False
        self.tile_info = None
        self.tile_info_text = None
        self.tile_rx_s = -math.inf
        self.tile_changed_rx_s = -math.inf   # when the tile last came with other weights
        self.prox_rx_s = -math.inf
        self.last_publish_s = -math.inf
        self.last_command = None
        self.unit_reaction = None
        self.command_pub = self.create_publisher(Float64MultiArray, messages.COMMANDS,
                                                 messages.RELIABLE)
        self.marker_pub = self.create_publisher(
            MarkerArray, messages.MARKERS, 10,
            event_callbacks=PublisherEventCallbacks(matched=self.on_marker_readers))
        # the unit list from the bridge the frames come from, the tile from the map server
        # only: the thread of these inputs takes each message with its publisher
        self.inputs = SourcedInputs(self, 'inputs')
        # reflex_path: the bridge of this process, which hands over its unit list itself
        self.own_bridge = None
        self.inputs.subscribe(UInt16MultiArray, messages.SKIN_UNITS, messages.UNIT_LISTS,
                              self.on_units_topic, from_publisher_of(messages.SKIN_PROXIMITY,
                                                                     'skin frames'),
                              'a unit list', with_publisher=True)
        # the 1 kHz skin frames, polled by the reaction loop; the accelerometer frames are
        # taken with each proximity frame
        self.reader = PolledReader(self, 'skin')
        self.frame_wall_s = -math.inf   # in-process frames: time.monotonic() of the last
        self.prox_sub = self.accel_sub = None
        if not in_process_skin:
            # (CDR bytes, read in place in the bridge's layout: skin_reflex.ros.cdr)
            self.prox_sub = self.reader.subscribe(messages.Float32MultiArray,
                                                  messages.SKIN_PROXIMITY, messages.SENSOR,
                                                  raw=True)
            if 'vibration' in self.modalities:
                self.accel_sub = self.reader.subscribe(messages.Float32MultiArray,
                                                       messages.SKIN_ACCEL, messages.SENSOR,
                                                       raw=True)
        self.command_layouts = {}
        state = {'period_s': STATE_PERIOD_S, 'gap_s': STATE_GAP_S}
        self.stale_warning = CountedWarning(self.get_logger(), **state)
        self.frame_warnings = CountedWarnings(self.get_logger(), **state)
        self.tile_warning = CountedWarning(self.get_logger(), **state)
        self.clock_warning = CountedWarning(self.get_logger(), **state)
        self.loop_alive_s = -math.inf   # sim time the reaction loop last went round
        self.marker_cache = None
        if 'temperature' in self.modalities:
            self.create_subscription(messages.Float32MultiArray, messages.SKIN_TEMPERATURE,
                                     self.on_temperature, messages.RELIABLE)
        from_map_server = from_node(self.map_server)
        for msg_type, topic, callback, what in (
                (messages.Float32MultiArray, messages.ACTIVE_TILE, self.on_tile, 'a tile'),
                (String, messages.ACTIVE_TILE_INFO, self.on_tile_info, "a tile's info"),
                (messages.Float32MultiArray, messages.ACTIVE_TILE_JACOBIAN, self.on_jacobian,
                 "a tile's Jacobians")):
            self.inputs.subscribe(msg_type, topic, messages.LATCHED, callback, from_map_server,
                                  what)
        if not in_process_skin:
            self.inputs.start()     # in reflex_path, once the process's bridge is known
        self.react_srv = self.create_service(SetBool, '~/react', self.on_react)
        self.psi_srvs = [self.create_service(Trigger, f'~/{m}/{action}',
                                             lambda req, resp, m=m, a=action:
                                             self.on_psi_action(m, a, resp))
                         for m in self.modalities for action in reaction.PSI_ACTIONS]
        self.time_jump = messages.on_time_jump_back(self, self.on_time_jump)
        self.watchdog = self.create_timer(WATCHDOG_PERIOD_S, self.on_watchdog)
        # runs only while the markers have a reader (on_marker_readers): a timer that
        # wakes the executor for nobody delays the reaction loop as any other does. On
        # the steady clock: a cancelled timer on sim time still woke the executor at every
        # /clock message (100 a second)
        self.marker_timer = self.create_timer(MARKER_PERIOD_S, self.publish_markers,
                                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.marker_timer.cancel()
        self.running = True
        self.loop_thread = threading.Thread(target=self.reaction_loop, daemon=True)
        self.loop_thread.start()
        self.get_logger().info(f'modalities {self.modalities}, reacting: {self.reacting}')

    # --- parameters ------------------------------------------------------------------------

    def validate_parameters(self, parameters):
        for p in parameters:
            if p.name.startswith('psi.'):
                modality = p.name[4:]
                if modality not in self.modalities:
                    return SetParametersResult(successful=False,
                                               reason=f'no modality {modality!r}')
                if p.type_ != Parameter.Type.DOUBLE_ARRAY:
                    return SetParametersResult(successful=False,
                                               reason=f'{p.name} takes a list of numbers')
                values = np.array(p.value, dtype=float)
                n = len(self.su_ids) if self.su_ids is not None else None
                wrong_size = n is not None and values.size not in (1, n)
                if wrong_size or not np.all(np.isfinite(values)):
                    return SetParametersResult(
                        successful=False, reason=f'{p.name} needs 1 or {n or "n_units"} '
                        f'finite values, got {values.tolist()}')
                if np.any(np.abs(values) > 10.0):
                    return SetParametersResult(successful=False,
                                               reason=f'{p.name} values must lie in -10..10')
            if p.name == 'reaction' and p.value not in REACTIONS:
                return SetParametersResult(successful=False, reason='reaction must be one of '
                                           f'{list(REACTIONS)}')
            if p.name == 'proximity_mode' and p.value not in reaction.PROXIMITY_MODES:
                return SetParametersResult(successful=False, reason='proximity_mode must be '
                                           f'one of {reaction.PROXIMITY_MODES}')
        return SetParametersResult(successful=True)

    @holding_lock
    def apply_parameters(self, parameters):
        for p in parameters:
            if p.name.startswith('psi.'):
                m = p.name[4:]
                self.psi[m] = np.array(p.value, dtype=float)
                self.psi_cache = None
                strength = np.abs(self.psi[m])
                if np.any(strength > 0):
                    self.psi_magnitude[m] = np.where(strength > 0, strength,
                                                     np.max(strength))
            elif p.name in LIVE_PARAMETERS:
                if p.name == 'react' and p.value and not self.reacting:
                    self.fresh_baselines()
                setattr(self, LIVE_PARAMETERS[p.name], p.value)

    @property
    def reacting(self):
        """Return True when the mixer commands the arm: react is on and no quiet lease runs."""
        return self.react_param and self.quiet_until_s is None

    def fresh_baselines(self):
        """Forget what came before a quiet spell: no baseline for a jump or an age."""
        if self.su_ids:
            self.impact = reaction.ImpactDetector(len(self.su_ids), self.impact_m_s2)
        self.rx_s.pop('accel', None)
        self.prox_rx_s = -math.inf
        self.branch_grace()

    def branch_grace(self):
        """Give every skin branch stale_timeout_s from now to send a frame, as if it had."""
        now = messages.clock_s(self)
        self.branch_rx_s = {name: now for name in self.branches.names()}

    @holding_lock
    def on_time_jump(self, back_s):
        """Start every age afresh: the clock went back (a bag played again)."""
        now = messages.clock_s(self)
        self.get_logger().warn(f'time jumped back {back_s:.3f} s (a bag played again?): '
                               'skin data and tile forgotten until fresh ones come')
        self.rx_s = {}
        self.fresh_baselines()
        self.tile_rx_s = self.jacobian_rx_s = self.last_publish_s = -math.inf
        self.tile_changed_rx_s = -math.inf
        self.loop_alive_s = now
        if self.quiet_until_s is not None:
            self.quiet_until_s = now + self.quiet_lease_s    # a lease of the new time

    @holding_lock
    def on_psi_action(self, modality, action, response):
        values = reaction.psi_for(action, self.psi_magnitude[modality])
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
        if request.data:
            if self.quiet_until_s is not None:
                self.fresh_baselines()
            self.quiet_until_s = self.quiet_until_wall_s = None
            self.set_parameters([Parameter('react', value=True)])
            response.message = 'reacting'
        else:
            renewed = self.quiet_until_s is not None
            if self.reacting:
                self.publish_command(np.zeros(self.command_size()), force=True)
            self.quiet_until_s = now + self.quiet_lease_s
            self.quiet_until_wall_s = time.monotonic() + self.quiet_lease_s
            response.message = (f'quiet: not commanding the arm for {self.quiet_lease_s:g} s '
                                'unless asked again')
            if renewed:
                response.success = True
                return response        # a renewal: no log line every quarter second
        response.success = True
        self.get_logger().info(response.message)
        return response

    # --- inputs ----------------------------------------------------------------------------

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
        if not changed:
            return
        su_ids = self.branches.su_ids
        self.su_ids = su_ids
        # the newest frame of every branch, as one (NaN: a branch not heard yet)
        self.union_prox = self.union_accel = self.union_temp = None
        self.branch_grace()
        n = len(su_ids)
        self.chill = reaction.ChillDetector(n, self.chill_k)
        self.impact = reaction.ImpactDetector(n, self.impact_m_s2)
        # rho per unit and modality (eq. 7's rho_im); self.rho[m] are its columns, written
        # in place, so that eq. 7 needs no stacking on every frame
        self.rho_matrix = np.zeros((n, len(self.modalities)))
        self.rho = {m: self.rho_matrix[:, k] for k, m in enumerate(self.modalities)}
        self.rx_s = {}
        self.mapping = self.mapped = None
        self.psi_cache = None
        self.unit_reaction = None
        names = self.branches.names()
        self.get_logger().info(f'{n} skin units: {su_ids}' + (
            f' (branches {names})' if names != [''] else ''))
        for m in self.modalities:
            if self.psi[m].size not in (1, n):
                self.get_logger().error(
                    f'psi.{m} has {self.psi[m].size} values for {n} skin units: the {m} '
                    f'reaction is off until it has 1 or {n} (ros2 param set '
                    f'{self.get_fully_qualified_name()} psi.{m} "[0.4]")')

    def frame(self, msg, labels):
        """
        Return (branch, array) of a skin frame, or None (with a log line) if it does not fit.

        ``msg`` is a message, or its CDR bytes (read in place in the bridge's layout).
        """
        if self.su_ids is None:
            return None
        try:
            return self.branches.read(msg, labels)
        except ValueError as err:
            self.frame_warnings(f'skin frame ignored: {err}')
            return None

    def elapsed_s(self, stream, first_s, now):
        """Return the time since the last frame of a stream (first_s for its first frame)."""
        last = self.rx_s.get(stream)
        self.rx_s[stream] = now
        return first_s if last is None else max(now - last, 0.0)

    def read_accel(self, now):
        """Take the accelerometer frames that arrived and update the impact reaction."""
        frames = []
        for msg in self.accel_sub.take_all():
            read = self.frame(msg, ('unit', 'axis'))
            if read is None:
                continue
            if len(self.branches) == 1:
                frames.append(read[1])
            else:
                self.union_accel = self.branches.union(self.union_accel, read[1], read[0])
        if len(self.branches) > 1 and self.union_accel is not None:
            frames = [self.union_accel.copy()]   # the branches' newest, as one frame
        self.update_impact(frames, now)

    def update_impact(self, frames, now):
        """Update the impact reaction with the accelerometer frames since the last ones."""
        if not frames:
            return
        dt = self.elapsed_s('accel', 0.001 * len(frames), now) / len(frames)
        for accel in frames:
            self.rho['vibration'][:] = self.impact.update(accel, dt)

    @holding_lock
    def on_temperature(self, msg):
        read = self.frame(msg, ('unit',))
        if read is not None:
            self.union_temp = self.branches.union(self.union_temp, read[1], read[0])
            dt = self.elapsed_s('temp', 0.0, messages.clock_s(self))
            self.rho['temperature'][:] = self.chill.update(self.union_temp, dt)

    def on_tile(self, msg):
        # read and checked outside the lock: the reaction loop goes on meanwhile
        try:
            tile = messages.from_multiarray(msg, ('unit', 'dof')).astype(np.float64)
            if not np.all(np.isfinite(tile)):
                raise ValueError(f'{int(np.sum(~np.isfinite(tile)))} of its weights are NaN '
                                 'or infinite')
            if np.any(np.abs(tile) > MAX_ABS_LATERAL_WEIGHT):
                raise ValueError(f'a weight of {np.max(np.abs(tile)):.3g} is beyond the '
                                 f'{MAX_ABS_LATERAL_WEIGHT:g} that eq. 6 allows')
        except ValueError as err:
            self.get_logger().error(f'active tile refused, no motion from it: {err}',
                                    throttle_duration_sec=2.0)
            with self.lock:
                self.tile = self.mapped = None
            return
        with self.lock:
            # the same tile again (the map server's 10 Hz): the tile in our order is kept,
            # not made again on the next reacting frame (at 1260 x 50, milliseconds)
            self.tile_rx_s = messages.clock_s(self)
            if self.tile is None or not np.array_equal(self.tile, tile):
                self.tile = tile
                self.mapped = None
                self.tile_changed_rx_s = self.tile_rx_s

    def on_jacobian(self, msg):
        # as on_tile: read and checked outside the lock, kept in our order while the same
        try:
            jacobian = messages.from_multiarray(msg, ('unit', 'axis', 'dof')).astype(np.float64)
            check_jacobian_values(jacobian)
        except ValueError as err:     # MapError is one
            self.get_logger().error(f'active tile jacobian refused: {err}',
                                    throttle_duration_sec=2.0)
            with self.lock:
                self.jacobian = self.mapped_jacobian = None
            return
        with self.lock:
            if self.jacobian is None or not np.array_equal(self.jacobian, jacobian):
                self.jacobian, self.mapped_jacobian = jacobian, None
            self.jacobian_rx_s = messages.clock_s(self)

    @holding_lock
    def on_tile_info(self, msg):
        if self.tile_info is not None and msg.data == self.tile_info_text:
            return   # the same info again (every 100 ms): parsing YAML costs milliseconds
        try:
            info = load_yaml_text(msg.data, 'active tile info')
            info['su_ids'] = [int(u) for u in info['su_ids']]
            info['dof_names'] = [str(n) for n in info['dof_names']]
            info['distance'] = float(info['distance'])
            if not math.isfinite(info['distance']) or info['distance'] < 0.0:
                # NaN > limit is False: a NaN distance would pass the distance check
                raise ValueError(f'distance {info["distance"]} is not a distance')
        except (KeyError, TypeError, ValueError) as err:
            self.get_logger().warn(f'active tile info ignored: {err}', throttle_duration_sec=2.0)
            self.tile_info = None   # no tile info, no motion
            return
        if self.tile_info is None or (info['su_ids'], info['dof_names']) != (
                self.tile_info['su_ids'], self.tile_info['dof_names']):
            self.mapping = self.mapped = self.mapped_jacobian = None
        if self.tile_info is None or info.get('index') != self.tile_info.get('index'):
            self.fallback_said = False
        self.tile_info = info
        self.tile_info_text = msg.data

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
                timeout_s = min(self.stale_timeout_s, 0.1)
                if self.in_process_skin:
                    # the bridge's thread reacts (on_skin_frame); here only the staleness,
                    # looked at every timeout_s (not woken by each frame: a thousand
                    # wake-ups a second, 3 % of a core)
                    time.sleep(timeout_s)
                    if time.monotonic() - self.frame_wall_s > timeout_s:
                        with self.lock:
                            self.on_no_frame()
                elif self.prox_sub.wait(timeout_s):
                    frames = self.prox_sub.take_all()
                    with self.lock:
                        self.on_proximity_frames(frames)
                else:
                    with self.lock:
                        self.on_no_frame()
            except Exception:  # noqa: B902  one bad frame must not end the reflexes
                if not (self.running and self.context.ok()):
                    return   # the context went away while shutting down
                # the watchdog sees no fresh frame and stops the arm
                self.get_logger().error(f'reaction failed:\n{traceback.format_exc()}',
                                        throttle_duration_sec=2.0)

    def on_proximity_frames(self, frames):
        """React to the newest good frame of those that came (each bad one is logged)."""
        now = self.loop_alive_s = messages.clock_s(self)
        if not self.reacting:
            # quiet (the explorer has the arm): the frames are dropped unread
            if self.accel_sub is not None:
                self.accel_sub.take_all()
            return
        prox = None
        for msg in frames:
            read = self.frame(msg, ('unit',))
            if read is not None:
                branch, values = read
                # the newest of each branch, in its rows of the union
                prox = self.union_prox = self.branches.union(self.union_prox, values, branch)
                self.branch_rx_s[branch.name] = now
        if prox is None:
            return
        if self.accel_sub is not None:
            self.read_accel(now)
        self.react(prox, now, len(frames))

    def on_skin_frame(self, accel, prox):
        """
        React to a frame the skin bridge of this process hands over (``reflex_path``).

        Called in the bridge's receive thread as soon as the frame is complete: a
        datagram becomes a command without a DDS hop. ``accel`` is units x 3 (m/s^2),
        ``prox`` the ticks, in /skin/units order, NaN for a dead unit.
        """
        try:
            with self.lock:
                now = self.loop_alive_s = messages.clock_s(self)
                if not self.reacting or self.su_ids is None:
                    self.frame_wall_s = time.monotonic()
                    return
                if len(prox) != len(self.su_ids):
                    # not a frame of the skin: the staleness watch stops the arm
                    self.frame_warnings(self.foreign_units_text(len(prox)))
                    return
                self.frame_wall_s = time.monotonic()
                if 'vibration' in self.rho:
                    self.update_impact([accel], now)
                for name in self.branches.names():     # the one branch of this process
                    self.branch_rx_s[name] = now
                self.react(prox, now)
        except Exception:  # noqa: B902  the bridge must go on whatever the mixer does
            if self.running and self.context.ok():
                self.get_logger().error(f'reaction failed:\n{traceback.format_exc()}',
                                        throttle_duration_sec=2.0)

    def foreign_units_text(self, n_frame):
        """Say why an in-process frame of n_frame units does not fit the known units."""
        names = self.branches.names()
        if len(names) > 1:
            return (f'skin frame ignored: this process reacts to its own bridge only, and '
                    f'the skin has the branches {names} ({len(self.su_ids)} units): for '
                    'several bridges run skin_bridge and reflex_mixer as two processes '
                    '(reflex_path:=false): zero velocity')
        return f'skin frame ignored: {n_frame} units, {len(self.su_ids)} units known'

    def react(self, prox, now, frames=1):
        """Eq. 7's proximity term of a frame, then eqs. 7-8 into a command, published."""
        if self.clock_stopped(now, frames):
            moving = self.last_command is not None and np.any(self.last_command)
            self.clock_warning(f'the clock has not moved while over {self.clock_stop_frames} '
                               'skin frames came (/clock stopped?): zero velocity')
            self.publish_command(np.zeros(self.command_size()), now, force=moving)
            return
        # the skin is as fresh as its stalest branch: one gone silent stops the arm, as
        # the whole skin does (its units could not sense what the arm runs into)
        self.prox_rx_s = min(self.branch_rx_s.get(name, -math.inf)
                             for name in self.branches.names())
        if now - self.prox_rx_s > self.stale_timeout_s:
            silent = [name for name in self.branches.names() if now - self.branch_rx_s.get(
                name, -math.inf) > self.stale_timeout_s]
            self.frame_warnings(f'skin branches {silent} sent no frame for over '
                                f'{self.stale_timeout_s:g} s: zero velocity')
            moving = self.last_command is not None and np.any(self.last_command)
            self.publish_command(np.zeros(self.command_size()), now, force=moving)
            return
        # NaN >= 0 is False: one comparison finds both
        if np.count_nonzero(prox >= 0.0) != prox.size:
            prox = self.unusable_proximity(prox)
        self.rho['proximity'][:] = reaction.proximity_reaction(
            prox, self.threshold_ticks, self.proximity_mode)
        self.publish_command(self.compute(now), now)

    def clock_stopped(self, now, frames):
        """
        Count skin frames since the clock last moved; return True when it has stopped.

        On sim time the timeouts run on /clock: a clock that stops (its publisher gone, a
        stray one repeating a time) while the skin still sends would keep stale data and an
        old tile fresh for ever.
        """
        if now != self.clock_seen_s:
            self.clock_seen_s, self.clock_frames = now, 0
            return False
        self.clock_frames += frames
        return (self.clock_frames > self.clock_stop_frames
                and self.get_clock().ros_time_is_active)

    def unusable_proximity(self, prox):
        """Return a frame whose impossible rows (negative, infinite) are NaN: no reaction."""
        impossible = (prox < 0.0) | np.isinf(prox)
        if impossible.any():
            self.get_logger().warn(
                f'proximity of units {np.asarray(self.su_ids)[impossible].tolist()} is '
                f'{prox[impossible].tolist()}, not a proximity: no reaction from them',
                throttle_duration_sec=5.0)
            prox = np.where(impossible, np.nan, prox)
        dead = np.isnan(prox) & ~impossible
        if dead.any():
            self.get_logger().warn(
                f'units {np.asarray(self.su_ids)[dead].tolist()} send no proximity (dead, '
                'see /diagnostics): no reaction from them', throttle_duration_sec=10.0)
        return prox

    # --- eqs. 7 and 8 ------------------------------------------------------------------------

    def psi_matrix(self):
        """Return psi, units x modalities; made again only when psi or the units change."""
        if self.psi_cache is None:
            n = len(self.su_ids)
            self.psi_cache = np.stack([
                np.broadcast_to(self.psi[m], (n,)) if self.psi[m].size in (1, n)
                else np.zeros(n) for m in self.modalities], axis=1)
        return self.psi_cache

    def tile_problem(self, now):
        """Return why no tile may be used now, or None."""
        if self.tile is None or self.tile_info is None:
            return 'no tile: no motion'
        if now - self.tile_rx_s > self.tile_timeout_s:
            return f'the active tile is {now - self.tile_rx_s:.2f} s old: no motion'
        if self.tile.shape != (len(self.tile_info['su_ids']), len(self.tile_info['dof_names'])):
            return 'the active tile does not match its labels: no motion'
        if self.tile_info['distance'] > self.max_tile_distance:
            return (f'the nearest tile is {self.tile_info["distance"]:.2f} rad away '
                    f'(limit {self.max_tile_distance:.2f}): no motion')
        return None

    def compute(self, now):
        """Return the joint velocity command of the current reactions (command order)."""
        self.unit_reaction = reaction.superpose_unit_reactions(self.psi_matrix(),
                                                               self.rho_matrix)  # eq. 7
        if not np.count_nonzero(self.unit_reaction):    # (a third of .any()'s cost)
            return np.zeros(self.command_size())    # no unit reacts: eq. 8 gives zero
        problem = self.tile_problem(now)
        if problem is not None:
            self.tile_warning(problem)
            return np.zeros(self.command_size())
        if self.reaction == 'normal_dls':
            jacobian = self.tile_jacobian()
            if jacobian is not None:
                omega = np.zeros(jacobian.shape[2])
                for i in np.flatnonzero(self.unit_reaction):
                    omega += reaction.normal_velocities(jacobian[i], self.unit_reaction[i])
                return reaction.clamp_velocities(omega, self.max_velocity)
            if not self.fallback_said:
                self.fallback_said = True
                self.get_logger().warn('normal_dls: the active tile has no Jacobians (a map '
                                       'explored before tiles kept them: explore it again): '
                                       'eq. 8 instead')
        omega = reaction.map_to_joint_velocities(self.mapped_tile(), self.unit_reaction)  # eq. 8
        return reaction.clamp_velocities(omega, self.max_velocity)

    def tile_jacobian(self):
        """
        Return the active tile's Jacobians (units x 3 x joints), or None if it has none.

        Units in /skin/units order, joints in command order; None too for Jacobians that
        are not this tile's.
        """
        info, jacobian = self.tile_info, self.jacobian
        if (jacobian is None or not info.get('jacobian')
                or jacobian.shape != (len(info['su_ids']), 3, len(info['dof_names']))
                # published with its tile, back to back: one of another tile came before
                # this tile did. (The same tile again, every 100 ms, keeps its Jacobians:
                # between the two messages they are the last publication's, the same)
                or self.jacobian_rx_s < self.tile_changed_rx_s - JACOBIAN_WITH_TILE_S):
            return None
        if self.mapped_jacobian is None:
            self.mapped_jacobian = self.in_command_order(jacobian)
        return self.mapped_jacobian

    def mapped_tile(self):
        """
        Return the tile with its rows in /skin/units order and its columns in command order.

        Units the tile does not know and joints it does not have get zero weights; made
        again when a tile or the labels come (10 Hz), not on every frame.
        """
        if self.mapped is None:
            self.mapped = self.in_command_order(self.tile)
        return self.mapped

    def in_command_order(self, table):
        """
        Return a tile's table (tile units x ... x tile joints) in our order.

        Rows in /skin/units order, the last axis in command order; units the tile does
        not know and joints it lacks are zeros.
        """
        rows, columns = self.tile_mapping()
        tile_rows, tile_columns = np.flatnonzero(rows >= 0), np.flatnonzero(columns >= 0)
        by_column = np.zeros(table.shape[:-1] + (len(columns),))
        by_column[..., tile_columns] = table[..., columns[tile_columns]]
        mapped = np.zeros((len(self.su_ids),) + by_column.shape[1:])
        # add.at: a unit named twice in hostile labels sums, as eq. 8 would
        np.add.at(mapped, rows[tile_rows], by_column[tile_rows])
        return mapped

    def tile_mapping(self):
        """
        Return (skin row of each tile row, tile column of each command joint), -1: none.

        Computed when the unit list or the tile's labels change, not on every frame.
        """
        if self.mapping is None:
            row_of = {u: i for i, u in enumerate(self.su_ids)}
            names = self.tile_info['dof_names']
            column = {n: i for i, n in enumerate(names)}
            commanded = [self.joint_names.to_map(j) for j in self.joints] or names
            self.mapping = (
                np.array([row_of.get(u, -1) for u in self.tile_info['su_ids']], dtype=int),
                np.array([column.get(j, -1) for j in commanded], dtype=int))
            lacking = [j for j, c in zip(self.joints, self.mapping[1]) if c < 0]
            if lacking:
                # said once a tile's labels, not once a frame
                self.get_logger().warn(
                    f'joints {lacking} are not in the tile, which has {names}: they get '
                    f'zero velocity ({self.joint_names.describe()})')
        return self.mapping

    def command_size(self):
        if self.joints:
            return len(self.joints)
        return len(self.tile_info['dof_names']) if self.tile_info else 0

    def publish_command(self, command, now=None, force=False):
        if command.size == 0:
            return
        now = messages.clock_s(self) if now is None else now
        idle = not np.count_nonzero(command)     # a third of .any()'s cost
        if idle and not force and now - self.last_publish_s < self.keepalive_period_s:
            return
        layout = self.command_layouts.get(command.size)
        if layout is None:
            layout = self.command_layouts[command.size] = FixedLayout(
                Float64MultiArray(), {'data': ('<f8', command.size)})
        self.command_pub.publish(layout.encode(data=command))
        self.last_publish_s = now
        self.last_command = command

    @holding_lock
    def on_watchdog(self):
        now = messages.clock_s(self)
        if self.quiet_until_s is not None and now > self.quiet_until_s \
                and time.monotonic() > self.quiet_until_wall_s:
            self.get_logger().warn(f'quiet lease lapsed: nobody asked for quiet in the last '
                                   f'{self.quiet_lease_s:g} s (the explorer gone?): reacting '
                                   'again')
            self.quiet_until_s = self.quiet_until_wall_s = None
            self.fresh_baselines()
        if not self.reacting:
            return
        moving = self.last_command is not None and np.any(self.last_command)
        if moving and now - self.loop_alive_s > LOOP_HUNG_S:
            # the last resort: the reaction loop itself has stopped going round
            self.get_logger().error(f'the reaction loop has not run for '
                                    f'{now - self.loop_alive_s:.2f} s: zero velocity')
            self.publish_command(np.zeros(self.command_size()), force=True)

    def on_no_frame(self):
        """No proximity frame for a while (reaction loop): stop the arm once they are stale."""
        now = messages.clock_s(self)
        self.loop_alive_s = now
        if not self.reacting:
            return
        age = now - self.prox_rx_s
        if age <= self.stale_timeout_s:
            return
        # a late frame while the arm stands still changes nothing: said only when the arm
        # was moving, or when the skin has been gone for SKIN_GONE_S
        moving = self.last_command is not None and np.any(self.last_command)
        if self.su_ids is not None and np.isfinite(age) and (moving or age > SKIN_GONE_S):
            self.stale_warning('skin data {} s old: zero velocity', age)
        # at once when the arm moved, else at the keep-alive pace
        self.publish_command(np.zeros(self.command_size()), now, force=moving)

    # --- RViz --------------------------------------------------------------------------------

    def on_marker_readers(self, info):
        """Run the markers' timer while they have readers (RViz came or went)."""
        if info.current_count == 0:
            self.marker_timer.cancel()
            return
        if info.current_count_change > 0 and self.marker_cache is not None:
            self.marker_cache['unsent'][:] = True   # a new reader: every marker again
        if self.marker_timer.is_canceled():
            self.marker_timer.reset()

    def publish_markers(self):
        """
        Publish the markers of the units whose reaction changed, and of those not sent yet.

        RViz keeps a marker until it is replaced, so an unchanged unit is not sent again:
        a full skin of 1260 markers took 150 ms to build and publish, five times a
        second, and held the lock the reaction loop needs. The reactions are copied
        under the lock; the markers are built outside it. Those a reader has not had
        yet go MARKER_CHUNK a tick.
        """
        with self.lock:
            if self.su_ids is None:
                return
            su_ids = list(self.su_ids)
            n = len(su_ids)
            # a unit list that just changed has no reactions yet
            rho_i = (np.abs(self.unit_reaction) if self.unit_reaction is not None
                     and self.unit_reaction.shape == (n,) else np.zeros(n))
            touched = self.rho.get('proximity', np.zeros(n)) > 0
            if touched.shape != (n,):
                touched = np.zeros(n, dtype=bool)
        length = np.round(0.03 + 0.1 * np.minimum(rho_i, 1.0), 3)
        cache = self.marker_cache
        if cache is None or cache['su_ids'] != su_ids:
            cache = self.marker_cache = {'su_ids': su_ids, 'markers': [
                unit_marker(unit) for unit in su_ids], 'unsent': np.ones(n, dtype=bool)}
            changed = np.zeros(n, dtype=bool)
        else:
            changed = (length != cache['length']) | (touched != cache['touched'])
        cache['length'], cache['touched'] = length, touched
        unsent = np.flatnonzero(cache['unsent'] & ~changed)[:MARKER_CHUNK]
        changed[unsent] = True
        cache['unsent'] &= ~changed
        changed = np.flatnonzero(changed)
        if changed.size == 0:
            return
        stamp = self.get_clock().now().to_msg()
        markers = []
        for k in changed.tolist():
            marker = cache['markers'][k]
            marker.header.stamp = stamp
            marker.scale.x = float(length[k])
            marker.color.r, marker.color.b = (1.0, 0.1) if touched[k] else (0.1, 0.9)
            markers.append(marker)
        self.marker_pub.publish(MarkerArray(markers=markers))

    def close(self):
        self.running = False
        self.loop_thread.join(timeout=1.0)
        self.inputs.close()
        self.reader.close()


def main(args=None):
    return run(ReflexMixer, args)


if __name__ == '__main__':
    raise SystemExit(main())
