"""
What the system is: its executables, the nodes each holds, and their parameters.

``launch/skin_reflex.launch.py``, ``make demo`` and the tests start the same node list
(``system_nodes``) with the same shipped parameter file (``config/skin_reflex.yaml``):
``launch_plan`` is what the launch file starts.
"""

import os

from skin_reflex.ros.paths import share_path

NODES = ('kuka_sim', 'skin_bridge', 'map_server', 'reflex_mixer', 'pose_explorer')
# executables that hold several of the nodes in one process
COMBINED = {'reflex_path': ('skin_bridge', 'reflex_mixer')}


def system_nodes(sim=True, explorer=True, mixer=True, reflex_path=False):
    """
    Return the executables of the system, in start order: what the launch file starts.

    ``reflex_path``: the skin bridge and the mixer in one process (``reflex_path``).
    """
    names = [name for name in NODES
             if (sim or name != 'kuka_sim') and (explorer or name != 'pose_explorer')
             and (mixer or name != 'reflex_mixer')]
    if reflex_path and mixer:
        names = [name for name in names if name != 'reflex_mixer']
        names[names.index('skin_bridge')] = 'reflex_path'
    return names


def node_names(executable):
    """Return the names of the nodes an executable holds."""
    return COMBINED.get(executable, (executable,))


# the launch arguments of the robot, and the node parameters each one sets (an argument
# that is given is passed after the parameter file, so it wins over the file's entry)
ROBOT_ARGUMENTS = {
    'robot_urdf': (('map_server', 'robot_urdf'), ('reflex_mixer', 'robot_urdf')),
    'sim_urdf': (('kuka_sim', 'urdf'),),
    'initial_positions': (('kuka_sim', 'initial_positions'),),
    'key_poses_file': (('pose_explorer', 'key_poses_file'),),
    'joint_limits_file': (('reflex_mixer', 'joint_limits_file'),
                          ('kuka_sim', 'joint_limits_file'),
                          ('pose_explorer', 'joint_limits_file')),
}


class LaunchRefusal(ValueError):
    """A launch that cannot start as asked; the message says what to give."""


def robot_parameters(sim=True, robot_urdf='', sim_urdf='', initial_positions='',
                     key_poses_file='', joint_limits_file=''):
    """
    Return {node: {parameter: value}} of the robot's launch arguments that are given.

    Raise LaunchRefusal for a robot the sim cannot stand in for: with ``sim``, a
    ``robot_urdf`` without skin links (``su_<id>``) needs a ``sim_urdf`` of the robot
    with its skin, and the KUKA never stands in for it. A ``sim_urdf`` alone is the
    robot too (its skin links ignored where the robot is meant); a ``robot_urdf`` with
    skin links alone is the sim's robot too.
    """
    values = {'robot_urdf': robot_urdf, 'sim_urdf': sim_urdf,
              'initial_positions': initial_positions, 'key_poses_file': key_poses_file,
              'joint_limits_file': joint_limits_file}
    if values['initial_positions']:
        values['initial_positions'] = positions_argument(initial_positions)
    if sim and robot_urdf and not sim_urdf:
        if not skin_units(robot_urdf, 'robot_urdf'):
            raise LaunchRefusal(
                f'robot_urdf:={robot_urdf} has no skin (no su_<id> links), and sim:=true '
                'needs the robot with its skin: give sim_urdf:=SKIN.urdf too (python -m '
                'skin_reflex params --robot ROBOT.urdf --sim-urdf SKIN.urdf writes a '
                'parameter file of both), or sim:=false on the real arm: nothing was started')
        values['sim_urdf'] = robot_urdf
    if sim_urdf and not robot_urdf:
        values['robot_urdf'] = sim_urdf
    if sim_urdf:
        skin_units(sim_urdf, 'sim_urdf')        # a file that is there and is a URDF
    parameters = {}
    for argument, targets in ROBOT_ARGUMENTS.items():
        if values[argument] in ('', None) or (argument == 'sim_urdf' and not sim):
            continue
        for node, name in targets:
            parameters.setdefault(node, {})[name] = values[argument]
    return parameters


