"""
A robot's joint limits from its own files: the URDF's ``<limit>`` and a ``joint_limits.yaml``.

The URDF gives each joint's position bounds (``lower``, ``upper``; a continuous joint
has none) and its velocity limit. The acceleration and jerk limits come from a
``joint_limits.yaml`` in the format ros2_control and MoveIt read::

    joint_limits:
      lbr_iiwa_joint_1:
        has_acceleration_limits: true
        max_acceleration: 10.0
        has_jerk_limits: false
        max_jerk: 0.0

(or the same under ``<node>: ros__parameters:``, as a ROS parameter file has it). Its
``has_velocity_limits`` / ``max_velocity`` and ``has_position_limits`` /
``min_position`` / ``max_position`` narrow the URDF's where given; a joint it names
that the robot does not have is an error, never ignored. ``joint_limits`` puts the
pieces together, in command order, as one ``JointLimits``: ``inf`` where a joint has no
such limit.
"""

from dataclasses import dataclass
import math

import numpy as np
from skin_reflex.wire.skin_urdf import parse, SkinUrdfError
from skin_reflex.wire.yaml_text import load_yaml_text

LIMIT_KEYS = {'has_position_limits', 'min_position', 'max_position', 'has_velocity_limits',
              'max_velocity', 'has_acceleration_limits', 'max_acceleration',
              'has_deceleration_limits', 'max_deceleration', 'has_jerk_limits', 'max_jerk',
              'has_effort_limits', 'max_effort', 'angle_wraparound', 'has_soft_limits',
              'k_position', 'k_velocity', 'soft_lower_limit', 'soft_upper_limit'}


class JointLimitsError(ValueError):
    """Limits that cannot be read or do not fit the robot; the message says why."""


@dataclass(frozen=True)
class JointLimits:
    """Per joint in command order: position bounds (rad), velocity, acceleration, jerk."""

    names: tuple
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    def describe(self):
        """Return the limits as one line per joint, for a log."""
        return '; '.join(
            f'{n}: {lo:.3g}..{hi:.3g} rad, {v:.3g} rad/s, {a:.3g} rad/s^2'
            + ('' if math.isinf(j) else f', {j:.3g} rad/s^3')
            for n, lo, hi, v, a, j in zip(self.names, self.lower, self.upper, self.velocity,
                                          self.acceleration, self.jerk))


def urdf_limits(text, source='the URDF'):
    """Return {joint: (lower, upper, velocity)} of a URDF's moving joints (inf: none)."""
    try:
        root = parse(text, source)
    except SkinUrdfError as err:
        raise JointLimitsError(str(err)) from None
    limits = {}
    for joint in root.findall('joint'):
        kind, name = joint.get('type'), joint.get('name')
        if kind in (None, 'fixed', 'floating', 'planar'):
            continue
        limit = joint.find('limit')
        attrib = {} if limit is None else limit.attrib
        velocity = float(attrib.get('velocity', math.inf)) or math.inf
        if kind == 'continuous':
            lower, upper = -math.inf, math.inf
        else:
            if 'lower' not in attrib or 'upper' not in attrib:
                raise JointLimitsError(f'{source}: joint {name!r} ({kind}) has no <limit '
                                       'lower upper>: its bounds are unknown')
            lower, upper = float(attrib['lower']), float(attrib['upper'])
            if lower > upper:
                raise JointLimitsError(f'{source}: joint {name!r} has lower {lower:g} above '
                                       f'upper {upper:g}')
        limits[name] = (lower, upper, velocity)
    return limits


