"""
The whole system: ``ros2 launch skin_reflex skin_reflex.launch.py``.

Arguments: ``sim`` (true: kuka_sim stands in for the arm; false: your arm's velocity
interface takes ``velocity_controller/commands`` and publishes ``joint_states``),
``explorer`` (true: start the pose explorer), ``use_sim_time`` (default: as ``sim``),
``map_file`` (default: the map server's, ``$ROS_HOME/skin_reflex/map.yaml``),
``params_file`` (default: the installed ``config/skin_reflex.yaml``), ``namespace``,
``rviz`` (true: robot_state_publisher with the robot and its calibrated skin, the map
server's skin model beside the map file, or the shipped URDF before any calibration, and
RViz with ``config/skin_reflex.rviz``), ``tile_source`` (the map server's: explored,
skin_model, auto), ``reflex_path`` (true, the default: the skin bridge and the
reflex mixer in one process, ``reflex_path``; false: two processes), and the robot's:
``robot_urdf``, ``sim_urdf``, ``initial_positions``, ``key_poses_file``, ``joint_limits_file`` (each one given
wins over the parameter file's entry; ``skin_reflex.bringup.plan.robot_parameters``).

The node list and each node's parameters come from ``skin_reflex.bringup.plan.launch_plan``,
which ``make demo`` and the tests start too.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from skin_reflex.bringup.plan import (COMBINED, launch_plan, launch_refusal, LaunchRefusal,
                                      ROBOT_ARGUMENTS, rviz_description)
from skin_reflex.wire.skin_urdf import parse, root_link
from skin_reflex.wire.untrusted import read_text

ARGUMENTS = {
    'sim': ('true', 'kuka_sim stands in for the arm and its skin'),
    'explorer': ('true', 'start the pose explorer'),
    'use_sim_time': ('', 'run on /clock (empty: as sim)'),
    'map_file': ('', "the map server's map (empty: $ROS_HOME/skin_reflex/map.yaml)"),
    'params_file': ('', 'parameter file (empty: the installed config/skin_reflex.yaml)'),
    'namespace': ('', 'namespace of every node and topic'),
    'rviz': ('false', 'robot_state_publisher and RViz with config/skin_reflex.rviz'),
    'tile_source': ('', "the map server's tile_source: explored, skin_model or auto "
                    '(empty: the parameter file\'s)'),
    'reflex_path': ('true', 'the skin bridge and the reflex mixer in one process (no DDS '
                    'hop between a skin frame and its command); false: two processes'),
    'robot_urdf': ('', "your robot's URDF, for the calibration and the mixer's joint bounds (its "
                   "su_ links ignored there); "
                   "with sim:=true and skin links in it, the sim's robot too (empty: the "
                   "parameter file's)"),
    'sim_urdf': ('', "the sim's robot with its skin (su_<id> links); alone, the robot too "
                 "(empty: the parameter file's)"),
    'initial_positions': ('', "the sim's start pose, rad in joint order: '[0.0, 0.5, ...]' "
                          "(empty: the parameter file's)"),
    'key_poses_file': ('', "the poses ~/explore_key_poses explores, a YAML list of {joint: "
                       "position} (empty: the parameter file's)"),
    'joint_limits_file': ('', "the arm's acceleration and jerk limits, a joint_limits.yaml of "
                          "ros2_control's and MoveIt's format, for the mixer and the sim's "
                          "check (empty: the parameter file's)"),
}


def flag(text):
    return text.strip().lower() in ('true', '1', 'yes', 'on')


def nodes(context):
    value = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    # what the launch cannot start is refused before any node starts: a launch that fails
    # part-way leaves what it started running
    refusal = launch_refusal(flag(value['rviz']))
    if refusal:
        raise RuntimeError(refusal)
    sim = flag(value['sim'])
    use_sim_time = flag(value['use_sim_time']) if value['use_sim_time'] else sim
    namespace = value['namespace']
    robot = {name: value[name] for name in ROBOT_ARGUMENTS}
    try:
        plan = launch_plan(
            sim=sim, explorer=flag(value['explorer']), use_sim_time=use_sim_time,
            map_file=value['map_file'], params_file=value['params_file'],
            reflex_path=flag(value['reflex_path']), tile_source=value['tile_source'],
            robot=robot)
    except LaunchRefusal as err:
        raise RuntimeError(str(err)) from None
    actions = [
        # an executable of several nodes keeps their own names (no name=: no __node remap)
        Node(package='skin_reflex', executable=executable,
             name=None if executable in COMBINED else executable,
             namespace=namespace, parameters=parameters, output='screen', emulate_tty=True)
        for executable, parameters in plan]
    if flag(value['rviz']):
        share = get_package_share_directory('skin_reflex')
        description = read_text(rviz_description(value['map_file'], robot['robot_urdf']
                                                 or robot['sim_urdf']), 'the robot for RViz')
        actions += [
            Node(package='robot_state_publisher', executable='robot_state_publisher',
                 namespace=namespace, parameters=[{'robot_description': description,
                                                   'use_sim_time': use_sim_time}]),
            Node(package='rviz2', executable='rviz2', namespace=namespace,
                 # the robot's own root link, whatever the robot
                 arguments=['-d', os.path.join(share, 'config', 'skin_reflex.rviz'),
                            '-f', root_link(parse(description))],
                 parameters=[{'use_sim_time': use_sim_time}]),
        ]
    return actions


def generate_launch_description():
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=description)
         for name, (default, description) in ARGUMENTS.items()]
        + [OpaqueFunction(function=nodes)])
