"""Tiles, the map's nearest-tile choice, and the map file."""

import numpy as np
import pytest
from skin_reflex.core.smmap import MapError, SensoryMotorMap, Tile
import yaml

SU = (10, 11, 4)
DOFS = ('j1', 'j2', 'j3')


def tile(pose, scale=1.0, su=SU, dofs=DOFS):
    lateral = scale * np.arange(len(su) * len(dofs), dtype=float).reshape(len(su), len(dofs))
    return Tile(su, dofs, pose, lateral / 40.0, duration_s=12.0)


def test_nearest_tile_matches_joints_by_name_not_by_order():
    smmap = SensoryMotorMap()
    smmap.add(tile([0.0, 0.0, 0.0]))
    smmap.add(tile([0.0, 1.0, 0.0], scale=2.0))
    # the current pose arrives in another order, with an extra joint the map does not use
    index, chosen, distance = smmap.nearest({'j3': 0.0, 'gripper': 5.0, 'j2': 0.9, 'j1': 0.0})
    assert index == 1 and distance == pytest.approx(0.1)
    assert np.allclose(chosen.lateral, tile([0, 1, 0], scale=2.0).lateral)
    index, _, distance = smmap.nearest({'j1': 0.0, 'j2': 0.3, 'j3': 0.4})
    assert index == 0 and distance == pytest.approx(0.5)
    with pytest.raises(MapError, match=r"lacks the map joints \['j3'\]"):
        smmap.nearest({'j1': 0.0, 'j2': 0.0})


def test_a_tile_in_another_order_is_stored_in_the_map_order():
    smmap = SensoryMotorMap()
    smmap.add(tile([0.0, 0.0, 0.0]))
    reordered = tile([1.0, 2.0, 3.0]).reordered((4, 10, 11), ('j3', 'j1', 'j2'))
    index, replaced = smmap.add(reordered)
    assert (index, replaced) == (1, False)
    assert np.allclose(smmap.tiles[1].pose, [1.0, 2.0, 3.0])
    assert np.allclose(smmap.tiles[1].lateral, tile([1, 2, 3]).lateral)


def test_a_tile_of_the_same_pose_replaces_the_old_one():
    smmap = SensoryMotorMap()
    smmap.add(tile([0.0, 0.5, 0.0]))
    assert smmap.add(tile([0.0, 0.5, 0.0], scale=3.0)) == (0, True)
    assert len(smmap) == 1 and smmap.tiles[0].lateral[1, 1] == pytest.approx(0.3)


def test_tiles_of_other_units_or_joints_are_refused():
    smmap = SensoryMotorMap()
    smmap.add(tile([0.0, 0.0, 0.0]))
    with pytest.raises(MapError, match='tile units'):
        smmap.add(tile([0.0, 0.0, 0.0], su=(10, 11, 5)))
    with pytest.raises(MapError, match='tile joints'):
        smmap.add(tile([0.0, 0.0, 0.0], dofs=('j1', 'j2', 'j4')))
    with pytest.raises(MapError, match=r'lateral table has shape \(2, 3\), expected \(3, 3\)'):
        Tile(SU, DOFS, [0, 0, 0], np.zeros((2, 3)))
    with pytest.raises(MapError, match='finite'):
        Tile(SU, DOFS, [0, np.nan, 0], np.zeros((3, 3)))


def test_empty_map_selects_nothing():
    assert SensoryMotorMap().nearest({'j1': 0.0}) is None


def test_file_round_trip(tmp_path):
    smmap = SensoryMotorMap()
    smmap.add(tile([0.0, 0.1, 0.2]))
    smmap.add(tile([1.0, 0.1, 0.2], scale=-1.0))
    path = tmp_path / 'maps' / 'map.yaml'
    smmap.save(path)
    loaded = SensoryMotorMap.load(path)
    assert loaded.su_ids == SU and loaded.dof_names == DOFS and len(loaded) == 2
    for a, b in zip(smmap.tiles, loaded.tiles):
        assert np.array_equal(a.pose, b.pose) and np.array_equal(a.lateral, b.lateral)
        assert (a.duration_s, a.created, a.method) == (b.duration_s, b.created, b.method)
    data = yaml.safe_load(path.read_text())
    assert data['format'] == 'skin_reflex/sensory_motor_map' and data['version'] == 3
    assert data['tiles'][1]['lateral'][0] == [-0.0, -0.025, -0.05]
    assert 'jacobian' not in data['tiles'][0]          # none to write
    assert [p.name for p in path.parent.iterdir()] == ['map.yaml']   # no temporary left


