"""
``config/skin_reflex.yaml``: every node's parameters with their defaults, from the tables.

``python -m skin_reflex params`` prints it; ``test/test_parameter_file.py`` checks that the
shipped file is what the tables give, so that a parameter added to a node reaches the file,
the launch file and the make-demo bring-up (which all read this file) at once.
"""

import textwrap

from skin_reflex.nodes import kuka_sim, map_server, pose_explorer, reflex_mixer, skin_bridge
from skin_reflex.ros.params import SHARED, yaml_value

# executable -> its parameter table, in the order the bring-up starts them
TABLES = {
    'kuka_sim': kuka_sim.PARAMETERS,
    'skin_bridge': skin_bridge.PARAMETERS,
    'map_server': map_server.PARAMETERS,
    'reflex_mixer': reflex_mixer.PARAMETERS,
    'pose_explorer': pose_explorer.PARAMETERS,
}

HEADER = """\
# skin_reflex: every node's parameters, with their defaults and what each does.
# Written by `python -m skin_reflex params` from the nodes' own tables (a test checks it).
# ros2 launch skin_reflex skin_reflex.launch.py and `make demo` read this file; copy it,
# change what you need and pass it: `ros2 launch skin_reflex skin_reflex.launch.py
# params_file:=my.yaml`, or `ros2 run skin_reflex <node> --ros-args --params-file my.yaml`.
# A key /**/<node> matches that node in any namespace. '' and 0 stand for a default that
# depends on the machine; the node sets the value it uses (ros2 param get shows it).
/**:
  ros__parameters:
    # every node but kuka_sim runs on kuka_sim's /clock (on a real arm: false)
    use_sim_time: true
"""


def parameter_file_text():
    """Return the text of config/skin_reflex.yaml."""
    lines = [HEADER.rstrip('\n')]
    lines += row_lines(SHARED)
    for node, table in TABLES.items():
        lines += ['', f'/**/{node}:', '  ros__parameters:']
        if node == 'kuka_sim':
            lines += ['    # the sim is the clock', '    use_sim_time: false']
        lines += row_lines([row for row in table if row not in SHARED])
    return '\n'.join(lines) + '\n'


def row_lines(table):
    """Return the lines of a table's rows: each one's description, then its default."""
    lines = []
    for row in table:
        notes = [f'{row.value_range[0]:g} to {row.value_range[1]:g}'] \
            if row.value_range else []
        notes += ['read-only'] if row.read_only else ['live']
        lines += textwrap.wrap(f'{row.description} [{", ".join(notes)}]', width=99,
                               initial_indent='    # ', subsequent_indent='    #   ',
                               break_on_hyphens=False)
        lines.append(f'    {row.name}: {yaml_value(row)}')
    return lines
