"""
Every node's parameters, one table each: what they are called, mean, default and allow.

The nodes declare theirs from these tables (``schema.declare_table``),
``config/skin_reflex.yaml`` and ``doc/parameters.md`` are written from them (``python -m
skin_reflex params``), and tests check both files against them. Importing this module
loads no node and no simulator.
"""

from skin_reflex.core import reaction
from skin_reflex.core.frame_assembly import SENDER_TIMEOUT_S
from skin_reflex.core.mixer import DEFAULT_ACCELERATION_RAD_S2, MODALITIES
from skin_reflex.core.names import (EXCITATIONS, METHOD_PAPER, METHOD_REGRESSION, REACTIONS,
                                    SEQUENTIAL, WEIGHT_METHODS)
from skin_reflex.core.pattern import WINDOWS
from skin_reflex.core.smmap import TILE_SOURCES
from skin_reflex.ros.parameters.schema import (DOUBLE_ARRAY, INTEGER_ARRAY, JOINT_NAME_MAP,
                                               Param, SCHEDULING, skin_port, STRING_ARRAY)
from skin_reflex.ros.paths import default_map_file, default_urdf, share_path

KUKA_SIM = (
    Param('urdf', '', "robot description; skin units are links named su_<id> ('': the "
          'installed urdf/kuka_lbr_skin.urdf)', read_only=True,
          resolve=lambda node: default_urdf()),
    Param('joints', [], 'command order of the velocity interface (empty: every movable '
          'joint of the URDF)', read_only=True, list_type=STRING_ARRAY),
    Param('initial_positions', [], 'start pose in joints order, rad (empty: the default '
          "pose of the default robot, else the middle of each joint's range)", read_only=True,
          list_type=DOUBLE_ARRAY),
    Param('time_step_s', 0.001, 'physics and skin sample period', (1e-4, 0.01),
          read_only=True),
    Param('real_time_factor', 1.0, 'sim seconds per wall second to aim for; 0 runs as fast '
          'as it can', (0.0, 100.0)),
    Param('gui', False, 'open the pybullet GUI', read_only=True),
    # every node on sim time wakes up for each /clock message: 100 Hz, 10 ms of
    # resolution, is plenty for timers and timeouts; data carry their own stamps
    Param('clock_rate_hz', 100.0, '/clock publication rate (sim time)', (1.0, 10000.0),
          read_only=True),
    Param('joint_state_rate_hz', 1000.0, '/joint_states rate (sim time)', (1.0, 10000.0),
          read_only=True),
    Param('command_timeout_s', 0.1, 'no command for this long stops the arm', (0.001, 10.0)),
    Param('lockstep', False, 'step only once the node commanding the arm has answered the '
          'last joint state (as simulated ros2_control hardware steps with its controllers):'
          ' what happens in sim time cannot depend on how busy the machine is',
          read_only=True),
    Param('lockstep_timeout_s', 0.5, 'in lockstep, wall time to wait for an answer; none in '
          'this long: the commander is gone and the sim runs free until the next command',
          (0.001, 60.0), read_only=True),
    Param('velocity_lag_s', 0.02, 'first-order velocity tracking lag of the joints',
          (0.0, 1.0), read_only=True),
    Param('max_force_scale', 1.0, 'joint motor force as a fraction of the URDF effort (< 1: '
          'compliant, coupled joints)', (0.01, 10.0), read_only=True),
    Param('skin_address', '127.0.0.1', 'where the skin datagrams go', read_only=True),
    Param('skin_port', 0, 'UDP port of the skin bridge (0: 47800 + ROS_DOMAIN_ID, so that '
          'systems in two domains on one machine stay apart)', (0, 65535), read_only=True,
          resolve=skin_port),
    Param('skin_ports', [], 'a skin of several branches: the units (in id order) dealt out '
          'in equal blocks to these UDP ports, one skin bridge each (empty: all to '
          'skin_port)', read_only=True, list_type=INTEGER_ARRAY),
    Param('datagram_version', 2, 'the skin datagrams sent: 2, a section datagram of '
          "each section's units a sample (skin_sections); 1, a unit's own datagram, one a "
          'unit and sample (doc/datagram.md)', read_only=True, choices=(1, 2)),
    Param('skin_sections', 0, 'version 2: sections a skin_ports block is dealt into, in '
          'equal blocks of units, as a section unit gathers a patch (0: one a port)',
          (0, 1000), read_only=True),
    Param('whole_body_units', 0, 'a whole-body skin of this many units: synthetic units '
          "after the URDF's, each riding on one of them, with noise of its own "
          "(sim.whole_body; 0: the URDF's units alone)", (0, 65535), read_only=True),
    Param('accel_noise_m_s2', 0.05, 'accelerometer noise (rms)', (0.0, 5.0), read_only=True),
    Param('stuck_unit', 0, 'the unit whose sensors are stuck: from when it is named here, '
          'it sends the sample it had then, as a stuck sensor does (a bridge takes it for '
          'dead after its freeze_samples); 0: none', (0, 65535)),
    Param('touch_script', '', 'YAML touch script that ~/play_touch_script plays'),
    Param('seed', 0, 'noise seed', (0, 2**31 - 1), read_only=True),
    Param('joint_limits_file', '', 'the limits every command is checked against, as a real '
          "arm's controller does: a joint_limits.yaml ('': the installed "
          "config/kuka_joint_limits.yaml for the installed URDF, else the URDF's bounds and "
          'velocities only)', read_only=True),
    Param('strict_limits', False, "a command that breaks a limit stops the arm, as Franka's "
          'controller does, and commands are refused until ~/recover (false: counted and '
          'said only)'),
    *SCHEDULING,
)

