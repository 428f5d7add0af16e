"""
``python -m skin_reflex demo | explore``: the whole system, started as processes.

``demo [--out demo_report]``: every node on the simulated arm; explores the key poses of
``config/key_poses.yaml``, plays the touches of ``config/demo_touches.yaml`` and writes
the report (map, tile pictures, exploration traces, touch table, summary.json).

``explore --urdf FILE --poses FILE --map-out FILE``: the sim, the skin bridge, the map
server and the explorer, headless, on any URDF whose skin units are ``su_<id>`` links;
explores each pose of the poses file (a YAML list of ``{joint name: position}``) and
writes the map. The sim runs in lockstep with the explorer (``--no-lockstep``: at its own
pace), so that a busy machine slows the exploration down but cannot change it. A bad
URDF or poses file: one clear error and exit code 2.

``record --out DIR [--topics T ...] [--seconds S] [--storage mcap|sqlite3]``,
``replay BAG [--topics T ...] [--rate R]`` and ``bag-info BAG``: rosbag2 bags of a
running session on the graph of ``ROS_DOMAIN_ID``, as ``ros2 bag record``, ``play`` and
``info`` do (which the PyPI install lacks). A missing or damaged bag: one clear error and
exit code 2.

``params``: every node's parameters with their defaults, the text of
``config/skin_reflex.yaml``.

``map compare --urdf FILE --map FILE [--json]``: every tile of a map against the
kinematics of the URDF (``skin_reflex.map_compare``).
"""

import argparse
import contextlib
import os
import shutil
import sys
import tempfile
import time

import numpy as np
import yaml

# each command imports what it needs when it runs: a bag command or map compare starts
# without rclpy's nodes, the simulator or matplotlib (which .venv-noble does not have)

PROGRESS = '/pose_explorer/progress'


def isolated_domain():
    """Return a ROS domain id and a UDP port for a graph of our own on this machine."""
    domain = 100 + os.getpid() % 90
    return domain, 45000 + domain


@contextlib.contextmanager
def running_system(out_dir, **system):
    """Run the system in an isolated domain for a with-block; yield (bringup, client)."""
    from skin_reflex.bringup import Bringup, start_system
    from skin_reflex.ros.client import GraphClient
    from std_msgs.msg import String
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    domain, port = isolated_domain()
    bringup = start_system(Bringup(domain, os.path.join(out_dir, 'logs')), port, **system)
    client = GraphClient('skin_reflex_cli', env_domain_id=domain)
    try:
        client.subscribe(String, PROGRESS,
                         on_message=lambda m: print(f'  {m.data}', flush=True))
        yield bringup, client
    finally:
        client.close()
        bringup.stop()


def explore_poses(client, timeout_s):
    """Call ~/explore_key_poses; return its answer."""
    from std_srvs.srv import Trigger
    client.wait(lambda: client.node.count_publishers(PROGRESS) > 0, 60.0, 'the explorer')
    return client.call(Trigger, '/pose_explorer/explore_key_poses', timeout_s=timeout_s)


# --- explore ---------------------------------------------------------------------------------

def explore(args):
    from skin_reflex.nodes.pose_explorer import check_excitation, load_poses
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


# --- demo ----------------------------------------------------------------------------------

def play_demo(bringup, client, scenarios):
    """Explore the key poses, play the touch scenarios under each reaction; return them."""
    from skin_reflex.core.compare import REACTIONS
    from skin_reflex.trials import TouchTrials
    from std_srvs.srv import Trigger
    results = []
    trials = TouchTrials(client, list(range(1, 16)))
    trials.wait_ready()
    print('exploring the key poses', flush=True)
    answer = explore_poses(client, timeout_s=600.0)
    if not answer.success:
        raise RuntimeError(answer.message)
    print(f'  {answer.message}', flush=True)
    # the paper's reaction, then the one along the normal on the tiles' Jacobians
    for reaction_name in REACTIONS:
        if not client.set_parameters('reflex_mixer', reaction=reaction_name)[0].successful:
            raise RuntimeError(f'reaction {reaction_name} not set')
        print(f'touches, reaction {reaction_name}', flush=True)
        for scenario in scenarios:
            back = client.call(Trigger, '/pose_explorer/return_to_pose', timeout_s=120.0)
            if not back.success:
                raise RuntimeError(back.message)
            psi = [float(scenario.get('psi', {}).get(u, 0.4)) for u in range(1, 16)]
            result = client.set_parameters('reflex_mixer', **{'psi.proximity': psi})[0]
            if not result.successful:
                raise RuntimeError(f'psi.proximity not set: {result.reason}')
            moved = trials.touch(scenario['touch'], duration_s=0.15)[scenario['measure']]
            results.append({'name': scenario['name'], 'reaction': reaction_name,
                            'touched': scenario['touch'], 'measured': scenario['measure'],
                            'displacement_mm': 1000.0 * moved,
                            'direction': 'away' if moved < 0 else 'toward'})
            print(f'  {scenario["name"]}: unit {scenario["measure"]} moved '
                  f'{1000.0 * moved:+.1f} mm along its normal', flush=True)
    client.set_parameters('reflex_mixer', **{'psi.proximity': [0.4]},
                          reaction=REACTIONS[0])
    bringup.check_alive()
    return results


