"""
The tests' markers say what a test needs: ``-m "not sim"`` runs every test but the sim's.

- ``sim``: the module runs pybullet: it starts the ``kuka_sim`` node (a call given
  ``'kuka_sim'`` first, or one that starts the whole system), or imports pybullet or a
  module of ``skin_reflex.sim`` that does.
- ``environment``: the module checks the environment the nodes run in (the set-up's
  .pyc files, BLAS threads, the suite's ROS_HOME), not the package's behaviour.

A static check of every test module's source: the mark is where the rule says, and
nowhere else.
"""

import ast
from pathlib import Path
import re

ROOT = Path(__file__).resolve().parents[2]
SIM = ROOT / 'skin_reflex' / 'sim'
ENVIRONMENT = {'test_bytecode.py', 'test_blas_threads.py', 'test_ros_home.py'}


def imported(tree):
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            names.append(node.module)
    return names


def sim_modules():
    """Return the skin_reflex.sim modules that load pybullet, directly or through another."""
    imports = {f'skin_reflex.sim.{p.stem}': imported(ast.parse(p.read_text(encoding='utf-8')))
               for p in SIM.glob('*.py')}
    loads = {m for m, names in imports.items() if any(n.startswith('pybullet') for n in names)}
    while True:
        more = {m for m, names in imports.items() if set(names) & loads} - loads
        if not more:
            return loads
        loads |= more


# what starts the sim among others: the system's processes, the colcon-built executables
STARTS_SYSTEM = {'start_system', 'start_plan', 'running_system', 'run_installed'}


def uses_sim(tree, loading):
    names = imported(tree)
    starts_sim = any(
        isinstance(node, ast.Call) and (
            (node.args and isinstance(node.args[0], ast.Constant)
             and node.args[0].value == 'kuka_sim')
            or getattr(node.func, 'id', getattr(node.func, 'attr', None)) in STARTS_SYSTEM)
        for node in ast.walk(tree))
    return starts_sim or any(n.startswith('pybullet') or n in loading for n in names)


def marks(source):
    """Return the marks of a module's ``pytestmark``."""
    line = next((ln for ln in source.splitlines() if ln.startswith('pytestmark')), '')
    return set(re.findall(r'pytest\.mark\.(\w+)', line))


def test_each_test_module_is_marked_for_what_it_needs():
    loading = sim_modules()
    assert 'skin_reflex.sim.robot' in loading and 'skin_reflex.sim.in_process' in loading
    wrong = []
    for path in sorted(p for tier in ('unit', 'node', 'system')
                       for p in (ROOT / 'test' / tier).glob('test_*.py')):
        source = path.read_text(encoding='utf-8')
        expected = ({'sim'} if uses_sim(ast.parse(source), loading) else set()) | (
            {'environment'} if path.name in ENVIRONMENT else set())
        if marks(source) != expected:
            wrong.append(f'{path.relative_to(ROOT)}: marked {sorted(marks(source))}, '
                         f'needs {sorted(expected)}')
    assert not wrong, '\n'.join(wrong)