SKIN_BRIDGE = (
    Param('listen_address', '127.0.0.1', 'UDP address to listen on', read_only=True),
    Param('listen_port', 0, 'UDP port to listen on (0: 47800 + ROS_DOMAIN_ID, as kuka_sim '
          'sends to by default)', (0, 65535), read_only=True, resolve=skin_port),
    Param('su_ids', [], 'unit ids, in row order (empty: discover them)', read_only=True,
          list_type=INTEGER_ARRAY),
    Param('discovery_s', 0.2, 'how long to listen before the discovered unit list is fixed',
          (0.001, 60.0), read_only=True),
    Param('silence_timeout_s', 0.05, 'a unit silent for this long is dead', (0.001, 10.0)),
    Param('freeze_samples', 500, 'a unit whose raw values do not change for this many '
          'samples is dead', (2, 1_000_000)),
    Param('receive_buffer_bytes', 4 * 1024 * 1024, "the skin socket's kernel receive buffer "
          'asked: what waits there while the bridge is held up (the kernel caps it at '
          'net.core.rmem_max; less granted is said at start)', (65536, 2**31 - 1),
          read_only=True),
    Param('temperature_decimation', 100, 'publish temperature every N frames', (1, 100000),
          read_only=True),
    Param('skin_topic_decimation', 1, 'publish /skin/accel and /skin/proximity every N '
          'frames (1: every frame). The reflex mixer of this process (reflex_path) is '
          'handed the newest frame of every read whatever N; what reads the topics (the '
          'explorer, a recording, a reflex_mixer of its own) gets every Nth: explore at 1',
          (1, 100000)),
    Param('sender_address', '', "take datagrams from this IP address only ('': from the "
          'first sender of a good datagram; another one is adopted when it has been silent '
          f'for {SENDER_TIMEOUT_S:g} s)', read_only=True),
    Param('branch', '', "this bridge's skin branch, when several bridges (each its own "
          "port) share the skin topics: its unit dimension is unit:<branch>; '': the one "
          'bridge of the skin (see skin_reflex.ros.skin_branches)', read_only=True),
    *SCHEDULING,
)

