"""
The skin in a URDF: one link ``su_<id>`` per unit, fixed to the robot by ``su_<id>_mount``.

A unit's link frame is where its accelerometer sits, its z axis the surface normal (the
proximity sensor looks along +z); the sim, ``map compare --urdf`` and RViz read it so.
``strip_skin`` takes a robot's URDF without its skin (any ``su_`` links left out, and
the joints that hold them); ``with_skin`` writes the robot with units at given mounts,
as ``map calibrate`` and the map server's ``~/calibrate`` do.
"""

import math
import os
import re
import xml.etree.ElementTree as ElementTree

SU_LINK = re.compile(r'^su_(\d+)$')
# the unit's shape, as urdf/make_kuka_lbr_skin.py draws it: a thin square tile under the
# link frame, its top face at the frame's origin
UNIT_SIZE_M = 0.025
UNIT_THICKNESS_M = 0.004
UNIT_MASS_KG = 0.02
# a unit link's own element, which URDF readers ignore: what its mount leaves unseen
UNOBSERVABLE_TAG = 'skin_reflex'


class SkinUrdfError(ValueError):
    """A URDF that cannot be read or written as asked; the message says why."""


def parse(text, source='the URDF'):
    """
    Return the <robot> element of a URDF text, or raise SkinUrdfError saying why not.

    The text is untrusted (``wire.untrusted`` reads the file): it is refused when it is
    larger than ``MAX_FILE_BYTES``, nests deeper than ``MAX_XML_DEPTH`` (found as it is
    parsed, without recursion: ElementTree's writer and the kinematics libraries
    recurse), has a number that is not finite or a place farther than
    ``MAX_POSITION_M``, or more joints than ``MAX_MOVING_JOINTS`` and
    ``MAX_FIXED_JOINTS``, or a chain longer than ``MAX_CHAIN``.
    """
    if len(text) > MAX_FILE_BYTES:
        raise SkinUrdfError(f'{source} is {len(text)} characters long, more than the '
                            f'{MAX_FILE_BYTES} allowed')
    parser = ElementTree.XMLPullParser(events=('start', 'end'))
    depth, root = 0, None
    try:
        # in pieces, so that other threads run between them; large ones: a token that
        # spans pieces (a comment of megabytes) is scanned again with each one
        for offset in range(0, max(len(text), 1), PARSE_PIECE):
            parser.feed(text[offset:offset + PARSE_PIECE])
            for event, element in parser.read_events():
                if event == 'end':
                    depth -= 1
                    continue
                depth += 1
                root = element if root is None else root
                if depth > MAX_XML_DEPTH:
                    raise SkinUrdfError(f'{source} nests deeper than {MAX_XML_DEPTH} '
                                        'elements')
        parser.close()
    except ElementTree.ParseError as err:
        raise SkinUrdfError(f'{source} is not XML: {err}') from None
    if root.tag != 'robot':
        raise SkinUrdfError(f'{source} is not a URDF: its root element is <{root.tag}>, '
                            'not <robot>')
    check_values(root, source)
    check_joints(root, source)
    return root


MAX_XML_DEPTH = 100
PARSE_PIECE = 1 << 22
MAX_FILE_BYTES = 64 * 1024 * 1024
MAX_POSITION_M = 100.0
MAX_MOVING_JOINTS = 200
MAX_FIXED_JOINTS = 20000      # a whole-body skin has a mount per unit
MAX_CHAIN = 1000              # links from the root to the farthest
# the attributes of URDF elements that hold numbers, and those that hold places or sizes
NUMBER_ATTRIBUTES = {'xyz', 'rpy', 'lower', 'upper', 'effort', 'velocity', 'value', 'ixx',
                     'ixy', 'ixz', 'iyy', 'iyz', 'izz', 'size', 'radius', 'length', 'scale',
                     'damping', 'friction', 'soft_lower_limit', 'soft_upper_limit',
                     'k_position', 'k_velocity', 'rising', 'falling', 'multiplier', 'offset'}
LENGTH_ATTRIBUTES = {'xyz', 'size', 'radius', 'length'}