def read_limits_yaml(text, source='the joint limits file'):
    """Return {joint: {key: value}} of a joint_limits.yaml text, checked."""
    document = load_yaml_text(text, source, JointLimitsError)
    if isinstance(document, dict) and 'joint_limits' not in document and len(document) == 1:
        # a ROS parameter file: <node>: {ros__parameters: {joint_limits: ...}}
        only = next(iter(document.values()))
        if isinstance(only, dict) and isinstance(only.get('ros__parameters'), dict):
            document = only['ros__parameters']
    if not isinstance(document, dict) or not isinstance(document.get('joint_limits'), dict):
        raise JointLimitsError(f'{source} has no joint_limits: mapping (the format of '
                               "ros2_control's and MoveIt's joint_limits.yaml)")
    entries = {}
    for joint, entry in document['joint_limits'].items():
        if not isinstance(entry, dict):
            raise JointLimitsError(f'{source}: joint_limits.{joint} is not a mapping')
        unknown = sorted(set(map(str, entry)) - LIMIT_KEYS)
        if unknown:
            raise JointLimitsError(f'{source}: joint_limits.{joint} has unknown keys '
                                   f'{unknown}')
        for key, value in entry.items():
            if key.startswith('has_') or key == 'angle_wraparound':
                if not isinstance(value, bool):
                    raise JointLimitsError(f'{source}: joint_limits.{joint}.{key} must be '
                                           f'true or false, not {value!r}')
            elif isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise JointLimitsError(f'{source}: joint_limits.{joint}.{key} must be a '
                                       f'finite number, not {value!r}')
        for key in ('max_velocity', 'max_acceleration', 'max_deceleration', 'max_jerk'):
            has = 'has_' + key[4:] + '_limits'
            if entry.get(has) and not entry.get(key, 0) > 0:
                raise JointLimitsError(f'{source}: joint_limits.{joint}.{has} is true but '
                                       f'{key} is {entry.get(key)!r}, not above zero')
        entries[str(joint)] = entry
    return entries


def joint_limits(joints, urdf, entries, acceleration, max_velocity,
                 urdf_source='robot_urdf', file_source='joint_limits_file'):
    """
    Return the JointLimits of joints (command order), or raise JointLimitsError.

    ``urdf``: ``urdf_limits``' result; ``entries``: ``read_limits_yaml``'s, or None (no
    file: ``acceleration``, one value or one per joint, for every joint, and no jerk
    limits); ``max_velocity``: the velocity cap of the node, below the URDF's.
    """
    missing = [j for j in joints if j not in urdf]
    if missing:
        raise JointLimitsError(f'joints {missing} are not moving joints of {urdf_source} '
                               f"({sorted(urdf)}): give the robot's URDF")
    if entries is not None:
        unknown = sorted(set(entries) - set(urdf))
        if unknown:
            raise JointLimitsError(f'{file_source} names joints {unknown} that {urdf_source} '
                                   f'does not have ({sorted(urdf)})')
        absent = [j for j in joints if not entries.get(j, {}).get('has_acceleration_limits')]
        if absent:
            raise JointLimitsError(f'{file_source} gives no acceleration limit for {absent}: '
                                   'every commanded joint needs has_acceleration_limits: '
                                   'true and max_acceleration')
    acceleration = np.broadcast_to(np.asarray(acceleration, dtype=float), (len(joints),)) \
        if np.size(acceleration) in (1, len(joints)) else None
    if acceleration is None or not np.all(acceleration > 0):
        raise JointLimitsError(f'acceleration_limits_rad_s2 needs 1 or {len(joints)} values '
                               'above zero')
    rows = []
    for k, joint in enumerate(joints):
        lower, upper, velocity = urdf[joint]
        entry = (entries or {}).get(joint, {})
        if entry.get('has_position_limits'):
            lower = max(lower, entry.get('min_position', -math.inf))
            upper = min(upper, entry.get('max_position', math.inf))
        if entry.get('has_velocity_limits'):
            velocity = min(velocity, entry['max_velocity'])
        velocity = min(velocity, max_velocity)
        accel = entry['max_acceleration'] if entries is not None else float(acceleration[k])
        if entry.get('has_deceleration_limits'):
            accel = min(accel, entry['max_deceleration'])     # one bound serves both ways
        jerk = entry['max_jerk'] if entry.get('has_jerk_limits') else math.inf
        rows.append((lower, upper, velocity, accel, jerk))
    columns = np.array(rows, dtype=float).reshape(len(joints), 5).T
    return JointLimits(tuple(joints), *columns)


def limits_yaml(limits, comment=''):
    """Return a joint_limits.yaml text of JointLimits (velocity, acceleration, jerk)."""
    lines = [f'# {line}' for line in comment.splitlines()] + ['joint_limits:']
    for k, name in enumerate(limits.names):
        jerk = limits.jerk[k]
        lines += [f'  {name}:',
                  '    has_velocity_limits: true',
                  f'    max_velocity: {limits.velocity[k]:.6g}',
                  '    has_acceleration_limits: true',
                  f'    max_acceleration: {limits.acceleration[k]:.6g}',
                  f'    has_jerk_limits: {"false" if math.isinf(jerk) else "true"}',
                  f'    max_jerk: {0.0 if math.isinf(jerk) else jerk:.6g}']
    return '\n'.join(lines) + '\n'
