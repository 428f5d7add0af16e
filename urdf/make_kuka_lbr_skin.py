#!/usr/bin/env python3
"""
Write kuka_lbr_skin.urdf: a KUKA LBR iiwa with 15 HEX-O-SKIN units, as in the paper's Fig. 7.

The kinematics and inertias are those of pybullet_data's kuka_iiwa/model.urdf; the shapes
are primitives so that the file stands alone. Every skin unit is a link ``su_<id>`` on a
fixed joint whose z axis is the surface normal (the proximity sensor looks along +z).
Units 11-14 sit side by side on the top face of the box-like frame of the last segment,
unit 10 on the opposite face, unit 4 on the 4th segment (three DoFs to the base).

Run it again after a change: ``python3 urdf/make_kuka_lbr_skin.py``.
"""

import math
import os

HALF_PI = math.pi / 2.0
RADIUS = 0.065
# joint: parent, child, origin xyz, origin rpy, lower, upper, velocity (LBR iiwa 7 R800)
JOINTS = [
    ('lbr_iiwa_link_0', 'lbr_iiwa_link_1', (0, 0, 0.1575), (0, 0, 0), 2.967, 1.71),
    ('lbr_iiwa_link_1', 'lbr_iiwa_link_2', (0, 0, 0.2025), (HALF_PI, 0, math.pi), 2.094, 1.71),
    ('lbr_iiwa_link_2', 'lbr_iiwa_link_3', (0, 0.2045, 0), (HALF_PI, 0, math.pi), 2.967, 1.75),
    ('lbr_iiwa_link_3', 'lbr_iiwa_link_4', (0, 0, 0.2155), (HALF_PI, 0, 0), 2.094, 2.27),
    ('lbr_iiwa_link_4', 'lbr_iiwa_link_5', (0, 0.1845, 0), (-HALF_PI, math.pi, 0), 2.967, 2.44),
    ('lbr_iiwa_link_5', 'lbr_iiwa_link_6', (0, 0, 0.2155), (HALF_PI, 0, 0), 2.094, 3.14),
    ('lbr_iiwa_link_6', 'lbr_iiwa_link_7', (0, 0.081, 0), (-HALF_PI, math.pi, 0), 3.054, 3.14),
]
# link: mass, inertial xyz, (ixx, iyy, izz), segment to the next joint (axis, length)
LINKS = {
    'lbr_iiwa_link_0': (0.0, (-0.1, 0, 0.07), (0.05, 0.06, 0.03), ('z', 0.1575)),
    'lbr_iiwa_link_1': (4.0, (0, -0.03, 0.12), (0.1, 0.09, 0.02), ('z', 0.2025)),
    'lbr_iiwa_link_2': (4.0, (0.0003, 0.059, 0.042), (0.05, 0.018, 0.044), ('y', 0.2045)),
    'lbr_iiwa_link_3': (3.0, (0, 0.03, 0.13), (0.08, 0.075, 0.01), ('z', 0.2155)),
    'lbr_iiwa_link_4': (2.7, (0, 0.067, 0.034), (0.03, 0.01, 0.029), ('y', 0.1845)),
    'lbr_iiwa_link_5': (1.7, (0.0001, 0.021, 0.076), (0.02, 0.018, 0.005), ('z', 0.2155)),
    'lbr_iiwa_link_6': (1.8, (0, 0.0006, 0.0004), (0.005, 0.0036, 0.0047), ('y', 0.081)),
    'lbr_iiwa_link_7': (0.3, (0, 0, 0.02), (0.001, 0.001, 0.001), ('z', 0.045)),
}
GRIPPER = {'size': (0.10, 0.10, 0.14), 'offset_z': 0.045 + 0.07, 'mass': 0.8}
# unit id: parent link, position along the segment (0..1), normal direction in the link frame
UNITS_ON_SEGMENTS = {
    1: ('lbr_iiwa_link_1', 0.55, 'x'),
    2: ('lbr_iiwa_link_1', 0.55, '-x'),
    3: ('lbr_iiwa_link_2', 0.6, '-z'),
    4: ('lbr_iiwa_link_3', 0.5, 'x'),
    5: ('lbr_iiwa_link_3', 0.5, '-y'),
    6: ('lbr_iiwa_link_4', 0.5, 'x'),
    7: ('lbr_iiwa_link_4', 0.6, 'z'),
    8: ('lbr_iiwa_link_5', 0.45, '-x'),
    9: ('lbr_iiwa_link_5', 0.5, 'y'),
    15: ('lbr_iiwa_link_6', 0.5, 'x'),
}
# rpy that turns a unit's z axis onto each outward normal
NORMAL_RPY = {
    'x': (0, HALF_PI, 0), '-x': (0, -HALF_PI, 0),
    'y': (-HALF_PI, 0, 0), '-y': (HALF_PI, 0, 0),
    'z': (0, 0, 0), '-z': (math.pi, 0, 0),
}
NORMAL_VEC = {'x': (1, 0, 0), '-x': (-1, 0, 0), 'y': (0, 1, 0), '-y': (0, -1, 0),
              'z': (0, 0, 1), '-z': (0, 0, -1)}
UNIT_THICKNESS = 0.004
UNIT_SIZE = 0.025


def fmt(values):
    return ' '.join(f'{v:.6g}' for v in values)


