"""
Every file the package reads is untrusted (issue #34): wire/untrusted, the URDF's limits.

A FIFO, a device or a directory is one line, at once; a file too large, bytes that are
no text, a URDF too deep, with numbers that are none, too far or not finite, or more
joints than are modelled: one line, before any library sees it. Writes go only to a new
or regular file, never over what must be kept.
"""

import os
import stat
import time
import xml.etree.ElementTree as ElementTree

import numpy as np
import pytest
from skin_reflex.__main__ import main
from skin_reflex.core.robot_model import RobotModel, RobotModelError
from skin_reflex.core.smmap import SensoryMotorMap, Tile
from skin_reflex.ros.paths import default_urdf
from skin_reflex.sim.urdf_mutations import _chain, mutate, MUTATIONS
from skin_reflex.wire.atomic import write_text
from skin_reflex.wire.skin_urdf import parse, SkinUrdfError, strip_skin, with_skin
from skin_reflex.wire.untrusted import read_text

URDF_TEXT = open(default_urdf(), encoding='utf-8').read()


def test_a_fifo_a_device_and_a_directory_are_refused_at_once(tmp_path):
    fifo = tmp_path / 'robot.urdf'
    os.mkfifo(fifo)
    start = time.monotonic()
    for path, kind in ((fifo, 'a FIFO'), ('/dev/zero', 'a character device'),
                       (tmp_path, 'a directory')):
        with pytest.raises(ValueError, match=f'is {kind}, not a regular file: not read'):
            read_text(str(path), 'robot_urdf')
    assert time.monotonic() - start < 5.0      # no wait for a writer, no endless read
    with pytest.raises(ValueError, match='cannot read robot_urdf .*No such file'):
        read_text(str(tmp_path / 'none.urdf'), 'robot_urdf')


def test_a_file_too_large_and_bytes_that_are_no_text_are_refused(tmp_path):
    path = tmp_path / 'big.urdf'
    path.write_bytes(b' ' * 2000)
    with pytest.raises(ValueError, match='is 2000 bytes, more than the 1000 allowed'):
        read_text(str(path), 'the skin model', max_bytes=1000)
    path.write_bytes(b'<robot name="\xff"/>')
    with pytest.raises(ValueError, match='is not utf-8 text'):
        read_text(str(path), 'the skin model')
    path.write_bytes('<?xml version="1.0" encoding="ISO-8859-1"?><robot name="\u00e9"/>'
                     .encode('latin-1'))
    assert 'name="\u00e9"' in read_text(str(path), 'the skin model')
    path.write_bytes(b'<?xml version="1.0" encoding="klingon"?><robot/>')
    with pytest.raises(ValueError, match="declares the encoding 'klingon'"):
        read_text(str(path), 'the skin model')


@pytest.mark.parametrize('change, message', [
    (lambda t: t.replace('<robot name="kuka_lbr_skin">', '<robot name="kuka_lbr_skin">'
                         + '<a>' * 1000 + '</a>' * 1000), 'nests deeper than 100'),
    (lambda t: t.replace('xyz="0 0 0.1575"', 'xyz="0 0 1e308"', 1), 'farther than 100 m'),
    (lambda t: t.replace('xyz="0 0 0.1575"', 'xyz="0 0 nan"', 1), 'is not finite'),
    (lambda t: t.replace('xyz="0 0 0.1575"', 'xyz="0 zero 0"', 1), 'is not a number'),
])
def test_a_urdf_beyond_the_limits_is_refused_before_any_library(change, message):
    text = change(URDF_TEXT)
    assert text != URDF_TEXT
    with pytest.raises(SkinUrdfError, match=message):
        parse(text, 'robot_urdf')
    with pytest.raises(RobotModelError, match=message):
        RobotModel(text, 'robot_urdf')


@pytest.mark.parametrize('count, moving, message', [
    (5000, True, '5007 moving joints, more than the 200'),
    (1100, False, 'a chain of more than 1000 links')])
def test_more_joints_or_a_longer_chain_than_are_modelled_is_refused(count, moving, message):
    root = ElementTree.fromstring(URDF_TEXT)
    _chain(root, count, moving)
    with pytest.raises(SkinUrdfError, match=message):
        parse(ElementTree.tostring(root, encoding='unicode'), 'robot_urdf')


