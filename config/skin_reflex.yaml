# skin_reflex: every node's parameters, with their defaults and what each does.
# Written by `python -m skin_reflex params` from the nodes' own tables (a test checks it).
# ros2 launch skin_reflex skin_reflex.launch.py and `make demo` read this file; copy it,
# change what you need and pass it: `ros2 launch skin_reflex skin_reflex.launch.py
# params_file:=my.yaml`, or `ros2 run skin_reflex <node> --ros-args --params-file my.yaml`.
# A key /**/<node> matches that node in any namespace. '' and 0 stand for a default that
# depends on the machine; the node sets the value it uses (ros2 param get shows it).
/**:
  ros__parameters:
    # every node but kuka_sim runs on kuka_sim's /clock (on a real arm: false)
    use_sim_time: true
    # MAP_NAME=ROBOT_NAME entries: what a joint of the map is called on this robot (a joint not
    #   listed: the same name); one list for map_server, reflex_mixer and pose_explorer [read-only]
    joint_name_map: []
    # nice value of every thread of the process: below 0 the 1 kHz path runs before normal work on
    #   a busy machine (needs CAP_SYS_NICE or an RLIMIT_NICE; without: one warning, 0) [-20 to 19,
    #   read-only]
    nice: 0
    # SCHED_FIFO priority of every thread of the process, as ros2_control's controller_manager runs
    #   its loop (needs an rtprio limit; without: one warning); 0: the normal scheduler. It starves
    #   normal processes when real-time work exceeds the machine [0 to 99, read-only]
    realtime_priority: 0

/**/kuka_sim:
  ros__parameters:
    # the sim is the clock
    use_sim_time: false
    # robot description; skin units are links named su_<id> ('': the installed
    #   urdf/kuka_lbr_skin.urdf) [read-only]
    urdf: ''
    # command order of the velocity interface (empty: every movable joint of the URDF) [read-only]
    joints: []
    # start pose in joints order, rad (empty: the default pose of the default robot, else the
    #   middle of each joint's range) [read-only]
    initial_positions: []
    # physics and skin sample period [0.0001 to 0.01, read-only]
    time_step_s: 0.001
    # sim seconds per wall second to aim for; 0 runs as fast as it can [0 to 100, live]
    real_time_factor: 1.0
    # open the pybullet GUI [read-only]
    gui: false
    # /clock publication rate (sim time) [1 to 10000, read-only]
    clock_rate_hz: 100.0
    # /joint_states rate (sim time) [1 to 10000, read-only]
    joint_state_rate_hz: 1000.0
    # no command for this long stops the arm [0.001 to 10, live]
    command_timeout_s: 0.1
    # step only once the node commanding the arm has answered the last joint state (as simulated
    #   ros2_control hardware steps with its controllers): what happens in sim time cannot depend
    #   on how busy the machine is [read-only]
    lockstep: false
    # in lockstep, wall time to wait for an answer; none in this long: the commander is gone and
    #   the sim runs free until the next command [0.001 to 60, read-only]
    lockstep_timeout_s: 0.5
    # first-order velocity tracking lag of the joints [0 to 1, read-only]
    velocity_lag_s: 0.02
    # joint motor force as a fraction of the URDF effort (< 1: compliant, coupled joints) [0.01 to
    #   10, read-only]
    max_force_scale: 1.0
    # where the skin datagrams go [read-only]
    skin_address: '127.0.0.1'
    # UDP port of the skin bridge (0: 47800 + ROS_DOMAIN_ID, so that systems in two domains on one
    #   machine stay apart) [0 to 65535, read-only]
    skin_port: 0
    # a skin of several branches: the units (in id order) dealt out in equal blocks to these UDP
    #   ports, one skin bridge each (empty: all to skin_port) [read-only]
    skin_ports: []
    # the skin datagrams sent: 2, a section datagram of each section's units a sample
    #   (skin_sections); 1, a unit's own datagram, one a unit and sample (doc/datagram.md)
    #   [read-only]
    datagram_version: 2
    # version 2: sections a skin_ports block is dealt into, in equal blocks of units, as a section
    #   unit gathers a patch (0: one a port) [0 to 1000, read-only]
    skin_sections: 0
    # a whole-body skin of this many units: synthetic units after the URDF's, each riding on one of
    #   them, with noise of its own (sim.whole_body; 0: the URDF's units alone) [0 to 65535,
    #   read-only]
    whole_body_units: 0
    # accelerometer noise (rms) [0 to 5, read-only]
    accel_noise_m_s2: 0.05
    # the unit whose sensors are stuck: from when it is named here, it sends the sample it had
    #   then, as a stuck sensor does (a bridge takes it for dead after its freeze_samples); 0: none
    #   [0 to 65535, live]
    stuck_unit: 0
    # YAML touch script that ~/play_touch_script plays [live]
    touch_script: ''
    # noise seed [0 to 2.14748e+09, read-only]
    seed: 0
    # the limits every command is checked against, as a real arm's controller does: a
    #   joint_limits.yaml ('': the installed config/kuka_joint_limits.yaml for the installed URDF,
    #   else the URDF's bounds and velocities only) [read-only]
    joint_limits_file: ''
    # a command that breaks a limit stops the arm, as Franka's controller does, and commands are
    #   refused until ~/recover (false: counted and said only) [live]
    strict_limits: false

