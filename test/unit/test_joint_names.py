"""joint_name_map: the map's joint names on another robot, and `map rename-joints`."""

import re

import numpy as np
import pytest
from skin_reflex.__main__ import main
from skin_reflex.core.joint_names import JointNameError, JointNames
from skin_reflex.core.smmap import MapError, SensoryMotorMap, Tile

SIM = [f'lbr_iiwa_joint_{k}' for k in range(1, 4)]
# a real LBR's driver: other names, out of order
REAL = ['lbr_joint_1', 'lbr_joint_2', 'lbr_joint_0']
ENTRIES = ['lbr_iiwa_joint_1=lbr_joint_0', 'lbr_iiwa_joint_2=lbr_joint_1',
           'lbr_iiwa_joint_3 = lbr_joint_2']


def test_names_go_both_ways_and_an_unlisted_joint_keeps_its_name():
    names = JointNames(ENTRIES)
    assert names.to_map('lbr_joint_0') == 'lbr_iiwa_joint_1'
    assert names.to_robot('lbr_iiwa_joint_3') == 'lbr_joint_2'     # spaces stripped
    assert names.to_map('gripper') == 'gripper' and names.to_robot('gripper') == 'gripper'
    assert names.positions_to_map(dict(zip(REAL, [0.2, 0.3, 0.1]))) == {
        'lbr_iiwa_joint_2': 0.2, 'lbr_iiwa_joint_3': 0.3, 'lbr_iiwa_joint_1': 0.1}
    assert not JointNames([]) and 'none' in JointNames([]).describe()
    assert 'lbr_iiwa_joint_1=lbr_joint_0' in names.describe()


@pytest.mark.parametrize('entries, reason', [
    (['lbr_iiwa_joint_1'], 'is not MAP_NAME=ROBOT_NAME'),
    (['=lbr_joint_0'], 'is not MAP_NAME=ROBOT_NAME'),
    (['a=b=c'], 'is not MAP_NAME=ROBOT_NAME'),
    (['a=x', 'a=y'], "map joint 'a' twice"),
    (['a=x', 'b=x'], "robot joint 'x' twice"),
])
def test_a_map_that_cannot_be_used_says_why(entries, reason):
    with pytest.raises(JointNameError, match=reason):
        JointNames(entries)


def test_two_robot_joints_on_one_map_name_are_refused():
    # the robot has a joint 'a' of its own beside 'b', which the entry calls 'a'
    with pytest.raises(JointNameError, match='would share a map name'):
        JointNames(['a=b']).positions_to_map({'a': 0.0, 'b': 1.0})


def sim_map(path):
    smmap = SensoryMotorMap()
    for q in ([0.0, 0.0, 0.0], [0.5, 1.0, 1.5]):
        smmap.add(Tile([1, 2], SIM, q, np.full((2, 3), 0.1 + q[0]),
                       jacobian=np.full((2, 3, 3), 0.01)))
    smmap.save(path)
    return smmap


def test_rename_joints_renames_every_tile_atomically_and_keeps_the_tables(tmp_path, capsys):
    path = tmp_path / 'map.yaml'
    before = sim_map(path)
    out = tmp_path / 'real.yaml'
    assert main(['map', 'rename-joints', '--map', str(path), '--out', str(out)]
                + ENTRIES) == 0
    assert 'renamed 3 joints in 2 tiles' in capsys.readouterr().out
    after = SensoryMotorMap.load(out)
    assert after.dof_names == ('lbr_joint_0', 'lbr_joint_1', 'lbr_joint_2')
    for old, new in zip(before.tiles, after.tiles):
        assert new.dof_names == after.dof_names
        np.testing.assert_array_equal(new.lateral, old.lateral)
        np.testing.assert_array_equal(new.jacobian, old.jacobian)
        np.testing.assert_array_equal(new.pose, old.pose)
    # the tile nearest to a real arm's joint state, by its own names, out of order
    index, _, distance = after.nearest(dict(zip(REAL, [1.0, 1.5, 0.5])))
    assert index == 1 and distance == pytest.approx(0.0)
    # in place, by default; the original is untouched when --out is given
    assert SensoryMotorMap.load(path).dof_names == tuple(SIM)
    assert main(['map', 'rename-joints', '--map', str(path), 'lbr_iiwa_joint_2=elbow']) == 0
    assert SensoryMotorMap.load(path).dof_names == ('lbr_iiwa_joint_1', 'elbow',
                                                    'lbr_iiwa_joint_3')
    assert not list(tmp_path.glob('.map.yaml.*'))


@pytest.mark.parametrize('renames, reason', [
    (['no_such_joint=x'], "the map has no joints \\['no_such_joint'\\]"),
    (['lbr_iiwa_joint_1=lbr_iiwa_joint_2'], 'dof_names contain duplicates'),
    (['lbr_iiwa_joint_1'], 'is not MAP_NAME=ROBOT_NAME'),
])
def test_a_rename_that_cannot_be_done_is_one_error_line_and_leaves_the_file(
        tmp_path, capsys, renames, reason):
    path = tmp_path / 'map.yaml'
    sim_map(path)
    text = path.read_text()
    assert main(['map', 'rename-joints', '--map', str(path)] + renames) == 2
    err = capsys.readouterr().err
    assert err.startswith('error: ') and err.count('\n') == 1
    assert re.search(reason, err), err
    assert path.read_text() == text


def test_renaming_a_map_in_memory_refuses_unknown_joints():
    smmap = SensoryMotorMap([1], ['a', 'b'])
    with pytest.raises(MapError, match='has no joints'):
        smmap.renamed_joints({'c': 'd'})
