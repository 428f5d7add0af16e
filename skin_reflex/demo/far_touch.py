"""
The demo's touch far from every explored tile: explored tiles against the calibrated skin.

After the key poses are explored, ``~/calibrate`` puts the skin onto the robot's model
(written beside the map file). The system is started again with the arm at
``FAR_POSE``, at least 1 rad from every tile, and unit 11 is touched twice: with
``tile_source`` ``explored`` the nearest tile is too far for the mixer, which moves
nothing; with ``auto`` the map server gives the skin model's tile there, and the unit
evades along its normal; then a warm hand rests on it for ``LONG_TOUCH_S`` and goes,
and once every unit reads its normal again the arm must rest. The report gains the
calibration's table (per unit: the link, the position and normal errors against the
sim's URDF) and a picture of the arm at the far pose with each unit where it is and
where the calibration puts it.
"""

import os

import numpy as np

# the arm bent the other way from the key poses (2.9 rad from the nearer), every unit
# at least 0.25 m above the floor, unit 11 free to evade along its normal
FAR_POSE = [0.0, -0.2, 0.4, 1.2, 0.1, -1.2, -0.5]
FAR_UNIT = 11
MIN_DISTANCE_RAD = 1.0
STILL_MM = 0.2       # a unit that moved less than this along its normal did not move
LONG_TOUCH_S = 10.0  # a hand resting this long warms the unit
REST_WATCH_S = 3.0   # how long the arm is watched at rest


def far_touches(map_file, out, running_system):
    """Touch FAR_UNIT at FAR_POSE under each tile source; return the results."""
    from skin_reflex.core.smmap import SensoryMotorMap
    from skin_reflex.demo.trials import AT_REST_S, TouchTrials
    from skin_reflex.ros import messages
    from skin_reflex.wire.tile_message import parse_tile_info
    from std_msgs.msg import String
    smmap = SensoryMotorMap.load(map_file)
    distance = min(float(np.linalg.norm(t.pose - FAR_POSE)) for t in smmap.tiles)
    if distance < MIN_DISTANCE_RAD:
        raise RuntimeError(f'the far pose is only {distance:.2f} rad from a tile')
    results = {'pose': FAR_POSE, 'unit': FAR_UNIT, 'distance_rad': round(distance, 3)}
    print(f'touching unit {FAR_UNIT} at a pose {distance:.2f} rad from every tile',
          flush=True)
    system = running_system(out, map_file=map_file, initial_positions=FAR_POSE)
    with system as (bringup, client):
        trials = TouchTrials(client, list(range(1, 16)))
        trials.wait_ready()
        client.subscribe(String, messages.ACTIVE_TILE_INFO, messages.LATCHED)
        if not client.set_parameters('reflex_mixer', reaction='normal_dls')[0].successful:
            raise RuntimeError('reaction normal_dls not set')
        for source in ('explored', 'auto'):
            if not client.set_parameters('map_server', tile_source=source)[0].successful:
                raise RuntimeError(f'tile_source {source} not set')
            wanted = 'explored' if source == 'explored' else 'skin_model'
            client.wait(lambda: messages.ACTIVE_TILE_INFO in client.latest and parse_tile_info(
                client.latest[messages.ACTIVE_TILE_INFO].data).get('source') == wanted,
                30.0, f'a tile from {wanted}')
            moved = 1000.0 * trials.touch([FAR_UNIT], duration_s=0.15)[FAR_UNIT]
            fraction = trials.normal_fraction(FAR_UNIT) if abs(moved) >= STILL_MM else 0.0
            results[source] = {'displacement_mm': round(moved, 2),
                               'normal_fraction': round(fraction, 3)}
            said = 'no motion' if abs(moved) < STILL_MM else (
                f'moved {moved:+.1f} mm along its normal, {fraction:.2f} of its motion '
                'straight away')
            print(f'  tile_source {source}: {said}', flush=True)
        # a hand that rests on the unit (warming it), then goes: the arm must rest after
        print(f'a warm hand resting {LONG_TOUCH_S:g} s on unit {FAR_UNIT}, then none',
              flush=True)
        rest = trials.at_rest_after([{'units': [FAR_UNIT], 'at_s': 0.0, 'distance_mm': 1.0,
                                      'duration_s': LONG_TOUCH_S}], REST_WATCH_S)
        results['at_rest'] = {'touch_s': LONG_TOUCH_S, **rest}
        print(f'  every unit read its normal {rest["rest_s"]:.1f} s after the hand left; '
              f'{AT_REST_S:g} s later, for {REST_WATCH_S:g} s: {rest["nonzero_commands"]} '
              f'moving commands of {rest["commands"]}, the units moved at most '
              f'{rest["moved_mm"]:.3f} mm', flush=True)
        bringup.check_alive()
    return results


def calibration_report(map_file, urdf, out):
    """Write calibration.md and the far pose's picture; return (rows, picture path)."""
    from skin_reflex.core.calibration import Mount, mount_errors
    from skin_reflex.core.robot_model import RobotModel, rpy_of
    from skin_reflex.sim.picture import calibration_picture
    from skin_reflex.wire.skin_urdf import beside_map
    with open(urdf, encoding='utf-8') as f:
        truth = RobotModel(f.read())
    with open(beside_map(map_file), encoding='utf-8') as f:
        estimate = RobotModel(f.read())
    mounts = [Mount(u, 'fitted', estimate.link_of(body), body, list(t),
                    list(rpy_of(rotation)))
              for u, (body, t, rotation) in sorted(estimate.unit_mounts().items())]
    rows = mount_errors(truth, mounts)
    lines = ['| unit | link (true link) | position error, mm | normal error, deg |',
             '|---|---|---|---|']
    for r in rows:
        right = '' if r['link_right'] else ' **wrong**'
        lines.append(f"| {r['su_id']} | {r['link']} ({r['true_link']}){right} | "
                     f"{_figure(r['position_mm'], 1)} | {_figure(r['normal_deg'], 2)} |")
    lines.append('')
    lines.append('On the first link a turn about its vertical axis and a shift along it '
                 'change no reading: the calibration names them unobservable, and its '
                 'position and normal there are one of many that fit.')
    with open(os.path.join(out, 'calibration.md'), 'w', encoding='utf-8') as f:
        f.write('\n'.join(lines) + '\n')
    names = truth.joint_names
    truth.set_pose(dict(zip(names, FAR_POSE)))
    estimate.set_pose(dict(zip(names, FAR_POSE)))
    picture = calibration_picture(
        urdf, FAR_POSE, truth.unit_frames_in_world(), estimate.unit_frames_in_world(),
        os.path.join(out, 'calibration_far_pose.png'),
        'the far pose: each unit where it is (green) and where the calibration puts it (red)')
    return rows, picture


def _figure(value, digits):
    return '-' if value is None else f'{value:.{digits}f}'
