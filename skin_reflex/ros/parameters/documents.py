"""
The parameters' documents, written from the nodes' tables (``ros.parameters.tables``).

``config/skin_reflex.yaml``, every node's parameters with their defaults (``python -m
skin_reflex params``), which the launch file, ``make demo`` and the tests start the nodes
with, and ``doc/parameters.md``, the same as tables (``python -m skin_reflex params
--markdown``). Tests check both files against the tables, so that a parameter added to a
node reaches them at once.
"""

import dataclasses
import textwrap

from skin_reflex.ros.parameters.schema import SHARED, yaml_value
from skin_reflex.ros.parameters.tables import TABLES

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


def parameter_file_text(values=None, note=''):
    """
    Return the text of config/skin_reflex.yaml, or of a file for another robot.

    ``values``: {node: {parameter: value}} that stand in for the defaults (``params
    --robot``), each noted as such; ``note``: a first comment line saying what it is for.
    """
    values = values or {}
    lines = ([f'# {note}'] if note else []) + [HEADER.rstrip('\n')]
    lines += row_lines(SHARED)
    for node, table in TABLES.items():
        lines += ['', f'/**/{node}:', '  ros__parameters:']
        if node == 'kuka_sim':
            lines += ['    # the sim is the clock', '    use_sim_time: false']
        lines += row_lines([row for row in table if row not in SHARED], values.get(node, {}))
    return '\n'.join(lines) + '\n'


def row_lines(table, values=None):
    """Return the lines of a table's rows: each one's description, then its value."""
    values = values or {}
    lines = []
    for row in table:
        notes = [f'{row.value_range[0]:g} to {row.value_range[1]:g}'] \
            if row.value_range else []
        notes += ['read-only'] if row.read_only else ['live']
        lines += textwrap.wrap(f'{row.description} [{", ".join(notes)}]', width=99,
                               initial_indent='    # ', subsequent_indent='    #   ',
                               break_on_hyphens=False)
        if row.name in values:
            lines.append(f"    # (this robot's; the default is {yaml_value(row)})")
            row = dataclasses.replace(row, default=values[row.name])
        lines.append(f'    {row.name}: {yaml_value(row)}')
    return lines


MARKDOWN_HEADER = """\
# Parameters

Every parameter of every node, as the nodes declare them (written by `python -m skin_reflex
params --markdown` from the nodes' tables, `skin_reflex/ros/parameters/tables.py`; a test checks
this file against them). *live*: `ros2 param set` changes it while the node runs;
*read-only*: at start only (`--ros-args -p`, or a parameter file). A value outside its
range or choices is refused, at start with one `cannot start:` line. `''` and `0` stand
for a default that depends on the machine; the node sets the value it uses (`ros2 param
get` shows it). [`config/skin_reflex.yaml`](../config/skin_reflex.yaml) holds them all
with their defaults: copy it, change what you need, and pass it (`params_file:=` to the
launch file, `--params-file` to `ros2 run`). A `-p name:=value` loses to an entry of that
file that names the node (ROS 2's precedence), and the node says so at start.
"""


def markdown_text():
    """Return the text of doc/parameters.md."""
    lines = [MARKDOWN_HEADER.rstrip('\n'), '', '## Every node', '']
    lines += table_lines(SHARED)
    for node, table in TABLES.items():
        lines += ['', f'## {node}', '']
        lines += table_lines([row for row in table if row not in SHARED])
    return '\n'.join(lines) + '\n'


def table_lines(table):
    """Return the markdown table of some rows."""
    lines = ['| parameter | default | allowed | | what it does |', '|---|---|---|---|---|']
    for row in table:
        if row.choices:
            allowed = ', '.join(f'`{c}`' for c in row.choices)
        elif row.value_range:
            allowed = f'{row.value_range[0]:g} to {row.value_range[1]:g}'
        else:
            allowed = ''
        when = 'read-only' if row.read_only else 'live'
        description = row.description.replace('|', '\\|')
        lines.append(f'| `{row.name}` | `{yaml_value(row)}` | {allowed} | {when} | '
                     f'{description} |')
    return lines
