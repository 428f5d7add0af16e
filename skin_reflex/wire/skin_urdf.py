"""
The skin in a URDF: one link ``su_<id>`` per unit, fixed to the robot by ``su_<id>_mount``.

A unit's link frame is where its accelerometer sits, its z axis the surface normal (the
proximity sensor looks along +z); the sim, ``map compare --urdf`` and RViz read it so.
``strip_skin`` takes a robot's URDF without its skin (any ``su_`` links left out, and
the joints that hold them); ``with_skin`` writes the robot with units at given mounts,
as ``map calibrate`` and the map server's ``~/calibrate`` do.
"""

import re
import xml.etree.ElementTree as ElementTree

SU_LINK = re.compile(r'^su_(\d+)$')
# the unit's shape, as urdf/make_kuka_lbr_skin.py draws it: a thin square tile under the
# link frame, its top face at the frame's origin
UNIT_SIZE_M = 0.025
UNIT_THICKNESS_M = 0.004
UNIT_MASS_KG = 0.02


class SkinUrdfError(ValueError):
    """A URDF that cannot be read or written as asked; the message says why."""


def parse(text, source='the URDF'):
    """Return the <robot> element of a URDF text, or raise SkinUrdfError saying why not."""
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as err:
        raise SkinUrdfError(f'{source} is not XML: {err}') from None
    if root.tag != 'robot':
        raise SkinUrdfError(f'{source} is not a URDF: its root element is <{root.tag}>, '
                            'not <robot>')
    return root


def unit_id(link_name):
    """Return the unit id of a link named ``su_<id>``, else None."""
    match = SU_LINK.match(link_name or '')
    return int(match.group(1)) if match else None


def strip_skin(text, source='the URDF'):
    """
    Return (the URDF without its skin units, the ids of the units left out).

    Each ``su_<id>`` link goes, with the joint whose child it is; a link that hangs from
    a unit cannot stay without it: SkinUrdfError.
    """
    root = parse(text, source)
    removed = sorted(unit_id(link.get('name')) for link in root.findall('link')
                     if unit_id(link.get('name')) is not None)
    if not removed:
        return text, []
    for joint in root.findall('joint'):
        parent = joint.find('parent')
        child = joint.find('child')
        if parent is not None and unit_id(parent.get('link')) is not None and (
                child is None or unit_id(child.get('link')) is None):
            raise SkinUrdfError(f'{source}: joint {joint.get("name")!r} hangs a link on the '
                                f'skin unit {parent.get("link")}: it cannot be left out')
        if child is not None and unit_id(child.get('link')) is not None:
            root.remove(joint)
    for link in root.findall('link'):
        if unit_id(link.get('name')) is not None:
            root.remove(link)
    return ElementTree.tostring(root, encoding='unicode'), removed


def _numbers(values):
    return ' '.join(f'{float(v):.9g}' for v in values)


def with_skin(robot_text, mounts, source='the URDF'):
    """
    Return the robot's URDF with a unit at each mount.

    ``mounts``: (unit id, parent link, xyz in m, rpy in rad) each, the unit's frame in
    its parent link's. The robot must have no ``su_`` links of its own (``strip_skin``).
    """
    root = parse(robot_text, source)
    links = {link.get('name') for link in root.findall('link')}
    for su_id, parent, xyz, rpy in mounts:
        name = f'su_{int(su_id)}'
        if name in links:
            raise SkinUrdfError(f'{source} has a link {name} already')
        if parent not in links:
            raise SkinUrdfError(f'{source} has no link {parent!r} to mount {name} on')
        link = ElementTree.SubElement(root, 'link', name=name)
        shape = {'xyz': _numbers((0, 0, -UNIT_THICKNESS_M / 2)), 'rpy': '0 0 0'}
        inertial = ElementTree.SubElement(link, 'inertial')
        ElementTree.SubElement(inertial, 'origin', shape)
        ElementTree.SubElement(inertial, 'mass', value=f'{UNIT_MASS_KG:g}')
        ElementTree.SubElement(inertial, 'inertia', ixx='1e-06', ixy='0', ixz='0',
                               iyy='1e-06', iyz='0', izz='1e-06')
        visual = ElementTree.SubElement(link, 'visual')
        ElementTree.SubElement(visual, 'origin', shape)
        geometry = ElementTree.SubElement(visual, 'geometry')
        ElementTree.SubElement(geometry, 'box', size=_numbers(
            (UNIT_SIZE_M, UNIT_SIZE_M, UNIT_THICKNESS_M)))
        joint = ElementTree.SubElement(root, 'joint', name=f'{name}_mount', type='fixed')
        ElementTree.SubElement(joint, 'parent', link=parent)
        ElementTree.SubElement(joint, 'child', link=name)
        ElementTree.SubElement(joint, 'origin', xyz=_numbers(xyz), rpy=_numbers(rpy))
        links.add(name)
    ElementTree.indent(root)
    return ElementTree.tostring(root, encoding='unicode') + '\n'
