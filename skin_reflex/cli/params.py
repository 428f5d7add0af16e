"""
``python -m skin_reflex params``: the parameter file, the parameters' doc, or a robot's file.

``params`` prints ``config/skin_reflex.yaml`` (every node's parameters with their
defaults), ``--markdown`` ``doc/parameters.md``. ``--robot ROBOT.urdf [--sim-urdf
SKIN.urdf] --out FILE`` writes a whole parameter file for your own robot: its joints in
the URDF's order in every node that names them (those that move a skin unit, where
the sim's URDF has the skin), three key poses of its own (well inside
its joint ranges, away from singular poses: ``core.key_poses``) in ``<FILE
stem>_key_poses.yaml`` beside it, the sim's start pose (the middle of each joint's range)
and both URDFs, and in ``<FILE stem>_joint_limits.yaml`` the joints' limits in
ros2_control's and MoveIt's format: the URDF's velocities and an acceleration any arm
accepts (``core.mixer.DEFAULT_ACCELERATION_RAD_S2``), for the mixer and the sim's check;
set your arm's own there. ``ros2 launch skin_reflex skin_reflex.launch.py params_file:=FILE`` then
runs that robot.
"""

import os
import sys


def add_parser(commands):
    """Add the params verb."""
    p = commands.add_parser('params', help="every node's parameters with their defaults, as "
                            'config/skin_reflex.yaml holds them; or a file for your robot')
    p.add_argument('--markdown', action='store_true',
                   help='doc/parameters.md instead: the same as tables')
    p.add_argument('--robot', metavar='ROBOT.urdf',
                   help="your robot's URDF: write a parameter file for it (needs --out)")
    p.add_argument('--sim-urdf', metavar='SKIN.urdf',
                   help="the sim's robot with its skin (su_<id> links); without it, the file "
                   'is for the real arm (sim:=false), unless ROBOT.urdf has skin links')
    p.add_argument('--out', metavar='FILE', help='where to write the parameter file; the key '
                   'poses go to FILE_key_poses.yaml beside it')
    p.set_defaults(verb=run)


def run(args):
    """Print or write the text; return the exit code."""
    from skin_reflex.ros.parameters.documents import markdown_text, parameter_file_text
    if args.robot is None:
        sys.stdout.write(markdown_text() if args.markdown else parameter_file_text())
        return 0
    if not args.out:
        print('params --robot needs --out FILE (the key poses are written beside it)',
              file=sys.stderr)
        return 2
    try:
        values, poses_text, limits_text = robot_files(args.robot, args.sim_urdf, args.out)
    except ValueError as err:
        print(f'params --robot: {err}', file=sys.stderr)
        return 1
    from skin_reflex.wire.atomic import write_text
    write_text(values['pose_explorer']['key_poses_file'], poses_text)
    write_text(values['reflex_mixer']['joint_limits_file'], limits_text)
    write_text(args.out, parameter_file_text(values, note=(
        f'the parameters of {os.path.basename(args.robot)}: python -m skin_reflex params '
        f'--robot {args.robot}' + (f' --sim-urdf {args.sim_urdf}' if args.sim_urdf else ''))))
    print(f'wrote {args.out}, {values["pose_explorer"]["key_poses_file"]} and '
          f'{values["reflex_mixer"]["joint_limits_file"]}: ros2 launch '
          f'skin_reflex skin_reflex.launch.py params_file:={args.out}')
    return 0


def robot_files(robot, sim_urdf, out):
    """Return ({node: {parameter: value}}, key poses' YAML, joint limits' YAML); ValueError."""
    from skin_reflex.core.key_poses import key_poses, middle_pose
    from skin_reflex.core.mixer import DEFAULT_ACCELERATION_RAD_S2
    from skin_reflex.wire.joint_limits import joint_limits, limits_yaml, urdf_limits
    from skin_reflex.core.robot_model import RobotModel
    from skin_reflex.wire.skin_urdf import parse, strip_skin, unit_links
    from skin_reflex.wire.untrusted import read_text
    text = read_text(robot, 'the robot URDF')
    model = RobotModel(strip_skin(text, robot)[0], robot)
    joints = list(model.joint_names)
    if sim_urdf is None and unit_links(parse(text, robot)):
        sim_urdf = robot
    sim_model = RobotModel(read_text(sim_urdf, 'the sim URDF'), sim_urdf) if sim_urdf else None
    if sim_model is not None:
        missing = [j for j in joints if j not in sim_model.joint_names]
        if missing:
            raise ValueError(f'the sim URDF {sim_urdf} has no joints {missing} of the robot')
        # the joints that move the skin (a gripper's fingers carry none: not explored)
        moving = {j for _, (body, _, _) in sim_model.unit_mounts().items()
                  for j in sim_model.moved_by(body)}
        joints = [j for j in joints if j in moving] or joints
    start = middle_pose(*model.limits(joints))
    poses_file = os.path.splitext(out)[0] + '_key_poses.yaml'
    limits_file = os.path.abspath(os.path.splitext(out)[0] + '_joint_limits.yaml')
    limits = joint_limits(joints, urdf_limits(text, robot), None, [DEFAULT_ACCELERATION_RAD_S2],
                          float('inf'), robot)
    values = {'map_server': {'robot_urdf': os.path.abspath(robot)},
              'reflex_mixer': {'joints': joints, 'robot_urdf': os.path.abspath(robot),
                               'joint_limits_file': limits_file},
              'pose_explorer': {'joints': joints, 'key_poses_file': os.path.abspath(poses_file),
                                'joint_limits_file': limits_file}}
    if sim_urdf:
        values['kuka_sim'] = {'urdf': os.path.abspath(sim_urdf), 'joints': joints,
                              'joint_limits_file': limits_file,
                              'initial_positions': [round(float(v), 4) for v in start]}
    poses = key_poses(model, joints)
    lines = [f'# Key poses of {os.path.basename(robot)}, drawn by python -m skin_reflex params '
             '--robot:', '# well inside the joint ranges, away from singular poses.']
    lines += ['- {' + ', '.join(f'{j}: {v:.4f}' for j, v in zip(joints, pose)) + '}'
              for pose in poses]
    return values, '\n'.join(lines) + '\n', limits_yaml(limits, comment=(
        f'Joint limits of {os.path.basename(robot)}, by python -m skin_reflex params --robot:\n'
        "its URDF's velocities and an acceleration any arm accepts: set your arm's own."))