/**/skin_bridge:
  ros__parameters:
    # UDP address to listen on [read-only]
    listen_address: '127.0.0.1'
    # UDP port to listen on (0: 47800 + ROS_DOMAIN_ID, as kuka_sim sends to by default) [0 to
    #   65535, read-only]
    listen_port: 0
    # unit ids, in row order (empty: discover them) [read-only]
    su_ids: []
    # how long to listen before the discovered unit list is fixed [0.001 to 60, read-only]
    discovery_s: 0.2
    # a unit silent for this long is dead [0.001 to 10, live]
    silence_timeout_s: 0.05
    # a unit whose raw values do not change for this many samples is dead [2 to 1e+06, live]
    freeze_samples: 500
    # the skin socket's kernel receive buffer asked: what waits there while the bridge is held up
    #   (the kernel caps it at net.core.rmem_max; less granted is said at start) [65536 to
    #   2.14748e+09, read-only]
    receive_buffer_bytes: 4194304
    # publish temperature every N frames [1 to 100000, read-only]
    temperature_decimation: 100
    # publish /skin/accel and /skin/proximity every N frames (1: every frame). The reflex mixer of
    #   this process (reflex_path) is handed the newest frame of every read whatever N; what reads
    #   the topics (the explorer, a recording, a reflex_mixer of its own) gets every Nth: explore
    #   at 1 [1 to 100000, live]
    skin_topic_decimation: 1
    # take datagrams from this IP address only ('': from the first sender of a good datagram;
    #   another one is adopted when it has been silent for 0.5 s) [read-only]
    sender_address: ''
    # this bridge's skin branch, when several bridges (each its own port) share the skin topics:
    #   its unit dimension is unit:<branch>; '': the one bridge of the skin (see
    #   skin_reflex.ros.skin_branches) [read-only]
    branch: ''

/**/map_server:
  ros__parameters:
    # map YAML to load at start and save to ('': $ROS_HOME/skin_reflex/map.yaml, ROS_HOME
    #   defaulting to ~/.ros); set live, the next save goes to the new file ('' again: that
    #   default) [live]
    map_file: ''
    # how often the nearest tile is selected [0.001 to 10, read-only]
    select_period_s: 0.1
    # no new /joint_states for this long: stop publishing the active tile [0.001 to 60, read-only]
    joint_state_timeout_s: 0.5
    # beyond the paper: publish the blend of the blend_tiles nearest tiles, weighted by inverse
    #   distance, so that the table does not jump where the nearest tile changes (false: the
    #   nearest tile, as the paper) [live]
    tile_blending: false
    # how many nearest tiles tile_blending blends [2 to 10, live]
    blend_tiles: 2
    # the pose explorer whose new tiles are stored; tiles from any other node are refused
    #   (relative: in this node's namespace) [read-only]
    explorer_node: 'pose_explorer'
    # explored: the nearest explored tile (the paper's); skin_model: the calibrated skin model's
    #   tile at the current pose; auto: the explored tile within model_distance_rad, the model
    #   elsewhere [live]
    tile_source: 'explored'
    # under tile_source auto, the model is used where the nearest explored tile is farther than
    #   this [0 to 100, live]
    model_distance_rad: 0.6
    # the robot with its calibrated skin, a URDF (map calibrate's or ~/calibrate's output), loaded
    #   at start ('': <map_file>_skin.urdf beside the map file); ~/calibrate writes it [read-only]
    skin_model_file: ''
    # the robot's URDF that ~/calibrate puts the skin on, its su_ links ignored ('': the installed
    #   urdf/kuka_lbr_skin.urdf); live: the next ~/calibrate reads it [live]
    robot_urdf: ''

