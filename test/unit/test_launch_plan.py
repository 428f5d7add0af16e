"""The launch file's logic without launch (not on PyPI): what it refuses before it starts."""

import ast
from pathlib import Path

from skin_reflex.bringup.plan import launch_refusal, RVIZ_PACKAGES

LAUNCH = Path(__file__).resolve().parents[2] / 'launch' / 'skin_reflex.launch.py'


def test_rviz_without_its_packages_is_refused_naming_them_and_nothing_starts():
    installed = {'robot_state_publisher'}
    refusal = launch_refusal(True, installed.__contains__)
    assert refusal.startswith('rviz:=true needs the packages rviz2, which are not installed')
    assert 'ros-jazzy-rviz2' in refusal and 'nothing was started' in refusal
    assert 'robot_state_publisher' in launch_refusal(True, lambda name: False)
    assert launch_refusal(True, set(RVIZ_PACKAGES).__contains__) is None
    assert launch_refusal(False, lambda name: False) is None


def test_the_launch_file_refuses_before_it_makes_any_node():
    tree = ast.parse(LAUNCH.read_text())
    nodes = next(f for f in tree.body if isinstance(f, ast.FunctionDef) and f.name == 'nodes')
    calls = [n for n in ast.walk(nodes) if isinstance(n, ast.Call)
             and isinstance(n.func, ast.Name)]
    refusal = min(n.lineno for n in calls if n.func.id == 'launch_refusal')
    made = min(n.lineno for n in calls if n.func.id == 'Node')
    raised = [n for n in ast.walk(nodes) if isinstance(n, ast.Raise)]
    assert refusal < made and raised and min(r.lineno for r in raised) < made