def demo(args):
    from skin_reflex import report
    from skin_reflex.map_compare import compare_map, table
    from skin_reflex.sim.robot import default_urdf
    from skin_reflex.core.smmap import MapError, SensoryMotorMap
    from skin_reflex.core.yaml_file import read_yaml_file
    from skin_reflex.paths import share_path
    started = time.monotonic()
    out = os.path.abspath(args.out)
    shutil.rmtree(out, ignore_errors=True)
    os.makedirs(out)
    map_file, traces = os.path.join(out, 'map.yaml'), os.path.join(out, 'traces')
    scenarios = read_yaml_file(share_path('config', 'demo_touches.yaml'), 'demo touches')
    print('starting kuka_sim, skin_bridge, map_server, reflex_mixer, pose_explorer', flush=True)
    try:
        with running_system(out, map_file=map_file, trace_dir=traces, key_poses_file=share_path(
                'config', 'key_poses.yaml')) as (bringup, client):
            results = play_demo(bringup, client, scenarios)
    except (RuntimeError, TimeoutError) as err:
        print(f'demo failed: {err} (logs in {out}/logs)', file=sys.stderr)
        return 1
    try:
        smmap = SensoryMotorMap.load(map_file)
    except MapError as err:
        print(f'demo failed: {err}', file=sys.stderr)
        return 1
    pictures = report.tile_pictures(smmap, out) + report.exploration_traces(traces, out)
    report.touch_table(results, out)
    # both methods against the sim's URDF, from the one exploration: the stored weights
    # (eq. 6) and those of the stored Jacobians (what weight_method regression stores)
    accuracy = (compare_map(default_urdf(), map_file)
                + compare_map(default_urdf(), map_file, from_jacobian=True))
    accuracy.sort(key=lambda r: r['index'])
    report.accuracy_table(accuracy, out)
    print(table(accuracy), flush=True)
    moved = {(r['reaction'], r['name']): r['displacement_mm'] for r in results}
    alone, together, cancel, follow = (moved['lateral_eq8', s['name']] for s in scenarios)
    summary = {
        'tiles': [{'pose': t.pose_by_name(), 'exploration_s': round(t.duration_s, 1)}
                  for t in smmap.tiles],
        'touches': results,
        'accuracy': [{key: r[key] for key in ('index', 'method', 'mean_abs_err',
                                              'sign_agreement', 'spurious', 'jacobian_error',
                                              'normal_fraction')} for r in accuracy],
        'checks': {
            'unit 11 alone evades': alone < 0,
            'units 11-14 together move unit 11 farther than 11 alone': together < alone,
            'units 10 and 11 together move unit 11 much less than 11 alone':
                abs(cancel) < 0.5 * abs(alone),
            'unit 4 inverted follows the hand': follow > 0,
            'normal_dls: unit 11 alone evades': moved['normal_dls', scenarios[0]['name']] < 0,
        },
        'pictures': [os.path.basename(p) for p in pictures],
        'wall_time_s': round(time.monotonic() - started, 1),
    }
    report.write_summary(summary, out)
    print(yaml.safe_dump({'checks': summary['checks'], 'wall_time_s': summary['wall_time_s']},
                         sort_keys=False).rstrip())
    print(f'report in {out}: map.yaml, {len(pictures)} pictures, touch_table.md, accuracy.md, '
          'summary.json')
    return 0 if all(summary['checks'].values()) else 1


def on_graph(name, action):
    """Run action(client) with a client of the ROS_DOMAIN_ID graph; a BagError: exit 2."""
    from skin_reflex.bag import BagError
    from skin_reflex.ros.client import GraphClient
    client = GraphClient(name)
    try:
        return action(client)
    except BagError as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    finally:
        client.close()


def record(args):
    from skin_reflex.ros import bag_session

    def action(client):
        counts = bag_session.record(client, args.out, args.topics or bag_session.SESSION_TOPICS,
                                    args.seconds, args.storage, progress=print)
        for topic, n in sorted(counts.items()):
            print(f'  {topic}: {n} messages')
        print(f'bag written: {args.out}')
        return 0
    return on_graph('skin_reflex_recorder_cli', action)


def replay(args):
    from skin_reflex.ros import bag_session

    def action(client):
        count = bag_session.replay(client, args.bag, args.topics, args.rate, progress=print,
                                   wait_for_subscribers=args.wait_for_subscribers,
                                   discovery_s=args.discovery_timeout, delay_s=args.delay)
        print(f'played {count} messages')
        return 0
    return on_graph('skin_reflex_player_cli', action)