def inertial(mass, xyz, diag):
    return (f'    <inertial>\n      <origin xyz="{fmt(xyz)}" rpy="0 0 0"/>\n'
            f'      <mass value="{mass:g}"/>\n'
            f'      <inertia ixx="{diag[0]:g}" ixy="0" ixz="0" iyy="{diag[1]:g}" iyz="0" '
            f'izz="{diag[2]:g}"/>\n    </inertial>\n')


def shape(kind, xyz, rpy, geometry, color):
    body = f'      <origin xyz="{fmt(xyz)}" rpy="{fmt(rpy)}"/>\n      <geometry>{geometry}' \
           '</geometry>\n'
    visual = f'    <visual>\n{body}      <material name="{color}"/>\n    </visual>\n'
    return visual + (f'    <collision>\n{body}    </collision>\n' if kind == 'both' else '')


def segment_link(name):
    mass, com, diag, (axis, length) = LINKS[name]
    xyz = (0, 0, length / 2) if axis == 'z' else (0, length / 2, 0)
    rpy = (0, 0, 0) if axis == 'z' else (HALF_PI, 0, 0)
    geometry = f'<cylinder radius="{RADIUS}" length="{length:g}"/>'
    return (f'  <link name="{name}">\n' + inertial(mass, com, diag)
            + shape('both', xyz, rpy, geometry, 'orange' if mass else 'grey') + '  </link>\n')


def unit_link(unit_id, parent, xyz, rpy):
    name = f'su_{unit_id}'
    geometry = f'<box size="{UNIT_SIZE} {UNIT_SIZE} {UNIT_THICKNESS}"/>'
    # the accelerometer is the link origin on the unit's surface; its centre of mass lies
    # 2 mm behind it, so the sim must not take the link velocity for the sensor's
    return (f'  <link name="{name}">\n'
            + inertial(0.02, (0, 0, -UNIT_THICKNESS / 2), (1e-6, 1e-6, 1e-6))
            + shape('visual', (0, 0, -UNIT_THICKNESS / 2), (0, 0, 0), geometry, 'blue')
            + '  </link>\n'
            f'  <joint name="{name}_mount" type="fixed">\n'
            f'    <parent link="{parent}"/>\n    <child link="{name}"/>\n'
            f'    <origin xyz="{fmt(xyz)}" rpy="{fmt(rpy)}"/>\n  </joint>\n')


def main():
    out = ['<?xml version="1.0"?>\n',
           '<!-- Generated by make_kuka_lbr_skin.py: KUKA LBR iiwa with 15 skin units. -->\n',
           '<robot name="kuka_lbr_skin">\n',
           '  <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>\n',
           '  <material name="orange"><color rgba="1.0 0.42 0.04 1"/></material>\n',
           '  <material name="blue"><color rgba="0.1 0.3 0.9 1"/></material>\n',
           segment_link('lbr_iiwa_link_0')]
    for index, (parent, child, xyz, rpy, limit, velocity) in enumerate(JOINTS, start=1):
        out.append(f'  <joint name="lbr_iiwa_joint_{index}" type="revolute">\n'
                   f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
                   f'    <origin xyz="{fmt(xyz)}" rpy="{fmt(rpy)}"/>\n'
                   '    <axis xyz="0 0 1"/>\n'
                   f'    <limit effort="300" lower="{-limit:g}" upper="{limit:g}" '
                   f'velocity="{velocity:g}"/>\n'
                   '    <dynamics damping="0.5" friction="0.0"/>\n  </joint>\n')
        out.append(segment_link(child))
    sx, sy, sz = GRIPPER['size']
    out.append('  <link name="gripper_frame">\n'
               + inertial(GRIPPER['mass'], (0, 0, 0), (0.002, 0.002, 0.001))
               + shape('both', (0, 0, 0), (0, 0, 0), f'<box size="{sx} {sy} {sz}"/>', 'grey')
               + '  </link>\n'
               '  <joint name="gripper_mount" type="fixed">\n'
               '    <parent link="lbr_iiwa_link_7"/>\n    <child link="gripper_frame"/>\n'
               f'    <origin xyz="0 0 {GRIPPER["offset_z"]:g}" rpy="0 0 0"/>\n  </joint>\n')
    for unit_id, (parent, along, normal) in UNITS_ON_SEGMENTS.items():
        axis, length = LINKS[parent][3]
        n = NORMAL_VEC[normal]
        xyz = [RADIUS * c for c in n]
        xyz[2 if axis == 'z' else 1] += along * length
        out.append(unit_link(unit_id, parent, xyz, NORMAL_RPY[normal]))
    # 11-14 side by side on the top face (+x) of the gripper frame, 10 on the opposite face
    for k, unit_id in enumerate((11, 12, 13, 14)):
        out.append(unit_link(unit_id, 'gripper_frame', (sx / 2, 0, -0.045 + 0.03 * k),
                             NORMAL_RPY['x']))
    out.append(unit_link(10, 'gripper_frame', (-sx / 2, 0, 0.0), NORMAL_RPY['-x']))
    out.append('</robot>\n')
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'kuka_lbr_skin.urdf')
    with open(path, 'w', encoding='utf-8') as stream:
        stream.write(''.join(out))
    print(path)


if __name__ == '__main__':
    main()
