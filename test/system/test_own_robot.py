"""
Your own robot, as a new user brings it: a Franka Panda from a public URDF, over DDS.

The Panda of pybullet_data (its fingers fixed) is the robot as a user has it; a random
skin of 15 units on it (``sim.random_skin``) is the sim's. ``python -m skin_reflex params
--robot ... --sim-urdf ... --out FILE`` writes the parameter file, and the nodes start as
the launch file's plan gives them with ``params_file:=FILE`` (``bringup.plan``). Then, as
the README's "Your own robot" says: explore the three key poses the file came with,
calibrate, drive the arm to a far pose with ``~/move_to``, and touch a unit: it evades
along its normal under the skin model's tile. The errors of a wrong robot name the fix.
"""

from pathlib import Path
import re
import subprocess
import sys

import numpy as np
from panda_robot import panda_urdf_text
import pytest
from skin_reflex.bringup.plan import launch_plan
from skin_reflex.bringup.processes import start_plan
from skin_reflex.core.key_poses import joint_ranges
from skin_reflex.core.robot_model import RobotModel
from skin_reflex.demo.trials import TouchTrials
from skin_reflex.ros import messages
from skin_reflex.ros.paths import default_urdf
from skin_reflex.sim.random_skin import random_skin
from skin_reflex.wire.poses import load_poses
from skin_reflex.wire.tile_message import parse_tile_info
from std_msgs.msg import String
from std_srvs.srv import Trigger

pytestmark = pytest.mark.sim

UNITS = list(range(1, 16))


def panda_urdfs(folder):
    """Write the bare Panda (fingers fixed, meshes found) and the Panda with its skin."""
    text = panda_urdf_text()
    bare, skin = folder / 'panda.urdf', folder / 'panda_skin.urdf'
    bare.write_text(text)
    skin.write_text(random_skin(text, len(UNITS), np.random.default_rng(4))[0])
    return bare, skin


def far_pose(model, joints, poses):
    """Return a pose within the ranges farther than 1 rad from every key pose."""
    low, high = joint_ranges(model, joints, margin=0.25)
    rng = np.random.default_rng(8)
    drawn = low + (high - low) * rng.uniform(size=(500, len(joints)))
    distance = np.min(np.linalg.norm(drawn[:, None] - np.array(poses)[None], axis=2), axis=1)
    return drawn[np.argmax(distance)], float(distance.max())


def reachable_unit(model, joints, pose):
    """Return the unit the joints move most along its normal at a pose."""
    jacobian, _ = model.unit_readings(joints, pose)
    return UNITS[int(np.argmax(np.linalg.norm(jacobian[:, 2, :], axis=1)))]


@pytest.fixture(scope='module')
def panda(graph, tmp_path_factory):
    bringup, client = graph
    folder = tmp_path_factory.mktemp('panda')
    bare, skin = panda_urdfs(folder)
    params = folder / 'panda.yaml'
    done = subprocess.run([sys.executable, '-m', 'skin_reflex', 'params', '--robot', str(bare),
                           '--sim-urdf', str(skin), '--out', str(params)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    plan = launch_plan(params_file=str(params), map_file=str(folder / 'map.yaml'))
    start_plan(bringup, plan)
    trials = TouchTrials(client, UNITS)
    trials.wait_ready()
    client.subscribe(String, messages.ACTIVE_TILE_INFO, messages.LATCHED)
    poses = load_poses(str(folder / 'panda_key_poses.yaml'))
    return bringup, client, trials, bare, skin, poses


def readme_steps():
    """Return the commands of the README's "Your own robot" block, comments left out."""
    text = (Path(__file__).resolve().parents[2] / 'README.md').read_text(encoding='utf-8')
    block = re.search(r'### Your own robot\n\n```shell\n(.*?)```', text, re.S).group(1)
    return [line.split('  #', 1)[0].strip() for line in block.splitlines() if line.strip()]


def test_the_readme_shows_the_steps_this_test_takes():
    steps = readme_steps()
    assert steps[0].startswith('python -m skin_reflex params --robot ') and \
        '--sim-urdf ' in steps[0] and '--out ' in steps[0]
    assert steps[1].startswith('ros2 launch skin_reflex skin_reflex.launch.py params_file:=')
    assert [s.split(' std_srvs')[0] for s in steps[2:]] == [
        'ros2 service call /pose_explorer/explore_key_poses',
        'ros2 service call /map_server/calibrate',
        'ros2 param set /map_server tile_source auto',
        steps[5], 'ros2 service call /pose_explorer/move_to']
    assert steps[5].startswith('ros2 param set /pose_explorer target_pose "[')


def call(client, service, timeout_s=30.0):
    return client.call(Trigger, service, timeout_s=timeout_s)


def test_the_panda_explores_calibrates_moves_far_and_evades_a_touch(panda):
    bringup, client, trials, bare, skin, poses = panda
    client.wait(lambda: client.node.count_publishers('/pose_explorer/progress') > 0, 60.0,
                'the explorer')
    # every joint at once: a pose in one pattern's time, the suite's time kept short
    assert client.set_parameters('pose_explorer', weight_method='regression',
                                 excitation='simultaneous', move_speed_rad_s=1.0)[0].successful
    answer = call(client, '/pose_explorer/explore_key_poses', timeout_s=600.0)
    assert answer.success, answer.message
    assert answer.message.count('stored tile') == 3, answer.message
    answer = call(client, '/map_server/calibrate', timeout_s=300.0)
    assert answer.success, answer.message
    model = RobotModel(skin.read_text())
    joints = [f'panda_joint{k}' for k in range(1, 8)]
    target, distance = far_pose(model, joints, [[p[j] for j in joints] for p in poses])
    assert distance > 1.0
    # the move is the mixer's task: the skin protects the arm all the way, so it needs a
    # tile beyond the explored ones, the calibrated skin's
    assert client.set_parameters('map_server', tile_source='auto')[0].successful
    assert client.set_parameters('pose_explorer',
                                 target_pose=[float(q) for q in target])[0].successful
    answer = call(client, '/pose_explorer/move_to', timeout_s=300.0)
    assert answer.success and 'at the target pose' in answer.message, answer.message
    client.wait(lambda: parse_tile_info(client.latest[messages.ACTIVE_TILE_INFO].data)
                .get('source') == 'skin_model', 30.0, "the skin model's tile")
    unit = reachable_unit(model, joints, target)
    moved = trials.touch([unit], duration_s=0.15)[unit]
    assert moved * 1000.0 < -1.0, (unit, moved)
    bringup.check_alive()


def test_the_errors_of_another_robots_files_name_the_fix(panda):
    bringup, client, trials, bare, skin, poses = panda
    # the KUKA's key poses on the Panda
    kuka_poses = str(Path(default_urdf()).parents[1] / 'config' / 'key_poses.yaml')
    assert client.set_parameters('pose_explorer', key_poses_file=kuka_poses)[0].successful
    answer = call(client, '/pose_explorer/explore_key_poses', timeout_s=120.0)
    assert not answer.success
    assert 'set key_poses_file' in answer.message and 'params --robot' in answer.message
    # robot_urdf is live: the KUKA's URDF for a Panda's map
    assert client.set_parameters('map_server', robot_urdf=default_urdf())[0].successful
    answer = call(client, '/map_server/calibrate', timeout_s=120.0)
    assert not answer.success and 'robot_urdf' in answer.message, answer.message
    assert client.set_parameters('map_server', robot_urdf=str(bare))[0].successful
    bringup.check_alive()
