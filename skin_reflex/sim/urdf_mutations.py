"""
Hostile and careless URDFs: structure-aware mutations of a good one, for the fuzzers.

Each mutation takes the URDF's elements as a tree and does one of what a broken tool, a
careless edit or an attacker does: deletes an element or an attribute, duplicates a link
or a joint, nests elements deep, writes numbers that are huge, tiny or not finite, adds a
long chain of joints, cuts the file short, or changes its bytes' encoding. The result is
bytes, as a file holds them.
"""

import re
import xml.etree.ElementTree as ElementTree

MUTATIONS = ('delete_element', 'delete_attribute', 'duplicate', 'deep_nesting', 'big_number',
             'non_finite', 'long_chain', 'truncate', 'encoding')
BIG = ('1e308', '-1e308', '1e30', '3.4e38', '1e-320', '123456789')
NON_FINITE = ('nan', 'inf', '-inf', 'NaN', '1e999')
NUMBERED = {'xyz', 'rpy', 'value', 'lower', 'upper', 'ixx', 'size'}


def mutate(text, rng, kind=None):
    """Return (kind, bytes) of one random mutation of a URDF text."""
    kind = kind or MUTATIONS[int(rng.integers(len(MUTATIONS)))]
    root = ElementTree.fromstring(text)
    elements = list(root.iter())
    pick = elements[int(rng.integers(1, len(elements)))]
    if kind == 'truncate':
        return kind, text.encode('utf-8')[:int(rng.integers(1, len(text)))]
    if kind == 'encoding':
        return kind, _encoding(text, rng)
    if kind == 'delete_element':
        parent = next(e for e in elements if pick in list(e))
        parent.remove(pick)
    elif kind == 'delete_attribute' and pick.attrib:
        del pick.attrib[sorted(pick.attrib)[int(rng.integers(len(pick.attrib)))]]
    elif kind == 'duplicate':
        tops = [e for e in root if e.tag in ('link', 'joint')]
        root.append(tops[int(rng.integers(len(tops)))])
    elif kind == 'deep_nesting':     # written as text: ElementTree's writer recurses
        tag, depth = str(rng.choice(['link', 'a', 'origin'])), int(rng.choice([50, 150, 1000]))
        body = ElementTree.tostring(root, encoding='unicode')
        cut = body.rindex('</robot>')
        return kind, (body[:cut] + f'<{tag}>' * depth + f'</{tag}>' * depth
                      + body[cut:]).encode('utf-8')
    elif kind in ('big_number', 'non_finite'):
        numbered = [e for e in elements if set(e.attrib) & NUMBERED]
        target = numbered[int(rng.integers(len(numbered)))]
        name = sorted(set(target.attrib) & NUMBERED)[0]
        values = target.attrib[name].split()
        values[int(rng.integers(len(values)))] = str(rng.choice(
            BIG if kind == 'big_number' else NON_FINITE))
        target.attrib[name] = ' '.join(values)
    elif kind == 'long_chain':
        _chain(root, int(rng.choice([150, 250, 5000])), bool(rng.random() < 0.5))
    return kind, ElementTree.tostring(root, encoding='unicode').encode('utf-8')


def _chain(root, count, moving):
    """Hang a chain of count links on the URDF's first link."""
    parent = root.find('link').get('name')
    for k in range(count):
        name = f'chain_{k}'
        ElementTree.SubElement(root, 'link', name=name)
        joint = ElementTree.SubElement(root, 'joint', name=f'{name}_joint',
                                       type='revolute' if moving else 'fixed')
        ElementTree.SubElement(joint, 'parent', link=parent)
        ElementTree.SubElement(joint, 'child', link=name)
        ElementTree.SubElement(joint, 'origin', xyz='0 0 0.01', rpy='0 0 0')
        if moving:
            ElementTree.SubElement(joint, 'axis', xyz='0 0 1')
            ElementTree.SubElement(joint, 'limit', lower='-1', upper='1', effort='1',
                                   velocity='1')
        parent = name


def _encoding(text, rng):
    text = re.sub(r'^\s*<\?xml[^>]*\?>\s*', '', text)
    choice = int(rng.integers(4))
    if choice == 0:      # bytes that are no UTF-8
        data = bytearray(text.encode('utf-8'))
        data[int(rng.integers(len(data)))] = 0xFF
        return bytes(data)
    if choice == 1:      # UTF-16, with its byte order mark, undeclared
        return text.encode('utf-16')
    if choice == 2:      # Latin-1, declared so, with a name that needs it
        return ('<?xml version="1.0" encoding="ISO-8859-1"?>\n' + text.replace(
            '<robot name="', '<robot name="\u00e9', 1)).encode('latin-1')
    return ('<?xml version="1.0" encoding="no-such-codec"?>\n' + text).encode('utf-8')
