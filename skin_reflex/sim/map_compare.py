"""
A map against the kinematics of the robot it was learned on: ``map compare``.

``python -m skin_reflex map compare --urdf FILE --map FILE [--json]``.

For every tile, the URDF's truth at the tile's pose (each unit's Jacobian in its own
frame, ``skin_reflex.sim.kinematics``) and how far the tile is from it
(``skin_reflex.core.compare``): a table, or with ``--json`` ``{"tiles": [...]}``, one
object per tile in map order.
"""

import json

import numpy as np
from skin_reflex.core.compare import compare_tile, ideal_lateral
from skin_reflex.core.names import METHOD_REGRESSION, REACTIONS
from skin_reflex.core.smmap import SensoryMotorMap


class CompareError(ValueError):
    """The map and the URDF do not fit together; the message says how."""


def compare_map(urdf_path, map_path, psi=0.4, max_velocity_rad_s=0.5, from_jacobian=False):
    """
    Return the figures of every tile of a map file against a URDF's kinematics.

    ``from_jacobian``: measure instead the lateral weights that each tile's stored
    Jacobian gives (what the regression method stores; ``method`` says ``regression``),
    so that one exploration shows both methods; tiles without a Jacobian are left out.
    """
    smmap = SensoryMotorMap.load(map_path)
    from skin_reflex.sim.kinematics import Kinematics   # pybullet: only for this command
    kinematics = Kinematics(urdf_path)
    try:
        unknown_joints = sorted(set(smmap.dof_names) - set(kinematics.joint_names))
        unknown_units = sorted(set(smmap.su_ids) - set(kinematics.su_ids))
        if unknown_joints:
            raise CompareError(f'the map joints {unknown_joints} are not movable joints of '
                               f'{urdf_path} ({kinematics.joint_names})')
        if unknown_units:
            raise CompareError(f'the map units {unknown_units} are no su_<id> links of '
                               f'{urdf_path} (it has {kinematics.su_ids})')
        unseen = unobserved_units(urdf_path)
        results = []
        for index, tile in enumerate(smmap.tiles):
            truth = kinematics.tile_truth(tile.pose_by_name(), smmap.su_ids, smmap.dof_names)
            stored = getattr(tile, 'jacobian', None)
            lateral, method = tile.lateral, tile.method
            if from_jacobian:
                if stored is None:
                    continue
                lateral = np.array([ideal_lateral(c) for c in stored])
                method = METHOD_REGRESSION
            figures = compare_tile(lateral, truth, stored, psi, max_velocity_rad_s)
            results.append({'index': index, 'pose': tile.pose.tolist(),
                            'method': method, 'su_ids': list(smmap.su_ids),
                            'dof_names': list(smmap.dof_names), **figures,
                            'unobservable': unseen})
        return results
    finally:
        kinematics.close()


def unobserved_units(urdf_path):
    """
    Return {unit id: [what its mount leaves unseen]} of a calibrated skin URDF.

    ``map calibrate`` marks each unit whose mount the data could not fix whole: its place
    in the world is one guess of many (its Jacobians in its own frame are right).
    """
    from skin_reflex.wire.skin_urdf import parse, unobservable_of
    from skin_reflex.wire.untrusted import read_text
    return {str(u): v for u, v in unobservable_of(
        parse(read_text(urdf_path, 'the URDF'), urdf_path)).items()}


def table(results):
    """Return the figures as a text table, one line per tile."""
    def number(value, fmt):
        return '-' if value is None else format(value, fmt)

    def along(fractions):
        moving = [f for f in fractions if f is not None]
        return (f'{np.mean(moving):.2f} ({sum(f > 0.9 for f in moving)}/{len(moving)})'
                if moving else '-')

    lines = ['tile  method      mean|w-w*|  sign ok  spurious  jacobian err  '
             + '  '.join(f'normal fraction {name}' for name in REACTIONS)]
    for r in results:
        lines.append(
            f'{r["index"]:4d}  {r["method"]:<10}  {number(r["mean_abs_err"], ".4f"):>10}  '
            f'{number(r["sign_agreement"], ".1%"):>7}  {number(r["spurious"], ".4f"):>8}  '
            f'{number(r["jacobian_error"], ".1%"):>12}  '
            + '  '.join(f'{along(r["normal_fraction"][name]):>{len(name) + 16}}'
                        for name in REACTIONS))
    lines.append('normal fraction: mean over the units the arm moves (units above 0.9 / '
                 'units), each touched alone with rho = 1')
    unseen = results[0]['unobservable'] if results else {}
    for unit, what in unseen.items():
        lines.append(f'su_{unit}: its mount leaves {", ".join(what)} unseen: its place in '
                     'the world is one guess of many (its Jacobians, in its own frame, hold)')
    return '\n'.join(lines)


def as_json(results):
    """Return the figures as the JSON document ``--json`` prints."""
    return json.dumps({'tiles': results}, indent=1)
