"""
The demo: the whole system on the simulated arm, and its report (``make demo``).

Every node as a process, in a ROS domain of its own; the key poses of
``config/key_poses.yaml`` explored, the touches of ``config/demo_touches.yaml`` played
from the last explored pose, under eq. 8 and under ``normal_dls``, measured in the sim;
the skin calibrated onto the robot (``~/calibrate``), a unit touched at a pose far
from every tile and a warm hand left on it for 10 s, after which the arm must rest
(``demo.far_touch``); on a strict sim, a touch near a joint's bound and a task beside a
touch (``demo.real_arm``, a plot each); the report written: the map, the tile tables (like
the paper's Fig. 8), the exploration traces (Figs. 3 and 4), the touch table, the map
against the URDF, the calibration's table and picture, summary.json and the nodes' logs.
"""

import os
import shutil
import sys
import time

import yaml


def play_demo(bringup, client, scenarios):
    """Explore the key poses, play the touch scenarios under each reaction; return them."""
    from skin_reflex.bringup.system import explore_poses
    from skin_reflex.core.names import REACTIONS
    from skin_reflex.demo.trials import TouchTrials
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
            moved, fastest = trials.touch_commanded(scenario['touch'], duration_s=0.15)
            moved = moved[scenario['measure']]
            results.append({'name': scenario['name'], 'reaction': reaction_name,
                            'touched': scenario['touch'], 'measured': scenario['measure'],
                            'displacement_mm': 1000.0 * moved,
                            'direction': 'away' if moved < 0 else 'toward',
                            'fastest_command_rad_s': fastest})
            print(f'  {scenario["name"]}: unit {scenario["measure"]} moved '
                  f'{1000.0 * moved:+.1f} mm along its normal', flush=True)
    client.set_parameters('reflex_mixer', **{'psi.proximity': [0.4]},
                          reaction=REACTIONS[0])
    print('calibrating the skin onto the robot from the tiles', flush=True)
    answer = client.call(Trigger, '/map_server/calibrate', timeout_s=120.0)
    if not answer.success:
        raise RuntimeError(answer.message)
    print(f'  {answer.message.splitlines()[0]}', flush=True)
    bringup.check_alive()
    return results


def run(out):
    """Run the demo, its report in the folder out; return the exit code."""
    from skin_reflex.bringup.system import running_system
    from skin_reflex.core.smmap import MapError, SensoryMotorMap
    from skin_reflex.demo import real_arm, report
    from skin_reflex.demo.far_touch import calibration_report, far_touches, STILL_MM
    from skin_reflex.demo.trials import STILL_AT_REST_MM, STRONGER
    from skin_reflex.ros.paths import default_urdf, share_path
    from skin_reflex.sim.map_compare import compare_map, table
    from skin_reflex.wire.yaml_text import read_yaml_file
    started = time.monotonic()
    out = os.path.abspath(out)
    shutil.rmtree(out, ignore_errors=True)
    os.makedirs(out)
    map_file, traces = os.path.join(out, 'map.yaml'), os.path.join(out, 'traces')
    scenarios = read_yaml_file(share_path('config', 'demo_touches.yaml'), 'demo touches')
    print('starting kuka_sim, skin_bridge, map_server, reflex_mixer, pose_explorer', flush=True)
    try:
        with running_system(out, map_file=map_file, trace_dir=traces, key_poses_file=share_path(
                'config', 'key_poses.yaml')) as (bringup, client):
            results = play_demo(bringup, client, scenarios)
        far = far_touches(map_file, os.path.join(out, 'far_pose'), running_system)
        arm = real_arm.real_arm_scenes(map_file, os.path.join(out, 'real_arm'),
                                       running_system)
    except (RuntimeError, TimeoutError) as err:
        print(f'demo failed: {err} (logs in {out}/logs)', file=sys.stderr)
        return 1
    try:
        smmap = SensoryMotorMap.load(map_file)
    except MapError as err:
        print(f'demo failed: {err}', file=sys.stderr)
        return 1
    pictures = report.tile_pictures(smmap, out) + report.exploration_traces(traces, out)
    mounts, picture = calibration_report(map_file, default_urdf(), out)
    pictures.append(picture)
    pictures += [os.path.join(out, 'real_arm', name) for name in
                 ('real_arm_near_bound.png', 'real_arm_task.png')]
    report.touch_table(results, out)
    # both methods against the sim's URDF, from the one exploration: the stored weights
    # (eq. 6) and those of the stored Jacobians (what weight_method regression stores)
    accuracy = (compare_map(default_urdf(), map_file)
                + compare_map(default_urdf(), map_file, from_jacobian=True))
    accuracy.sort(key=lambda r: r['index'])
    report.accuracy_table(accuracy, out)
    print(table(accuracy), flush=True)
    moved = {(r['reaction'], r['name']): r['displacement_mm'] for r in results}
    fastest = {(r['reaction'], r['name']): r['fastest_command_rad_s'] for r in results}
    alone, together, cancel, follow = (moved['lateral_eq8', s['name']] for s in scenarios)
    alone_speed, together_speed = (fastest['lateral_eq8', s['name']] for s in scenarios[:2])
    summary = {
        'tiles': [{'pose': t.pose_by_name(), 'exploration_s': round(t.duration_s, 1)}
                  for t in smmap.tiles],
        'touches': results,
        'accuracy': [{key: r[key] for key in ('index', 'method', 'mean_abs_err',
                                              'sign_agreement', 'spurious', 'jacobian_error',
                                              'normal_fraction')} for r in accuracy],
        'checks': {
            'unit 11 alone evades': alone < 0,
            'units 11-14 together evade faster than 11 alone (the fastest command)':
                together < 0 and together_speed > STRONGER * alone_speed,
            'units 10 and 11 together move unit 11 much less than 11 alone':
                abs(cancel) < 0.5 * abs(alone),
            'unit 4 inverted follows the hand': follow > 0,
            'normal_dls: unit 11 alone evades': moved['normal_dls', scenarios[0]['name']] < 0,
            'far from every tile, tile_source explored: no motion':
                abs(far['explored']['displacement_mm']) < STILL_MM,
            'far from every tile, tile_source auto: unit 11 evades along its normal '
            '(fraction >= 0.9)': far['auto']['displacement_mm'] < 0
                and far['auto']['normal_fraction'] >= 0.9,
            'the calibration puts every unit on its link': all(m['link_right'] for m in mounts),
            f'after a warm hand of {far["at_rest"]["touch_s"]:g} s, once every unit reads its '
            'normal: no command moves the arm, no unit moves 1 mm':
                far['at_rest']['nonzero_commands'] == 0
                and far['at_rest']['moved_mm'] < STILL_AT_REST_MM,
        },
        'far_touch': far,
        'real_arm': arm,
        'calibration': mounts,
        'pictures': [os.path.basename(p) for p in pictures],
        'wall_time_s': round(time.monotonic() - started, 1),
    }
    summary['checks'].update(real_arm.checks(arm))
    report.write_summary(summary, out)
    print(yaml.safe_dump({'checks': summary['checks'], 'wall_time_s': summary['wall_time_s']},
                         sort_keys=False).rstrip())
    print(f'report in {out}: map.yaml, {len(pictures)} pictures, touch_table.md, accuracy.md, '
          'calibration.md, summary.json')
    return 0 if all(summary['checks'].values()) else 1