def check_values(root, source='the URDF'):
    """Raise SkinUrdfError for a number that is not one, not finite or too far (a place)."""
    for element in root.iter():
        for name, value in element.attrib.items():
            if name not in NUMBER_ATTRIBUTES or element.tag == 'axis' and name != 'xyz':
                continue
            try:
                numbers = [float(v) for v in value.split()]
            except ValueError:
                raise SkinUrdfError(f'{source}: <{element.tag} {name}="{value[:40]}"> is not '
                                    'a number') from None
            if not all(math.isfinite(v) for v in numbers):
                raise SkinUrdfError(f'{source}: <{element.tag} {name}="{value[:40]}"> is not '
                                    'finite')
            if name in LENGTH_ATTRIBUTES and element.tag != 'axis' and \
                    any(abs(v) > MAX_POSITION_M for v in numbers):
                raise SkinUrdfError(f'{source}: <{element.tag} {name}="{value[:40]}"> is '
                                    f'farther than {MAX_POSITION_M:g} m')


def check_joints(root, source='the URDF'):
    """Raise SkinUrdfError for more joints, or a longer chain, than are modelled."""
    joints = root.findall('joint')
    moving = sum(joint.get('type') != 'fixed' for joint in joints)
    if moving > MAX_MOVING_JOINTS:
        raise SkinUrdfError(f'{source} has {moving} moving joints, more than the '
                            f'{MAX_MOVING_JOINTS} modelled')
    if len(joints) - moving > MAX_FIXED_JOINTS:
        raise SkinUrdfError(f'{source} has {len(joints) - moving} fixed joints, more than '
                            f'the {MAX_FIXED_JOINTS} modelled')
    parent_of = {}
    for joint in joints:
        parent, child = joint.find('parent'), joint.find('child')
        if parent is not None and child is not None:
            parent_of[child.get('link')] = parent.get('link')
    depth = {}
    for link in parent_of:          # each chain walked once, without recursion
        path, node = [], link
        while node in parent_of and node not in depth and len(path) <= MAX_CHAIN + 1:
            path.append(node)
            node = parent_of[node]
        base = depth.get(node, 0)
        for k, name in enumerate(reversed(path)):
            depth[name] = base + k + 1
        if path and depth[path[0]] > MAX_CHAIN:
            raise SkinUrdfError(f'{source} has a chain of more than {MAX_CHAIN} links (or a '
                                'loop)')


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

    ``mounts``: (unit id, parent link, xyz in m, rpy in rad[, unobservable]) each, the
    unit's frame in its parent link's; ``unobservable``: what the calibration could not
    see of the mount (``a turn about [0 0 1] of link_1``), written into the unit's link as
    ``<skin_reflex unobservable="...; ..."/>``, an element URDF readers ignore
    (``unobservable_of`` reads it back). The robot must have no ``su_`` links of its own
    (``strip_skin``).
    """
    root = parse(robot_text, source)
    links = {link.get('name') for link in root.findall('link')}
    joints = {joint.get('name') for joint in root.findall('joint')}
    for su_id, parent, xyz, rpy, *rest in mounts:
        unseen = rest[0] if rest else []
        name = f'su_{int(su_id)}'
        if name in links:
            raise SkinUrdfError(f'{source} has a link {name} already')
        if f'{name}_mount' in joints:
            # two joints of one name: Pinocchio refuses the skin URDF
            raise SkinUrdfError(f'{source} has a joint {name}_mount of its own, the name '
                                f"unit {int(su_id)}'s mount takes: rename that joint")
        if parent not in links:
            raise SkinUrdfError(f'{source} has no link {parent!r} to mount {name} on')
        link = ElementTree.SubElement(root, 'link', name=name)
        if unseen:
            # the part of the mount the data left open: this place is one guess of many
            ElementTree.SubElement(link, UNOBSERVABLE_TAG, unobservable='; '.join(unseen))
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


def beside_map(map_file):
    """Return where the skin model of a map file is kept: ``<map stem>_skin.urdf``."""
    return os.path.splitext(map_file)[0] + '_skin.urdf'


def unobservable_of(root):
    """Return {unit id: [what the calibration could not see]} of a skin URDF's units."""
    unseen = {}
    for link in root.findall('link'):
        mark, unit = link.find(UNOBSERVABLE_TAG), unit_id(link.get('name'))
        if mark is not None and unit is not None and mark.get('unobservable'):
            unseen[unit] = mark.get('unobservable').split('; ')
    return unseen


def root_link(root):
    """Return the name of a URDF's root link (a <robot> element): no joint's child."""
    children = {child.get('link') for child in root.iter('child')}
    roots = [link.get('name') for link in root.findall('link')
             if link.get('name') not in children]
    if len(roots) != 1:
        raise SkinUrdfError(f'the URDF has {len(roots)} root links {roots[:5]}, not one')
    return roots[0]


def unit_links(root):
    """Return the unit ids of a URDF's skin links (``su_<id>``), in the file's order."""
    return [u for u in (unit_id(link.get('name')) for link in root.findall('link'))
            if u is not None]
