"""
``python -m skin_reflex explore --urdf FILE --poses FILE --map-out FILE``: a map of any robot.

The sim (on that URDF), the skin bridge, the map server and the explorer, headless, in a
ROS domain of their own; each pose of the poses file (``wire.poses``) is explored, and the
map file is written only when every pose is done. The sim runs in lockstep with the
explorer (``--no-lockstep``: at its own pace), so that a busy machine slows the
exploration down but cannot change it. A bad URDF or poses file: one ``error:`` line and
exit code 2.
"""

import os
import shutil
import sys
import tempfile

from skin_reflex.core.names import EXCITATIONS, METHOD_PAPER, SEQUENTIAL, WEIGHT_METHODS


def add_parser(commands):
    """Add the explore verb."""
    e = commands.add_parser('explore', help='explore poses of any su_<id> URDF, write a map')
    e.add_argument('--urdf', required=True, metavar='SKIN.urdf',
                   help="the sim's robot with its skin (su_<id> links): the arm explored")
    e.add_argument('--poses', required=True, metavar='POSES.yaml',
                   help='the poses to explore, a YAML list of {joint: position} (rad); '
                   'python -m skin_reflex params --robot writes one for a robot')
    e.add_argument('--map-out', required=True, metavar='MAP.yaml',
                   help='where to write the map of the explored tiles, whole once every '
                   'pose is explored (nothing is written if one fails)')
    e.add_argument('--weight-method', choices=WEIGHT_METHODS, default=METHOD_PAPER,
                   help="paper_eq6 (the paper's eq. 6) or regression (least squares on the "
                   "joint motion; the tiles hold each unit's Jacobian)")
    e.add_argument('--excitation', choices=EXCITATIONS, default=SEQUENTIAL,
                   help="sequential (each joint in turn, the paper's) or simultaneous (every "
                   'joint at once, 2 s a pose; needs --weight-method regression)')
    e.add_argument('--no-lockstep', dest='lockstep', action='store_false',
                   help='let the sim run at its own pace (default: it steps only once the '
                   'explorer has answered each joint state, whatever the load)')
    e.set_defaults(verb=run)


def run(args):
    """Explore the poses of a poses file on a URDF; return the exit code."""
    from skin_reflex.bringup.system import explore_poses, running_system
    from skin_reflex.core.exploration import check_excitation
    from skin_reflex.wire.poses import load_poses
    from skin_reflex.sim.robot import SimError, SimulatedArm
    try:
        check_excitation(args.excitation, args.weight_method)
        arm = SimulatedArm(args.urdf)
        joints = list(arm.joint_names)
        arm.close()
        poses = load_poses(args.poses)
    except (SimError, ValueError) as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    for n, pose in enumerate(poses, start=1):
        unknown = sorted(set(pose) - set(joints))
        if unknown:
            print(f'error: pose {n} of {args.poses} names joints {unknown} that {args.urdf} '
                  f'does not have (it has {joints})', file=sys.stderr)
            return 2
    out_dir = os.path.dirname(os.path.abspath(args.map_out))
    os.makedirs(out_dir, exist_ok=True)
    work = tempfile.mkdtemp(prefix='skin_reflex_explore_')
    # the map server writes beside the result; the result appears only when all is done
    partial = os.path.join(work, 'map.yaml')
    print(f'exploring {len(poses)} poses of {args.poses} on {args.urdf} '
          f'({len(joints)} joints)', flush=True)
    try:
        with running_system(work, map_file=partial, urdf=os.path.abspath(args.urdf),
                            key_poses_file=os.path.abspath(args.poses),
                            mixer=False, lockstep=args.lockstep,
                            weight_method=args.weight_method,
                            excitation=args.excitation) as (bringup, client):
            answer = explore_poses(client, timeout_s=120.0 + 120.0 * len(poses))
            bringup.check_alive()
    except (RuntimeError, TimeoutError) as err:
        print(f'error: {err} (logs in {work}/logs)', file=sys.stderr)
        return 1
    if not answer.success:
        print(f'error: {answer.message} (logs in {work}/logs)', file=sys.stderr)
        return 1
    shutil.copyfile(partial, args.map_out + '.tmp')
    os.replace(args.map_out + '.tmp', args.map_out)
    shutil.rmtree(work, ignore_errors=True)   # kept only when something went wrong
    print(f'{answer.message}\nmap written to {args.map_out}', flush=True)
    return 0