/**/reflex_mixer:
  ros__parameters:
    # command order, the robot's names (empty: the active tile's joint order) [read-only]
    joints: []
    # clamp on every joint velocity command, below the URDF's velocity limits [0 to 10, live]
    max_velocity_rad_s: 0.5
    # the robot's URDF: each joint's position bounds and velocity limit ('': the installed
    #   urdf/kuka_lbr_skin.urdf) [read-only]
    robot_urdf: ''
    # acceleration and jerk limits per joint: a joint_limits.yaml of ros2_control's and MoveIt's
    #   format ('': the installed config/kuka_joint_limits.yaml for the installed URDF, else
    #   acceleration_limits_rad_s2 and no jerk limits) [read-only]
    joint_limits_file: ''
    # acceleration limit of every joint (one value) or per joint, without a joint_limits_file
    #   [read-only]
    acceleration_limits_rad_s2: [2.0]
    # inside this margin of a position bound no joint moves toward it [0 to 1, live]
    joint_limit_margin_rad: 0.1
    # a task command older than this counts as zero: the arm ramps to a stop [0.001 to 10, live]
    task_timeout_s: 0.1
    # /joint_states older than this (wall time) allow no motion: the bounds need the joints'
    #   positions [0.001 to 10, live]
    joint_state_timeout_s: 0.1
    # modalities to react to, of proximity, temperature, vibration [read-only]
    modalities: ['proximity', 'temperature', 'vibration']
    # proximity gain per unit in /skin/units order (+ activates, 0 inhibits, - inverts); one value:
    #   every unit [live]
    psi.proximity: [0.4]
    # temperature gain per unit in /skin/units order (+ activates, 0 inhibits, - inverts); one
    #   value: every unit [live]
    psi.temperature: [0.4]
    # vibration gain per unit in /skin/units order (+ activates, 0 inhibits, - inverts); one value:
    #   every unit [live]
    psi.vibration: [0.4]
    # proximity ticks above which a unit is touched [0 to 1023, live]
    proximity_threshold_ticks: 350.0
    # switch (the paper's) or proportional [live]
    proximity_mode: 'switch'
    # lateral_eq8 (the paper's eq. 8 on the lateral weights) or normal_dls (each touched unit moved
    #   straight along its normal, by damped least squares on the tile's Jacobians; eq. 8 for a
    #   tile without them) [live]
    reaction: 'lateral_eq8'
    # older skin data stops the arm [0.001 to 1, live]
    stale_timeout_s: 0.02
    # a tile not refreshed for this long counts as none [0.01 to 60, live]
    tile_timeout_s: 0.5
    # farther from the nearest tile, no motion [0 to 100, live]
    max_tile_distance_rad: 0.6
    # zero commands are repeated this often [0.001 to 0.09, read-only]
    keepalive_period_s: 0.05
    # the map server whose tiles count; tiles from any other node are refused (relative: in this
    #   node's namespace) [read-only]
    map_server_node: 'map_server'
    # skin frames a second of sim time (the sim's 1 / time_step_s) [1 to 100000, read-only]
    skin_rate_hz: 1000.0
    # /clock messages a second of sim time (kuka_sim's clock_rate_hz): on sim time, far more skin
    #   frames than skin_rate_hz / clock_rate_hz between two ticks, and a tenth of a second of wall
    #   time, mean the clock has stopped: zero velocity [0.1 to 100000, read-only]
    clock_rate_hz: 100.0
    # react at all (false: quiet until set true again; ~/react true sets it) [live]
    react: true
    # how long a ~/react false lasts unless asked again (sim time) [0.05 to 3600, live]
    quiet_lease_s: 1.0
    # a unit this much colder than its baseline feels a chill [0.01 to 50, read-only]
    chill_threshold_k: 1.0
    # a jump in acceleration this large between samples is an impact [0.1 to 100, read-only]
    impact_threshold_m_s2: 40.0
    # a chill reaction ends once the unit has rested this long without cooling further (its
    #   temperature is its normal then) [0.1 to 600, read-only]
    chill_max_s: 3.0
    # a vibration reaction held this long without a pause ends (a lasting vibration is no impact)
    #   until the unit is quiet [0.01 to 600, read-only]
    impact_max_s: 2.0