def bag_info(args):
    from skin_reflex.bag import BagError, BagReader
    try:
        with BagReader(args.bag) as bag:
            topics = bag.topics()
            print(f'{args.bag}: {sum(n for _, n in topics.values())} messages, '
                  f'{bag.duration_s():.3f} s')
            for topic, (msgtype, n) in sorted(topics.items()):
                print(f'  {topic}  {msgtype}  {n}')
            bag.check()
    except BagError as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    print('every message read back: the storage matches metadata.yaml')
    return 0


def map_command(args):
    if args.map_command == 'rename-joints':
        return rename_joints(args)
    if args.map_command == 'rebuild':
        from skin_reflex import map_rebuild
        return map_rebuild.main(args)
    from skin_reflex.core.smmap import MapError
    from skin_reflex.map_compare import as_json, compare_map, CompareError, table
    from skin_reflex.sim.robot import SimError
    try:
        results = compare_map(args.urdf, args.map)
    except (MapError, SimError, CompareError, OSError) as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    print(as_json(results) if args.json else table(results))
    return 0


def rename_joints(args):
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


def params(args):
    from skin_reflex.parameter_file import parameter_file_text
    sys.stdout.write(parameter_file_text())
    return 0


def main(argv=None):
    parser = argparse.ArgumentParser(prog='python -m skin_reflex',
                                     description=__doc__.strip().split('\n')[0])
    commands = parser.add_subparsers(dest='command', required=True)
    d = commands.add_parser('demo', help='the whole system on the simulated arm, with a report')
    d.add_argument('--out', default='demo_report')
    e = commands.add_parser('explore', help='explore poses of any su_<id> URDF, write a map')
    e.add_argument('--urdf', required=True)
    e.add_argument('--poses', required=True)
    e.add_argument('--map-out', required=True)
    e.add_argument('--weight-method', choices=['paper_eq6', 'regression'],
                   default='paper_eq6', help="paper_eq6 (the paper's eq. 6) or regression "
                   "(least squares on the joint motion; the tiles hold each unit's Jacobian)")
    e.add_argument('--excitation', choices=['sequential', 'simultaneous'],
                   default='sequential', help="sequential (each joint in turn, the paper's) or "
                   'simultaneous (every joint at once, 2 s a pose; needs --weight-method '
                   'regression)')
    e.add_argument('--no-lockstep', dest='lockstep', action='store_false',
                   help='let the sim run at its own pace (default: it steps only once the '
                   'explorer has answered each joint state, whatever the load)')
    r = commands.add_parser('record', help='record topics of the running graph into a bag')
    r.add_argument('--out', required=True, help='bag directory to create')
    r.add_argument('--topics', nargs='+', help='default: the session topics')
    r.add_argument('--seconds', type=float, default=10.0)
    r.add_argument('--storage', choices=['mcap', 'sqlite3'], default='mcap')
    p = commands.add_parser('replay', help="publish a bag's messages again")
    p.add_argument('bag')
    p.add_argument('--topics', nargs='+', help='default: every topic of the bag')
    p.add_argument('--rate', type=float, default=1.0)
    p.add_argument('--wait-for-subscribers', type=int, default=0, metavar='N',
                   help='before playing, wait until every played topic has N matched '
                   'subscribers (always: until every subscriber the graph shows is matched)')
    p.add_argument('--discovery-timeout', type=float, default=10.0, metavar='S',
                   help='wait for the subscribers at most this long, then play (default 10)')
    p.add_argument('--delay', type=float, default=0.0, metavar='S',
                   help='then wait this long more before the first message')
    i = commands.add_parser('bag-info', help="a bag's topics, and a check that all read back")
    i.add_argument('bag')
    commands.add_parser('params', help="every node's parameters with their defaults, as "
                        'config/skin_reflex.yaml holds them')
    m = commands.add_parser('map', help='work on a map file').add_subparsers(
        dest='map_command', required=True)
    c = m.add_parser('compare', help="a map against the kinematics of the robot's URDF")
    c.add_argument('--urdf', required=True)
    c.add_argument('--map', required=True)
    c.add_argument('--json', action='store_true', help='{"tiles": [...]}, one per tile')
    b = m.add_parser('rebuild', help='compute the tiles of the explorations a bag holds '
                     'again, offline (with the method used online, or another)')
    b.add_argument('bag')
    b.add_argument('--out', required=True, help='the new map file (never written over)')
    b.add_argument('--weight-method', choices=['paper_eq6', 'regression'],
                   default='paper_eq6')
    n = m.add_parser('rename-joints', help="rename a map's joints, e.g. those of the sim to "
                     "those of a real arm's driver (the file is replaced atomically)")
    n.add_argument('--map', required=True)
    n.add_argument('--out', help='write the renamed map here (default: replace --map)')
    n.add_argument('renames', nargs='+', metavar='OLD=NEW',
                   help="a map joint's name and its new name, as joint_name_map entries")
    args = parser.parse_args(argv)
    np.set_printoptions(precision=3, suppress=True)
    return {'demo': demo, 'explore': explore, 'record': record, 'replay': replay,
            'bag-info': bag_info, 'params': params, 'map': map_command}[args.command](args)


if __name__ == '__main__':
    raise SystemExit(main())
