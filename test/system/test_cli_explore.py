"""``python -m skin_reflex explore`` on a URDF that is not the KUKA: 2 joints, 3 skin units."""

import os
import subprocess
import sys

import numpy as np
import pytest
from skin_reflex.core.smmap import SensoryMotorMap

pytestmark = pytest.mark.sim

LINK = """  <link name="{name}">
    <inertial><origin xyz="{com}"/><mass value="{mass}"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <collision><origin xyz="{com}"/><geometry><box size="0.06 0.06 {length}"/></geometry>
    </collision>
  </link>
"""
UNIT = """  <link name="su_{id}">
    <inertial><origin xyz="0 0 -0.002"/><mass value="0.02"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="su_{id}_mount" type="fixed"><parent link="arm"/><child link="su_{id}"/>
    <origin xyz="{xyz}" rpy="{rpy}"/></joint>
"""


def two_joint_urdf(path):
    body = ['<?xml version="1.0"?>\n<robot name="two_joints">\n',
            LINK.format(name='base', com='0 0 0.05', mass=0, length=0.1),
            LINK.format(name='turret', com='0 0 0.05', mass=2, length=0.1),
            LINK.format(name='arm', com='0 0 0.25', mass=1.5, length=0.5),
            '  <joint name="yaw" type="revolute"><parent link="base"/><child link="turret"/>'
            '<origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>'
            '<limit lower="-3" upper="3" velocity="2" effort="100"/></joint>\n',
            '  <joint name="pitch" type="revolute"><parent link="turret"/><child link="arm"/>'
            '<origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>'
            '<limit lower="-2" upper="2" velocity="2" effort="100"/></joint>\n',
            UNIT.format(id=21, xyz='0.03 0 0.4', rpy='0 1.5708 0'),      # faces +x
            UNIT.format(id=22, xyz='-0.03 0 0.4', rpy='0 -1.5708 0'),    # faces -x
            UNIT.format(id=23, xyz='0 0.03 0.3', rpy='-1.5708 0 0'),     # faces +y
            '</robot>\n']
    path.write_text(''.join(body))
    return path


def run_explore(*args):
    return subprocess.run([sys.executable, '-m', 'skin_reflex', 'explore', *args],
                          capture_output=True, text=True, timeout=600)


def test_explore_any_urdf_writes_a_map(tmp_path):
    urdf = two_joint_urdf(tmp_path / 'two.urdf')
    poses = tmp_path / 'poses.yaml'
    poses.write_text('- {yaw: 0.0, pitch: 0.4}\n- {yaw: 0.6, pitch: 0.4}\n')
    out = tmp_path / 'out' / 'map.yaml'
    result = run_explore('--urdf', str(urdf), '--poses', str(poses), '--map-out', str(out))
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'pose 2/2: dof 2/2 pitch' in result.stdout
    smmap = SensoryMotorMap.load(out)
    assert smmap.su_ids == (21, 22, 23) and smmap.dof_names == ('yaw', 'pitch')
    assert len(smmap) == 2
    for tile in smmap.tiles:
        lateral = tile.lateral
        # pitch (about y) moves the units facing +x and -x along their normals, oppositely
        assert lateral[0, 1] * lateral[1, 1] < 0 and min(abs(lateral[:2, 1])) > 0.5
        assert np.all(np.isfinite(lateral))
    assert np.allclose(smmap.tiles[1].pose, [0.6, 0.4], atol=0.01)


@pytest.mark.parametrize('urdf_text, poses_text, message', [
    (None, '- {yaw: 0.0}\n', 'cannot read URDF'),
    ('two', '- {elbow: 0.3}\n', "names joints ['elbow'] that"),
    ('two', 'not: [a list\n', 'is not valid YAML'),
    ('two', '- {yaw: fast}\n', 'not a number'),
])
def test_a_bad_urdf_or_poses_file_is_one_clear_error_and_exit_code_2(
        tmp_path, urdf_text, poses_text, message):
    urdf = tmp_path / 'robot.urdf'
    if urdf_text is not None:
        two_joint_urdf(urdf)
    poses = tmp_path / 'poses.yaml'
    poses.write_text(poses_text)
    result = run_explore('--urdf', str(urdf), '--poses', str(poses), '--map-out',
                         str(tmp_path / 'map.yaml'))
    assert result.returncode == 2, result.stdout + result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith('error:')]
    assert len(errors) == 1 and message in errors[0], result.stderr
    assert not os.path.exists(tmp_path / 'map.yaml')


def test_regression_explores_the_default_robot_to_its_urdfs_jacobians(tmp_path):
    """
    weight_method regression, in the sim over DDS: the tile holds each unit's Jacobian.

    Every joint at once (``--excitation simultaneous``, 2 s a pose), measured against the
    URDF's kinematics (map compare): within 5 % (issue #10's target), and eq. 6's signs
    right wherever abs(w*) >= 0.1. Each joint in turn is measured alike in
    test_explore_react's regression test.
    """
    from skin_reflex.sim.map_compare import compare_map
    from skin_reflex.ros.paths import default_urdf
    poses = tmp_path / 'pose.yaml'
    poses.write_text('- {lbr_iiwa_joint_1: 0.0, lbr_iiwa_joint_2: 0.6, lbr_iiwa_joint_3: 0.0, '
                     'lbr_iiwa_joint_4: -1.2, lbr_iiwa_joint_5: 0.0, lbr_iiwa_joint_6: 0.8, '
                     'lbr_iiwa_joint_7: 0.0}\n')
    out = tmp_path / 'map.yaml'
    result = run_explore('--urdf', default_urdf(), '--poses', str(poses), '--map-out', str(out),
                         '--weight-method', 'regression', '--excitation', 'simultaneous')
    assert result.returncode == 0, result.stdout + result.stderr
    tile = SensoryMotorMap.load(out).tiles[0]
    assert tile.method == 'regression' and tile.jacobian.shape == (15, 3, 7)
    figures = compare_map(default_urdf(), str(out))[0]
    assert figures['jacobian_error'] <= 0.05, figures['jacobian_error']
    assert figures['sign_agreement'] >= 0.99, figures['sign_agreement']
    assert figures['mean_abs_err'] <= 0.02, figures['mean_abs_err']


def test_the_command_lines_domain_is_one_no_other_run_holds():
    """
    The explore and demo verbs run their nodes in a domain held against every other run.

    Taken from the process id alone (100 + pid % 90), it once was a test's domain of
    the same run: the explorer saw that test's /joint_states beside the sim's and
    explored nothing. Here the domain of that rule is held as another run holds it.
    """
    import fcntl
    import tempfile
    from skin_reflex.bringup.system import isolated_domain
    from skin_reflex.ros.parameters.schema import SKIN_PORT_BASE
    taken = 100 + os.getpid() % 90
    with open(os.path.join(tempfile.gettempdir(),
                           f'skin_reflex_test_domain_{taken}.lock'), 'w') as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            pass      # held by another run already (the suite's other worker): as taken
        domain, port = isolated_domain()
    assert domain != taken and port == SKIN_PORT_BASE + domain
