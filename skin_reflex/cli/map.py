"""
``map compare``, ``map rebuild`` and ``map rename-joints``: work on a map file.

- ``compare --urdf FILE --map FILE [--json]``: every tile against the kinematics of the
  URDF it was learned on (``sim.map_compare``);
- ``rebuild BAG --out FILE``: the tiles of the explorations a bag holds, computed again
  offline (``clients.map_rebuild``), with the method used online or another;
- ``rename-joints --map FILE [--out FILE] OLD=NEW ...``: the map's joints renamed, e.g.
  the sim's to a real arm driver's (the file replaced atomically);
- ``calibrate --robot ROBOT.urdf --map FILE --out SKIN.urdf [--json]``: where each unit
  sits on the robot (``core.calibration``), written as the robot with its skin.

A missing, damaged or unfit file: one ``error:`` line and exit code 2.
"""

import sys

from skin_reflex.core.names import METHOD_PAPER, WEIGHT_METHODS


def add_parser(commands):
    """Add the map verbs."""
    m = commands.add_parser('map', help='work on a map file').add_subparsers(
        dest='map_command', required=True)
    c = m.add_parser('compare', help="a map against the kinematics of the robot's URDF")
    c.add_argument('--urdf', required=True)
    c.add_argument('--map', required=True)
    c.add_argument('--json', action='store_true', help='{"tiles": [...]}, one per tile')
    c.set_defaults(verb=compare)
    b = m.add_parser('rebuild', help='compute the tiles of the explorations a bag holds '
                     'again, offline (with the method used online, or another)')
    b.add_argument('bag')
    b.add_argument('--out', required=True, help='the new map file (never written over)')
    b.add_argument('--weight-method', choices=WEIGHT_METHODS, default=METHOD_PAPER)
    b.set_defaults(verb=rebuild)
    n = m.add_parser('rename-joints', help="rename a map's joints, e.g. those of the sim to "
                     "those of a real arm's driver (the file is replaced atomically)")
    n.add_argument('--map', required=True)
    n.add_argument('--out', help='write the renamed map here (default: replace --map)')
    n.add_argument('renames', nargs='+', metavar='OLD=NEW',
                   help="a map joint's name and its new name, as joint_name_map entries")
    n.set_defaults(verb=rename_joints)
    k = m.add_parser('calibrate', help='find where each skin unit sits on the robot from '
                     "the map's Jacobians and gravity; write the robot with its skin")
    k.add_argument('--robot', required=True, help="the robot's URDF (its su_ links ignored)")
    k.add_argument('--map', required=True)
    k.add_argument('--out', required=True, help='the robot with its skin, a URDF (never '
                   'one of the inputs)')
    k.add_argument('--joint-name-map', nargs='*', default=[], metavar='MAP=ROBOT',
                   help="what a map joint is called in the robot's URDF")
    k.add_argument('--json', action='store_true', help='{"units": [...]}, one per unit')
    k.set_defaults(verb=calibrate)


def compare(args):
    """Measure a map against a URDF; return the exit code."""
    from skin_reflex.core.smmap import MapError
    from skin_reflex.sim.map_compare import as_json, compare_map, CompareError, table
    from skin_reflex.sim.robot import SimError
    try:
        results = compare_map(args.urdf, args.map)
    except (MapError, SimError, CompareError, OSError) as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    print(as_json(results) if args.json else table(results))
    return 0


def rebuild(args):
    """Rebuild a bag's tiles into a new map file; return the exit code."""
    from skin_reflex.clients import map_rebuild
    return map_rebuild.main(args)


def rename_joints(args):
    """Rename a map's joints; return the exit code."""
    from skin_reflex.core.joint_names import JointNameError, JointNames
    from skin_reflex.core.smmap import MapError, SensoryMotorMap
    out = args.out or args.map
    try:
        names = JointNames(args.renames).robot_of
        renamed = SensoryMotorMap.load(args.map).renamed_joints(names)
        renamed.save(out)
    except (JointNameError, MapError, OSError) as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    print(f'renamed {len(names)} joints in {len(renamed)} tiles: '
          + ', '.join(f'{old} -> {new}' for old, new in names.items()) + f'; wrote {out}')
    return 0


def calibrate(args):
    """Calibrate the skin onto a robot; write the skin URDF; return the exit code."""
    import json
    from skin_reflex.core.calibration import calibrate_isolated, CalibrationError, summary
    from skin_reflex.core.isolation import IsolationError
    from skin_reflex.core.joint_names import JointNameError, JointNames
    from skin_reflex.core.smmap import MapError, SensoryMotorMap
    from skin_reflex.wire.atomic import check_target, write_text
    keep = ((args.robot, 'the robot URDF (--robot)'), (args.map, 'the map (--map)'))
    try:
        try:
            check_target(args.out, keep)
        except OSError as err:
            raise CalibrationError(f'--out {err}') from None
        names = JointNames(args.joint_name_map)
        smmap = SensoryMotorMap.load(args.map)
        mounts, skin_text, ignored = calibrate_isolated(args.robot, smmap, names.entries())
        if ignored:
            print(f'{args.robot}: its {len(ignored)} su_ links ignored (units {ignored}): '
                  'the robot is taken without its skin', file=sys.stderr)
        write_text(args.out, skin_text, keep)
    except (CalibrationError, IsolationError, JointNameError, MapError, OSError) as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({'units': [m.as_dict() for m in mounts]}, indent=1))
    else:
        print('\n'.join(summary(mounts)))
        print(f'wrote {args.out}: {sum(m.status != "excluded" for m in mounts)} of '
              f'{len(mounts)} units')
    return 0