def test_a_mount_name_the_robot_uses_already_is_refused():
    bare, _ = strip_skin(URDF_TEXT)
    clash = bare.replace('</robot>', '<link name="tool"/><joint name="su_11_mount" '
                         'type="fixed"><parent link="lbr_iiwa_link_7"/><child link="tool"/>'
                         '</joint></robot>')
    with pytest.raises(SkinUrdfError, match='has a joint su_11_mount of its own'):
        with_skin(clash, [(11, 'lbr_iiwa_link_7', (0, 0, 0), (0, 0, 0))])


def test_an_atomic_write_never_replaces_a_device_a_fifo_or_what_must_be_kept(tmp_path):
    device = tmp_path / 'full'
    os.mknod(device, stat.S_IFCHR | 0o666, os.makedev(1, 7))    # /dev/full's (root: CI)
    fifo = tmp_path / 'fifo'
    os.mkfifo(fifo)
    for path, kind in ((device, 'a character device'), (fifo, 'a FIFO'),
                       (tmp_path, 'a directory')):
        with pytest.raises(OSError, match=f'is {kind}, not a regular file: not written over'):
            write_text(path, 'x')
    assert stat.S_ISCHR(os.stat(device).st_mode) and stat.S_ISFIFO(os.stat(fifo).st_mode)
    kept = tmp_path / 'map.yaml'
    kept.write_text('the map')
    link = tmp_path / 'also_map.yaml'
    link.symlink_to(kept)
    for path in (kept, link):
        with pytest.raises(OSError, match='is the map file: never written over'):
            write_text(path, 'a URDF', keep=((str(kept), 'the map file'),))
    assert kept.read_text() == 'the map'


def a_map(path):
    truth = RobotModel(URDF_TEXT)
    smmap = SensoryMotorMap()
    for pose in ([0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0], [0.3, 0.7, 0.2, -1.0, 0.1, 0.7, 0.2]):
        jacobian, rest = truth.unit_readings(truth.joint_names, pose)
        smmap.add(Tile(truth.su_ids, truth.joint_names, pose, np.zeros((15, 7)),
                       method='regression', jacobian=jacobian, gravity=rest))
    smmap.save(path)
    return path


def test_map_calibrate_onto_a_device_node_is_refused_and_the_device_kept(tmp_path, capsys):
    device = tmp_path / 'skin.urdf'
    os.mknod(device, stat.S_IFCHR | 0o666, os.makedev(1, 3))    # /dev/null's
    code = main(['map', 'calibrate', '--robot', str(default_urdf()), '--map',
                 str(a_map(tmp_path / 'map.yaml')), '--out', str(device)])
    assert code == 2
    assert 'is a character device, not a regular file' in capsys.readouterr().err
    assert stat.S_ISCHR(os.stat(device).st_mode)


def test_fuzzed_robot_urdfs_give_map_calibrate_a_valid_output_or_one_error_line(
        tmp_path, capsys):
    """
    A structure-aware fuzzer (sim.urdf_mutations) against the CLI.

    Each mutated robot URDF gives exit 0 and a skin URDF the kinematics loads, or exit 2
    and one line: never a traceback, a crash or a hang.
    """
    map_file = str(a_map(tmp_path / 'map.yaml'))
    rng = np.random.default_rng(7)
    robot, out = tmp_path / 'robot.urdf', tmp_path / 'skin.urdf'
    outcomes = {}
    for n in range(2 * len(MUTATIONS)):
        kind, data = mutate(URDF_TEXT, rng, MUTATIONS[n % len(MUTATIONS)])
        robot.write_bytes(data)
        if out.exists():
            out.unlink()
        code = main(['map', 'calibrate', '--robot', str(robot), '--map', map_file,
                     '--out', str(out)])
        err = capsys.readouterr().err.strip().splitlines()
        assert code in (0, 2), (kind, code, err)
        if code == 0:
            assert RobotModel(out.read_text()).su_ids, kind
        else:
            errors = [line for line in err if line.startswith('error:')]
            assert len(errors) == 1 and not out.exists(), (kind, err)
        outcomes.setdefault(kind, set()).add(code)
    assert set().union(*outcomes.values()) == {0, 2}, outcomes