def positions_argument(text):
    """Return the positions of an ``initial_positions:=[...]`` argument, or raise."""
    from skin_reflex.wire.yaml_text import load_yaml_text
    values = load_yaml_text(text, 'initial_positions', LaunchRefusal)
    if not isinstance(values, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        raise LaunchRefusal(f'initial_positions:={text} is not a list of positions in rad '
                            "(initial_positions:='[0.0, 0.5, 0.0]')")
    return [float(v) for v in values]


def skin_units(path, argument):
    """Return the skin unit ids of a URDF file, or raise LaunchRefusal saying why not."""
    from skin_reflex.wire.skin_urdf import parse, SkinUrdfError, unit_links
    from skin_reflex.wire.untrusted import read_text
    try:
        return unit_links(parse(read_text(path, argument, SkinUrdfError), argument))
    except SkinUrdfError as err:
        raise LaunchRefusal(f'{argument}:={path}: {err}: nothing was started') from None


def launch_plan(sim=True, explorer=True, use_sim_time=None, map_file='', params_file='',
                reflex_path=True, tile_source='', robot=None):
    """
    Return what the launch file starts: [(executable, [parameter file, overrides])].

    ``sim``: kuka_sim stands in for the arm (else your arm's velocity interface is on
    the graph); ``use_sim_time`` defaults to ``sim``; ``map_file`` overrides the map
    server's; ``params_file`` replaces the shipped one; ``reflex_path`` (the default)
    runs the skin bridge and the mixer in one process, False in two; ``tile_source``
    overrides the map server's (explored, skin_model, auto); ``robot``: the robot's
    launch arguments (``ROBOT_ARGUMENTS``), as ``robot_parameters`` takes them.
    """
    use_sim_time = sim if use_sim_time is None else use_sim_time
    robot = robot_parameters(sim, **(robot or {}))
    plan = []
    for executable in system_nodes(sim, explorer, reflex_path=reflex_path):
        overrides = {} if executable == 'kuka_sim' else {'use_sim_time': bool(use_sim_time)}
        if executable == 'map_server' and map_file:
            overrides['map_file'] = map_file
        if executable == 'map_server' and tile_source:
            overrides['tile_source'] = tile_source
        for node in node_names(executable):
            overrides.update(robot.get(node, {}))
        plan.append((executable, [params_file or parameter_file(), overrides]))
    return plan


def parameter_file():
    """Return the shipped parameter file: every node's parameters with their defaults."""
    return share_path('config', 'skin_reflex.yaml')


def rviz_description(map_file='', robot_urdf=''):
    """
    Return the path of the URDF RViz shows: the calibrated skin model, else the robot's.

    The calibrated model is the map server's default ``skin_model_file``, beside the map
    file (``python -m skin_reflex map calibrate`` or ``~/calibrate`` writes it); before
    a calibration, the robot's URDF (default: the shipped KUKA).
    """
    from skin_reflex.ros.paths import default_map_file, default_urdf
    from skin_reflex.wire.skin_urdf import beside_map
    model = beside_map(map_file or default_map_file())
    return model if os.path.exists(model) else (robot_urdf or default_urdf())


# what rviz:=true starts besides the system, by package
RVIZ_PACKAGES = ('robot_state_publisher', 'rviz2')


def missing_packages(packages, has_package=None):
    """
    Return the packages of a list that are not installed (ament's index), in its order.

    ``has_package(name)``: whether one is (default: the ament index). A launch checks
    what it needs before it starts anything: one that fails part-way leaves the nodes it
    started behind.
    """
    if has_package is None:
        from ament_index_python.packages import get_package_share_directory, \
            PackageNotFoundError

        def has_package(name):
            try:
                get_package_share_directory(name)
                return True
            except PackageNotFoundError:
                return False
    return [name for name in packages if not has_package(name)]


def launch_refusal(rviz, has_package=None):
    """Return why a launch with these arguments cannot start at all, or None."""
    missing = missing_packages(RVIZ_PACKAGES, has_package) if rviz else []
    if missing:
        debs = ' '.join('ros-jazzy-' + m.replace('_', '-') for m in missing)
        return (f'rviz:=true needs the packages {", ".join(missing)}, which are not installed '
                f'(sudo apt install {debs}), or leave rviz false: nothing was started')
    return None
