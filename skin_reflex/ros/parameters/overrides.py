"""
A ``-p`` that a parameter file shadows: said at start, not left for the user to find.

ROS 2 gives a parameter file's entry for a node (``/**/skin_bridge``) precedence over a
``-p name:=value``, which counts for every node (``/**``), wherever the two stand on the
command line; among entries that name a node alike, the later wins. So ``skin_bridge
--ros-args --params-file my.yaml -p listen_port:=45041`` listens where ``my.yaml`` says.
``say_shadowed_arguments`` compares each ``-p`` of the command line with the value the
node was given, and says which file's entry won and what to do.
"""

import yaml


def ros_arguments(argv):
    """Return (parameter files, [(node or None, name, value text)]) of --ros-args sections."""
    files, rules = [], []
    inside = False
    args = iter(argv)
    for arg in args:
        if arg == '--ros-args':
            inside = True
        elif arg == '--':
            inside = False
        elif inside and arg in ('-p', '--param'):
            head, sep, text = next(args, '').partition(':=')
            if sep:
                node, _, name = head.rpartition(':')
                rules.append((node or None, name, text))
        elif inside and arg == '--params-file':
            files.append(next(args, ''))
    return files, rules


def names_node(key, fqn):
    """Return True when a parameter file's key (``/**``, ``/**/node``, ``node``) names fqn."""
    def match(pattern, names):
        if not pattern:
            return not names
        if pattern[0] == '**':
            return any(match(pattern[1:], names[k:]) for k in range(len(names) + 1))
        return bool(names) and pattern[0] in ('*', names[0]) and match(pattern[1:], names[1:])
    return match([t for t in key.split('/') if t], [t for t in fqn.split('/') if t])


def file_entries(path, fqn, name):
    """Return [(key, value)] of the entries of a parameter file that set name for fqn."""
    try:
        with open(path, encoding='utf-8') as stream:
            data = yaml.safe_load(stream)
    except (OSError, yaml.YAMLError):
        return []
    found = []
    for key, section in (data or {}).items() if isinstance(data, dict) else ():
        parameters = section.get('ros__parameters') if isinstance(section, dict) else None
        if isinstance(parameters, dict) and name in parameters and names_node(str(key), fqn):
            found.append((str(key), parameters[name]))
    return found


def shadowed_arguments(node, argv):
    """Return a line for each -p of argv for this node whose value the node was not given."""
    files, rules = ros_arguments(argv)
    fqn = node.get_fully_qualified_name()
    lines = []
    # rclpy keeps the values the command line and the files gave here (no public API)
    overrides = node._parameter_overrides
    for target, name, text in rules:
        if target is not None and target not in (node.get_name(), fqn):
            continue
        if not node.has_parameter(name) or name not in overrides:
            continue
        try:
            wanted = yaml.safe_load(text)
        except yaml.YAMLError:
            wanted = text
        used = overrides[name].value
        if used == wanted or (isinstance(used, (list, tuple)) and list(used) == wanted):
            continue
        winners = [(path, key) for path in files for key, value in file_entries(path, fqn, name)
                   if value == used]
        where = (f'the entry {winners[-1][1]} of {winners[-1][0]}' if winners
                 else 'a parameter file')
        lines.append(
            f'-p {name}:={text} is shadowed by {where}, which names this node and so wins '
            f'over a -p for every node: {name} is {used!r}, not {wanted!r}. Set it in that '
            f'file, or pass -p {node.get_name()}:{name}:={text} after --params-file')
    return lines


def say_shadowed_arguments(node, argv):
    """Warn, once at start, of each -p that a parameter file shadows for this node."""
    for line in shadowed_arguments(node, argv):
        node.get_logger().warn(line)