def test_saving_replaces_the_file_atomically(tmp_path, monkeypatch):
    path = tmp_path / 'map.yaml'
    smmap = SensoryMotorMap()
    smmap.add(tile([0.0, 0.0, 0.0]))
    smmap.save(path)
    before = path.read_text()

    def fail(*_args):
        raise OSError(28, 'No space left on device')
    # a failure while writing leaves the old file whole and no temporary behind
    monkeypatch.setattr('os.fsync', fail)
    smmap.add(tile([1.0, 0.0, 0.0]))
    with pytest.raises(OSError):
        smmap.save(path)
    assert path.read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ['map.yaml']


def _saved(tmp_path):
    smmap = SensoryMotorMap()
    smmap.add(tile([0.0, 0.1, 0.2]))
    smmap.add(tile([1.0, 0.1, 0.2]))
    path = tmp_path / 'map.yaml'
    smmap.save(path)
    return path


def test_truncated_file_is_refused(tmp_path):
    path = _saved(tmp_path)
    text = path.read_text()
    # every cut, even one that leaves valid YAML (inside the last tile's method), is caught
    for cut in range(len(text) // 4, len(text) - 1, 7):
        path.write_text(text[:cut])
        with pytest.raises(MapError) as err:
            SensoryMotorMap.load(path)
        assert 'map file' in str(err.value)


def test_wrong_shape_is_refused_with_the_shape(tmp_path):
    path = _saved(tmp_path)
    data = yaml.safe_load(path.read_text())
    data['tiles'][1]['lateral'].pop()
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(MapError, match=r'tile 1 lateral table has shape \(2, 3\), expected '
                                       r'\(3, 3\)'):
        SensoryMotorMap.load(path)


@pytest.mark.parametrize('edit, message', [
    (lambda d: d.update(version=7), 'unsupported version 7'),
    (lambda d: d.update(format='something_else'), "format is 'something_else'"),
    (lambda d: d['tiles'][0].pop('pose'), "tile 0 lacks 'pose'"),
    (lambda d: d['tiles'][0].update(pose=[0.0, 'x', 1.0]), 'tile 0 holds a value that is not'),
    (lambda d: d.update(su_ids=[10, 10, 4]), 'su_ids contain duplicates'),
    (lambda d: d.update(dof_names='j1'), "'dof_names' is missing or is not a list"),
])
def test_inconsistent_files_are_refused(tmp_path, edit, message):
    path = _saved(tmp_path)
    data = yaml.safe_load(path.read_text())
    edit(data)
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(MapError, match=message):
        SensoryMotorMap.load(path)


def test_missing_and_non_yaml_files_are_refused(tmp_path):
    with pytest.raises(MapError, match='cannot read map file'):
        SensoryMotorMap.load(tmp_path / 'nothing.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('tiles: [unclosed\n')
    with pytest.raises(MapError, match='not valid YAML'):
        SensoryMotorMap.load(bad)


def jacobian(scale=1.0):
    return scale * np.arange(len(SU) * 3 * len(DOFS), dtype=float).reshape(
        len(SU), 3, len(DOFS)) / 100.0


def test_a_tiles_jacobian_travels_with_it_in_order_and_in_the_file(tmp_path):
    smmap = SensoryMotorMap()
    with_jacobian = Tile(SU, DOFS, [0.0, 0.1, 0.2], np.zeros((3, 3)), jacobian=jacobian(),
                         method='regression')
    smmap.add(tile([1.0, 0.0, 0.0]))                    # one without
    smmap.add(with_jacobian.reordered((4, 10, 11), ('j3', 'j1', 'j2')))
    np.testing.assert_array_equal(smmap.tiles[1].jacobian, jacobian())
    path = tmp_path / 'map.yaml'
    smmap.save(path)
    loaded = SensoryMotorMap.load(path)
    assert loaded.tiles[0].jacobian is None
    np.testing.assert_array_equal(loaded.tiles[1].jacobian, jacobian())
    assert loaded.tiles[1].method == 'regression'


def test_a_version_1_map_still_loads_without_jacobians(tmp_path):
    smmap = SensoryMotorMap()
    smmap.add(tile([0.0, 0.1, 0.2]))
    data = smmap.to_dict()
    data['version'] = 1
    path = tmp_path / 'v1.yaml'
    path.write_text(yaml.safe_dump(data))
    loaded = SensoryMotorMap.load(path)
    assert len(loaded) == 1 and loaded.tiles[0].jacobian is None
    np.testing.assert_array_equal(loaded.tiles[0].lateral, smmap.tiles[0].lateral)
    data['tiles'][0]['jacobian'] = jacobian().tolist()
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(MapError, match='a version 1 file cannot'):
        SensoryMotorMap.load(path)


def test_gravity_at_rest_goes_to_a_version_3_file_and_back_and_a_version_2_map_loads(tmp_path):
    smmap = SensoryMotorMap()
    gravity = np.array([[0.0, 0.0, 9.81], [9.81, 0.0, 0.0], [0.1, -9.8, 0.2]])
    smmap.add(Tile(SU, DOFS, [0.0, 0.1, 0.2], np.zeros((3, 3)), jacobian=jacobian(),
                   gravity=gravity))
    path = tmp_path / 'v3.yaml'
    smmap.save(path)
    loaded = SensoryMotorMap.load(path)
    np.testing.assert_array_equal(loaded.tiles[0].gravity, gravity)
    # rows follow the map's unit order
    reordered = loaded.tiles[0].reordered(SU[::-1], DOFS)
    np.testing.assert_array_equal(reordered.gravity, gravity[::-1])
    data = smmap.to_dict()
    data['version'] = 2
    with pytest.raises(MapError, match='tile 0 holds gravity, which a version 2 file cannot'):
        SensoryMotorMap.from_dict(data)
    del data['tiles'][0]['gravity']
    assert SensoryMotorMap.from_dict(data).tiles[0].gravity is None


@pytest.mark.parametrize('bad, message', [
    (np.zeros((3, 2)), r'gravity has shape \(3, 2\), expected \(3, 3\)'),
    (np.full((3, 3), 80.0), 'within 50 m/s'),
    (np.full((3, 3), np.inf), 'finite'),
])
def test_impossible_gravity_is_refused(bad, message):
    with pytest.raises(MapError, match=message):
        Tile(SU, DOFS, [0, 0, 0], np.zeros((3, 3)), gravity=bad)


@pytest.mark.parametrize('bad, message', [
    (np.zeros((3, 2, 3)), r'jacobian has shape \(3, 2, 3\), expected \(3, 3, 3\)'),
    (jacobian() * 1e4, 'within 10 m/rad'),
    (np.full((3, 3, 3), np.nan), 'finite'),
])
def test_an_impossible_jacobian_is_refused(bad, message):
    with pytest.raises(MapError, match=message):
        Tile(SU, DOFS, [0, 0, 0], np.zeros((3, 3)), jacobian=bad)


def line_map(jacobians=True):
    """Return tiles at q = 0, 1, 2, 3 of one joint: lateral weight 0.1 q, Jacobian 0.01 q."""
    smmap = SensoryMotorMap()
    for q in range(4):
        smmap.add(Tile([1], ['j'], [float(q)], [[0.1 * q]],
                       jacobian=np.full((1, 3, 1), 0.01 * q) if jacobians or q else None))
    return smmap


def test_a_blend_on_a_tile_is_that_tile_and_between_tiles_leans_to_the_nearer():
    smmap = line_map()
    on = smmap.blend({'j': 2.0}, 2)
    assert on.indices[0] == 2 and on.weights[0] == 1.0 and on.lateral[0, 0] == pytest.approx(0.2)
    near_one = smmap.blend({'j': 1.2}, 2)
    assert near_one.indices == [1, 2]
    assert near_one.weights[0] > near_one.weights[1] > 0.0
    assert sum(near_one.weights) == pytest.approx(1.0)
    assert 0.1 < near_one.lateral[0, 0] < 0.15
    assert near_one.jacobian[0, 0, 0] == pytest.approx(0.1 * near_one.lateral[0, 0])


def test_the_blended_table_never_jumps_where_the_nearest_tile_changes():
    """The nearest tile alone jumps from 0.1 to 0.2 at q = 1.5; the blend goes smoothly."""
    smmap = line_map()
    q = np.linspace(0.05, 2.95, 2901)     # steps of 1 mrad, across every change of set
    blended = np.array([smmap.blend({'j': x}, 2).lateral[0, 0] for x in q])
    nearest = np.array([smmap.nearest({'j': x})[1].lateral[0, 0] for x in q])
    assert np.max(np.abs(np.diff(nearest))) == pytest.approx(0.1)
    assert np.max(np.abs(np.diff(blended))) < 0.002
    # and with k = 3: the third tile comes in at weight 0 too
    blended3 = np.array([smmap.blend({'j': x}, 3).lateral[0, 0] for x in q])
    assert np.max(np.abs(np.diff(blended3))) < 0.002


def test_a_blend_has_jacobians_only_when_every_tile_in_it_has():
    smmap = line_map(jacobians=False)      # tile 0 has none
    assert smmap.blend({'j': 0.3}, 2).jacobian is None
    assert smmap.blend({'j': 2.3}, 2).jacobian is not None
    assert SensoryMotorMap().blend({'j': 0.0}, 2) is None
    with pytest.raises(MapError, match='lacks the map joints'):
        smmap.blend({'k': 0.0}, 2)
