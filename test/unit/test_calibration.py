"""The skin calibrates itself onto the robot's model: core.calibration, model_tile, the CLI."""

import json
from pathlib import Path

import numpy as np
import pytest
from skin_reflex.__main__ import main
from skin_reflex.core import calibration
from skin_reflex.core.calibration import CalibrationError
from skin_reflex.core.joint_names import JointNames
from skin_reflex.core.model_tile import SkinModel
from skin_reflex.core.robot_model import RobotModel
from skin_reflex.core.smmap import SensoryMotorMap, Tile
from skin_reflex.wire.skin_urdf import strip_skin, with_skin

pytestmark = pytest.mark.sim

URDF = Path(__file__).resolve().parents[2] / 'urdf' / 'kuka_lbr_skin.urdf'
TEXT = URDF.read_text()
TRUTH = RobotModel(TEXT)
NAMES = TRUTH.joint_names
FIRST_LINK = 'lbr_iiwa_link_1'
FAR_POSE = np.array([2.4, -1.7, 2.2, 1.8, -2.5, 1.6, 2.7])


def tiles_of(truth, poses, noise=0.0, seed=0):
    """Tiles as an ideal exploration gives them: each unit's Jacobian and rest gravity."""
    rng = np.random.default_rng(seed)
    tiles = []
    for pose in poses:
        jacobian, gravity = truth.unit_readings(NAMES, pose)
        jacobian = jacobian * (1.0 + noise * rng.standard_normal(jacobian.shape))
        tiles.append(Tile(truth.su_ids, NAMES, pose, np.zeros((len(truth.su_ids), 7)),
                          method='regression', jacobian=jacobian, gravity=gravity))
    return tiles


def three_poses(seed=3):
    return np.random.default_rng(seed).uniform(-1.5, 1.5, (3, 7))


def unit_truth(truth, pose):
    truth.set_pose(dict(zip(NAMES, pose)))
    return truth.unit_jacobians(NAMES)


def test_exact_jacobians_give_every_mount_exactly_up_to_what_is_unobservable():
    bare = RobotModel(strip_skin(TEXT)[0])
    mounts = calibration.calibrate(bare, tiles_of(TRUTH, three_poses()))
    errors = calibration.mount_errors(TRUTH, mounts)
    assert all(e['link_right'] for e in errors), errors
    for m, e in zip(mounts, errors):
        assert m.status == 'fitted' and m.residual < 1e-9, m
        if m.link == FIRST_LINK:
            # joint 1 is vertical: a turn about it and a shift along it change no reading
            assert m.unobservable == [f'a turn about [0.000 0.000 1.000] of {FIRST_LINK}',
                                      f'a shift along [0.000 0.000 1.000] of {FIRST_LINK}']
        else:
            assert m.unobservable == [], m
            assert e['position_mm'] < 1e-6 and e['normal_deg'] < 1e-4, e
    # the skin written out, modelled again, gives the true Jacobians far from every tile,
    # the first link's units too: what the data cannot see changes none of them
    skin = with_skin(strip_skin(TEXT)[0], calibration.mounts_for_urdf(mounts))
    model = SkinModel(skin, TRUTH.su_ids, NAMES)
    tile = model.tile(FAR_POSE)
    np.testing.assert_allclose(tile.jacobian, unit_truth(TRUTH, FAR_POSE), atol=1e-7)
    assert tile.method == 'skin_model'


def test_three_percent_noise_stays_within_the_targets():
    bare = RobotModel(strip_skin(TEXT)[0])
    mounts = calibration.calibrate(bare, tiles_of(TRUTH, three_poses(), noise=0.03))
    errors = calibration.mount_errors(TRUTH, mounts)
    assert all(e['link_right'] for e in errors), errors
    beyond_first = [e for e in errors if e['link'] != FIRST_LINK]
    assert max(e['normal_deg'] for e in beyond_first) < 2.0, errors
    assert max(e['position_mm'] for e in beyond_first) < 15.0, errors


def test_the_model_tile_is_the_rule_of_w_star_and_a_unit_left_out_has_a_zero_row():
    bare = strip_skin(TEXT)[0]
    truth_mounts = TRUTH.unit_mounts()
    kept = [(u, TRUTH.link_of(b), t, np.zeros(3)) for u, (b, t, _) in truth_mounts.items()
            if u != 11]
    model = SkinModel(with_skin(bare, kept), TRUTH.su_ids, NAMES)
    assert model.missing == [11]
    tile = model.tile(FAR_POSE)
    row = TRUTH.su_ids.index(11)
    assert not tile.lateral[row].any() and not tile.jacobian[row].any()
    c = tile.jacobian[row + 1]          # unit 12, on the last link: every joint moves it
    np.testing.assert_allclose(tile.lateral[row + 1], -c[2] / np.abs(c).sum(axis=0))