MAP_SERVER = (
    Param('map_file', '', "map YAML to load at start and save to ('': "
          '$ROS_HOME/skin_reflex/map.yaml, ROS_HOME defaulting to ~/.ros); set live, the '
          "next save goes to the new file ('' again: that default)",
          resolve=lambda node: default_map_file()),
    Param('select_period_s', 0.1, 'how often the nearest tile is selected', (0.001, 10.0),
          read_only=True),
    Param('joint_state_timeout_s', 0.5, 'no new /joint_states for this long: stop publishing '
          'the active tile', (0.001, 60.0), read_only=True),
    Param('tile_blending', False, 'beyond the paper: publish the blend of the blend_tiles '
          'nearest tiles, weighted by inverse distance, so that the table does not jump '
          'where the nearest tile changes (false: the nearest tile, as the paper)'),
    Param('blend_tiles', 2, 'how many nearest tiles tile_blending blends', (2, 10)),
    Param('explorer_node', 'pose_explorer', 'the pose explorer whose new tiles are stored; '
          "tiles from any other node are refused (relative: in this node's namespace)",
          read_only=True),
    Param('tile_source', 'explored', "explored: the nearest explored tile (the paper's); "
          "skin_model: the calibrated skin model's tile at the current pose; auto: the "
          'explored tile within model_distance_rad, the model elsewhere',
          choices=TILE_SOURCES),
    Param('model_distance_rad', 0.6, 'under tile_source auto, the model is used where the '
          'nearest explored tile is farther than this', (0.0, 100.0)),
    Param('skin_model_file', '', 'the robot with its calibrated skin, a URDF (map '
          "calibrate's or ~/calibrate's output), loaded at start ('': <map_file>_skin.urdf "
          'beside the map file); ~/calibrate writes it', read_only=True),
    Param('robot_urdf', '', "the robot's URDF that ~/calibrate puts the skin on, its su_ "
          "links ignored ('': the installed urdf/kuka_lbr_skin.urdf); live: the next "
          '~/calibrate reads it', resolve=lambda node: default_urdf()),
    JOINT_NAME_MAP,
    *SCHEDULING,
)

MODALITIES_PARAMETER = Param(
    'modalities', list(MODALITIES), f'modalities to react to, of {", ".join(MODALITIES)}',
    read_only=True, list_type=STRING_ARRAY, choices=MODALITIES)
REFLEX_MIXER = (
    Param('joints', [], "command order, the robot's names (empty: the active tile's joint "
          'order)', read_only=True, list_type=STRING_ARRAY),
    JOINT_NAME_MAP,
    *SCHEDULING,
    Param('max_velocity_rad_s', 0.5, 'clamp on every joint velocity command, below the '
          "URDF's velocity limits", (0.0, 10.0)),
    Param('robot_urdf', '', "the robot's URDF: each joint's position bounds and velocity limit "
          "('': the installed urdf/kuka_lbr_skin.urdf)", read_only=True,
          resolve=lambda node: default_urdf()),
    Param('joint_limits_file', '', 'acceleration and jerk limits per joint: a joint_limits.yaml '
          "of ros2_control's and MoveIt's format ('': the installed config/kuka_joint_limits.yaml "
          'for the installed URDF, else acceleration_limits_rad_s2 and no jerk limits)',
          read_only=True),
    Param('acceleration_limits_rad_s2', [DEFAULT_ACCELERATION_RAD_S2], 'acceleration limit '
          'of every joint (one value) or per joint, without a joint_limits_file',
          read_only=True, list_type=DOUBLE_ARRAY),
    Param('joint_limit_margin_rad', 0.1, 'inside this margin of a position bound no joint '
          'moves toward it', (0.0, 1.0)),
    Param('task_timeout_s', 0.1, 'a task command older than this counts as zero: the arm '
          'ramps to a stop', (0.001, 10.0)),
    Param('joint_state_timeout_s', 0.1, '/joint_states older than this (wall time) allow no '
          "motion: the bounds need the joints' positions", (0.001, 10.0)),
    MODALITIES_PARAMETER,
) + tuple(
    Param(f'psi.{m}', [reaction.DEFAULT_PSI], f'{m} gain per unit in /skin/units order '
          '(+ activates, 0 inhibits, - inverts); one value: every unit',
          list_type=DOUBLE_ARRAY) for m in MODALITIES) + (
    Param('proximity_threshold_ticks', reaction.PROXIMITY_THRESHOLD_TICKS, 'proximity ticks '
          'above which a unit is touched', (0.0, 1023.0)),
    Param('proximity_mode', 'switch', "switch (the paper's) or proportional",
          choices=reaction.PROXIMITY_MODES),
    Param('reaction', 'lateral_eq8', "lateral_eq8 (the paper's eq. 8 on the lateral weights) "
          'or normal_dls (each touched unit moved straight along its normal, by damped least '
          "squares on the tile's Jacobians; eq. 8 for a tile without them)",
          choices=REACTIONS),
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
          'clock_rate_hz between two ticks, and a tenth of a second of wall time, mean '
          'the clock has stopped: zero velocity',
          (0.1, 100000.0), read_only=True),
    Param('react', True, 'react at all (false: quiet until set true again; ~/react true sets '
          'it)'),
    Param('quiet_lease_s', 1.0, 'how long a ~/react false lasts unless asked again (sim '
          'time)', (0.05, 3600.0)),
    Param('chill_threshold_k', 1.0, 'a unit this much colder than its baseline feels a chill',
          (0.01, 50.0), read_only=True),
    Param('impact_threshold_m_s2', 40.0, 'a jump in acceleration this large between samples '
          'is an impact', (0.1, 100.0), read_only=True),
    Param('chill_max_s', reaction.CHILL_MAX_S, 'a chill reaction ends once the unit has '
          'rested this long without cooling further (its temperature is its normal then)',
          (0.1, 600.0), read_only=True),
    Param('impact_max_s', reaction.IMPACT_MAX_S, 'a vibration reaction held this long '
          'without a pause ends (a lasting vibration is no impact) until the unit is quiet',
          (0.01, 600.0), read_only=True),
)