/**/pose_explorer:
  ros__parameters:
    # joints to explore, in command order, the robot's names (empty: every joint of /joint_states)
    #   [read-only]
    joints: []
    # pattern amplitude A [0.01 to 5, live]
    amplitude_rad_s: 0.4
    # pattern frequency f [0.1 to 50, live]
    frequency_hz: 2.0
    # pattern length (whole periods) [0.01 to 10, live]
    duration_s: 0.5
    # window F(t), one of rectangular, hann [live]
    window: 'rectangular'
    # paper_eq6 (the paper's eq. 6) or regression (least squares on the measured joint motion: each
    #   unit's Jacobian too, stored in the tile; best with window hann) [live]
    weight_method: 'paper_eq6'
    # sequential (each joint in turn, the paper's) or simultaneous (every joint at once, each at a
    #   frequency of its own, 2 s a pose; needs weight_method regression) [live]
    excitation: 'sequential'
    # recording before the pattern [0 to 5, live]
    pre_s: 0.5
    # recording after the pattern [0 to 5, live]
    post_s: 0.5
    # the pattern must stay below this velocity [0.01 to 10, live]
    max_velocity_rad_s: 1.0
    # the pattern must stay below this acceleration [0.01 to 100, live]
    max_acceleration_rad_s2: 10.0
    # Ax + Ay + Az below this: the joint does not move the unit, weight 0 [0 to 100, live]
    noise_floor_m_s2: 0.5
    # a joint must come back this close to the pose [0.0001 to 1, live]
    return_tolerance_rad: 0.02
    # retries of a joint that did not come back, whose pattern was interrupted (the skin, a command
    #   gap) or whose record its motion does not explain (skin frames late beyond the search) [0 to
    #   10, live]
    max_retries: 4
    # the arm may run this long (sim time) on one command while a pattern plays; longer (the
    #   explorer fell behind the arm): the pattern is played again once the explorer keeps up
    #   [0.001 to 1, live]
    max_command_gap_s: 0.03
    # a record whose regression leaves more than this share of its variance beyond the noise
    #   unexplained (skin frames late beyond the regression's search) is played again; 1 keeps
    #   every record [0 to 1, live]
    max_unexplained: 0.25
    # speed of moves between poses [0.01 to 2, live]
    move_speed_rad_s: 0.4
    # a move ends this close to its target [0.0001 to 0.1, live]
    move_tolerance_rad: 0.003
    # a touched unit aborts the exploration [0 to 1023, live]
    touch_threshold_ticks: 350.0
    # skin frame rate (the sim's 1 / time_step_s) [10 to 100000, read-only]
    skin_rate_hz: 1000.0
    # no skin frame for this long (sim time) while a pattern plays: stop the arm; play it again if
    #   the frames come back, else abort [0.01 to 10, read-only]
    skin_timeout_s: 0.25
    # YAML list of {joint: position} poses for ~/explore_key_poses ('': the installed
    #   config/key_poses.yaml) [live]
    key_poses_file: ''
    # the pose ~/move_to drives the arm to, rad in the joints' order (the joints parameter, else
    #   those of /joint_states); live [live]
    target_pose: []
    # the reflex mixer to keep quiet while exploring (relative: in this node's namespace)
    #   [read-only]
    mixer_node: 'reflex_mixer'
    # the arm's joint_limits.yaml (ros2_control's and MoveIt's format): a pattern beyond one of its
    #   acceleration or jerk limits is refused before it starts, saying what to change ('': none)
    #   [read-only]
    joint_limits_file: ''
    # where to write each exploration's records (npz), for reports; '': none [live]
    trace_dir: ''