def test_a_unit_no_joint_moves_stays_on_the_base_and_one_that_fits_no_link_is_left_out():
    bare = strip_skin(TEXT)[0]
    mounts = [(u, TRUTH.link_of(b), t, np.zeros(3))
              for u, (b, t, _) in TRUTH.unit_mounts().items()]
    mounts.append((16, 'lbr_iiwa_link_0', [0.1, 0.0, 0.05], [0.3, 0.0, 0.0]))
    truth = RobotModel(with_skin(bare, mounts))
    tiles = tiles_of(truth, three_poses())
    # unit 17: columns no rigid mount gives (random at every pose)
    rng = np.random.default_rng(5)
    tiles = [Tile(t.su_ids + (17,), NAMES, t.pose, np.zeros((17, 7)), method='regression',
                  jacobian=np.concatenate([t.jacobian, rng.normal(0, 0.3, (1, 3, 7))]),
                  gravity=np.concatenate([t.gravity, [[0.0, 0.0, 9.81]]])) for t in tiles]
    found = {m.su_id: m for m in calibration.calibrate(RobotModel(bare), tiles)}
    assert found[16].status == 'base' and found[16].link == 'lbr_iiwa_link_0'
    assert 'position' in found[16].note and 'unknown' in found[16].note
    normal = found[16].rotation @ [0, 0, 1]
    np.testing.assert_allclose(normal, truth.unit_mounts()[16][2] @ [0, 0, 1], atol=1e-9)
    assert found[17].status == 'excluded' and 'no link fits it' in found[17].note
    assert all(found[u].status == 'fitted' for u in range(1, 16))
    urdf_mounts = calibration.mounts_for_urdf(found.values())
    assert 17 not in [m[0] for m in urdf_mounts] and 16 in [m[0] for m in urdf_mounts]


def test_a_map_without_gravity_or_jacobians_says_what_is_missing_and_what_gives_it():
    tiles = tiles_of(TRUTH, three_poses())
    tiles[1].gravity = None
    with pytest.raises(CalibrationError, match=r'tiles \[1\] .* no gravity.*map version 3'):
        calibration.calibrate(RobotModel(strip_skin(TEXT)[0]), tiles)


def test_joints_that_do_not_match_give_one_error_naming_both_sets():
    tiles = tiles_of(TRUTH, three_poses())
    smmap = SensoryMotorMap(TRUTH.su_ids, NAMES)
    for tile in tiles:
        smmap.add(tile)
    names = JointNames([f'{n}={n.replace("lbr_iiwa_", "")}' for n in NAMES])
    with pytest.raises(CalibrationError) as err:
        calibration.calibrate_robot(TEXT, smmap, names)
    assert 'joint_1' in str(err.value) and 'lbr_iiwa_joint_1' in str(err.value)


@pytest.fixture
def map_file(tmp_path):
    smmap = SensoryMotorMap(TRUTH.su_ids, NAMES)
    for tile in tiles_of(TRUTH, three_poses(), noise=0.01):
        smmap.add(tile)
    path = tmp_path / 'map.yaml'
    smmap.save(path)
    return path


def test_the_cli_writes_the_robot_with_its_skin_and_prints_each_mount(map_file, tmp_path,
                                                                      capsys):
    out = tmp_path / 'skin.urdf'
    assert main(['map', 'calibrate', '--robot', str(URDF), '--map', str(map_file),
                 '--out', str(out), '--json']) == 0
    printed = capsys.readouterr()
    assert 'su_ links ignored (units [1, 2, 3' in printed.err
    units = json.loads(printed.out)['units']
    assert [u['su_id'] for u in units] == list(TRUTH.su_ids)
    assert {'link', 'xyz', 'rpy', 'residual', 'unobservable'} <= set(units[0])
    written = RobotModel(out.read_text())
    assert written.su_ids == TRUTH.su_ids and written.joint_names == NAMES
    joint = [line for line in out.read_text().splitlines() if 'su_11_mount' in line]
    assert joint, 'the skin is written as su_<id> links on su_<id>_mount joints'


def test_the_cli_never_writes_over_its_inputs_and_says_what_is_wrong(map_file, capsys):
    before = map_file.read_text()
    assert main(['map', 'calibrate', '--robot', str(URDF), '--map', str(map_file),
                 '--out', str(map_file)]) == 2
    assert 'never written over' in capsys.readouterr().err
    assert map_file.read_text() == before
    assert main(['map', 'calibrate', '--robot', str(URDF), '--map',
                 str(map_file.with_name('none.yaml')), '--out',
                 str(map_file.with_name('o.urdf'))]) == 2
    assert 'error:' in capsys.readouterr().err
    assert not map_file.with_name('o.urdf').exists()


def test_an_exploration_in_the_sim_calibrates_within_the_targets():
    """Three poses explored on the sim with its noise (simultaneous), the shipped skin."""
    from skin_reflex.sim.in_process import InProcessExplorer
    lower, upper = TRUTH.limits(NAMES)
    poses = 0.5 * np.random.default_rng(4).uniform(lower, upper, (3, 7))
    explorer = InProcessExplorer(str(URDF))
    try:
        tiles = [explorer.simultaneous_tile(pose) for pose in poses]
    finally:
        explorer.close()
    assert list(tiles[0].su_ids) == TRUTH.su_ids and tiles[0].gravity is not None
    mounts = calibration.calibrate(RobotModel(strip_skin(TEXT)[0]), tiles)
    errors = calibration.mount_errors(TRUTH, mounts)
    assert all(e['link_right'] for e in errors), errors
    beyond_first = [e for e in errors if e['true_link'] != FIRST_LINK]
    assert max(e['normal_deg'] for e in beyond_first) < 2.0, errors
    assert max(e['position_mm'] for e in beyond_first) < 15.0, errors
    # far from the explored poses the model's tile is the URDF's within a few percent
    skin = with_skin(strip_skin(TEXT)[0], calibration.mounts_for_urdf(mounts))
    tile = SkinModel(skin, TRUTH.su_ids, NAMES).tile(FAR_POSE)
    truth = unit_truth(TRUTH, FAR_POSE)
    assert np.linalg.norm(tile.jacobian - truth) / np.linalg.norm(truth) < 0.05