POSE_EXPLORER = (
    Param('joints', [], "joints to explore, in command order, the robot's names (empty: every "
          'joint of /joint_states)', read_only=True, list_type=STRING_ARRAY),
    JOINT_NAME_MAP,
    *SCHEDULING,
    Param('amplitude_rad_s', 0.4, 'pattern amplitude A', (0.01, 5.0)),
    Param('frequency_hz', 2.0, 'pattern frequency f', (0.1, 50.0)),
    Param('duration_s', 0.5, 'pattern length (whole periods)', (0.01, 10.0)),
    Param('window', 'rectangular', f'window F(t), one of {", ".join(WINDOWS)}',
          choices=WINDOWS),
    Param('weight_method', METHOD_PAPER, f"{METHOD_PAPER} (the paper's eq. 6) or "
          f"{METHOD_REGRESSION} (least squares on the measured joint motion: each unit's "
          'Jacobian too, stored in the tile; best with window hann)',
          choices=WEIGHT_METHODS),
    Param('excitation', SEQUENTIAL, "sequential (each joint in turn, the paper's) or "
          'simultaneous (every joint at once, each at a frequency of its own, 2 s a pose; '
          'needs weight_method regression)', choices=EXCITATIONS),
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
    Param('max_retries', 4, 'retries of a joint that did not come back, whose pattern '
          'was interrupted (the skin, a command gap) or whose record its motion does not '
          'explain (skin frames late beyond the search)', (0, 10)),
    Param('max_command_gap_s', 0.03, 'the arm may run this long (sim time) on one command '
          'while a pattern plays; longer (the explorer fell behind the arm): the pattern is '
          'played again once the explorer keeps up', (0.001, 1.0)),
    Param('max_unexplained', 0.25, 'a record whose regression leaves more than this share '
          'of its variance beyond the noise unexplained (skin frames late beyond the '
          "regression's search) is played again; 1 keeps every record", (0.0, 1.0)),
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
    Param('target_pose', [], "the pose ~/move_to drives the arm to, rad in the joints' order "
          '(the joints parameter, else those of /joint_states); live', list_type=DOUBLE_ARRAY),
    Param('mixer_node', 'reflex_mixer', 'the reflex mixer to keep quiet while exploring '
          "(relative: in this node's namespace)", read_only=True),
    Param('joint_limits_file', '', "the arm's joint_limits.yaml (ros2_control's and MoveIt's "
          'format): a pattern beyond one of its acceleration or jerk limits is refused '
          "before it starts, saying what to change ('': none)", read_only=True),
    Param('trace_dir', '', "where to write each exploration's records (npz), for reports; "
          "'': none"),
)

# executable -> its parameter table, in the order the bring-up starts them
TABLES = {
    'kuka_sim': KUKA_SIM,
    'skin_bridge': SKIN_BRIDGE,
    'map_server': MAP_SERVER,
    'reflex_mixer': REFLEX_MIXER,
    'pose_explorer': POSE_EXPLORER,
}
