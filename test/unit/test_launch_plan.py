"""The launch file's logic without launch (not on PyPI): what it refuses before it starts."""

import ast
from pathlib import Path

import pytest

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


def test_the_robots_arguments_go_to_every_node_that_reads_them_after_the_file(tmp_path):
    from skin_reflex.bringup.plan import launch_plan
    from skin_reflex.ros.paths import default_urdf
    bare = str(Path(__file__).resolve().parents[1] / 'data' / 'urdf' / 'xarm6.urdf')
    poses = str(tmp_path / 'poses.yaml')
    plan = dict(launch_plan(reflex_path=False, robot={
        'robot_urdf': bare, 'sim_urdf': default_urdf(), 'initial_positions': '[0.1, -0.2]',
        'key_poses_file': poses}))
    assert plan['map_server'][1]['robot_urdf'] == bare
    assert plan['kuka_sim'][1] == {'urdf': default_urdf(), 'initial_positions': [0.1, -0.2]}
    assert plan['pose_explorer'][1]['key_poses_file'] == poses
    # the overrides come after the parameter file: given, they win over its entries
    assert all(isinstance(files[0], str) and isinstance(files[1], dict)
               for files in plan.values())
    # not given: the file's entries stand
    plain = dict(launch_plan(reflex_path=False))
    assert 'robot_urdf' not in plain['map_server'][1] and plain['kuka_sim'][1] == {}
    # a robot with its skin is the sim's robot too; a sim_urdf alone is the robot too
    skin = dict(launch_plan(robot={'robot_urdf': default_urdf()}))
    assert skin['kuka_sim'][1]['urdf'] == default_urdf()
    sim_only = dict(launch_plan(robot={'sim_urdf': default_urdf()}))
    assert sim_only['map_server'][1]['robot_urdf'] == default_urdf()
    # on the real arm no sim: the bare robot is enough
    real = dict(launch_plan(sim=False, robot={'robot_urdf': bare}))
    assert 'kuka_sim' not in real and real['map_server'][1]['robot_urdf'] == bare


def test_a_bare_robot_on_the_sim_without_its_skin_is_refused_naming_what_to_give(tmp_path):
    from skin_reflex.bringup.plan import launch_plan, LaunchRefusal
    bare = str(Path(__file__).resolve().parents[1] / 'data' / 'urdf' / 'xarm6.urdf')
    with pytest.raises(LaunchRefusal, match=r'has no skin .*give sim_urdf:=SKIN.urdf .*'
                       r'params --robot .*sim:=false'):
        launch_plan(robot={'robot_urdf': bare})
    with pytest.raises(LaunchRefusal, match='sim_urdf:=.*none.urdf.*No such file'):
        launch_plan(robot={'sim_urdf': str(tmp_path / 'none.urdf')})
    with pytest.raises(LaunchRefusal, match='not a list of positions'):
        launch_plan(robot={'initial_positions': '[0.1, fast]'})
