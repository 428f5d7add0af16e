"""The formats of wire/: the explorer's progress lines, the tile's texts, the YAML reader."""

import math

import numpy as np
import pytest
from skin_reflex.core.smmap import SensoryMotorMap, Tile
from skin_reflex.wire import mixer_status, progress, yaml_text
from skin_reflex.wire.tile_message import (info_distance, parse_tile_info, parse_tile_result,
                                           tile_from_yaml, tile_identity, tile_info_text,
                                           tile_result_text, tile_to_yaml, TileInfoTexts,
                                           TileRefused)


def test_the_progress_lines_are_read_back_as_written():
    line = progress.dof_line('pose 2/3', 3, 7, 'lbr_iiwa_joint_4', attempt=1)
    assert line == 'pose 2/3: dof 4/7 lbr_iiwa_joint_4 (retry 1)'
    assert progress.parse_line(line) == progress.DofLine('pose 2/3', 4, 7, 'lbr_iiwa_joint_4',
                                                         1)
    assert progress.parse_line(progress.aborted_line('why')) == 'aborted'
    assert progress.parse_line(progress.moving_line(1, 2)) is None
    assert progress.parse_line(progress.all_dofs_line('pose', 7)) is None


def test_a_recorded_line_names_its_pattern_and_the_first_frame_by_its_float32_values():
    rng = np.random.default_rng(3)
    frames = rng.normal(0.0, 9.81, (1500, 15, 3)).astype(np.float32)
    line = progress.recorded_line(progress.dof_line('pose', 2, 7, 'lbr_iiwa_joint_3'), frames)
    parsed = progress.parse_line(line)
    assert parsed == progress.RecordedLine(progress.DofLine('pose', 3, 7, 'lbr_iiwa_joint_3'),
                                           1500, progress.frame_digest(frames[0]))
    # the same values in float64 (as a reader of the topic holds them): the same digest
    assert progress.frame_digest(frames[0].astype(np.float64)) == parsed.digest
    assert progress.frame_digest(frames[1]) != parsed.digest
    # a simultaneous pattern's record: no joint of its own
    line = progress.recorded_line(progress.all_dofs_line('pose', 7), frames)
    assert progress.parse_line(line).of is None


def test_a_tile_goes_through_its_message_whole():
    tile = Tile([1, 2], ['a', 'b'], [0.1, 0.2], [[0.5, -0.5], [0.25, 0.0]], 1.5,
                method='regression', jacobian=np.ones((2, 3, 2)) * 0.01)
    request_id, back = tile_from_yaml(tile_to_yaml(tile, 'r1'))
    assert request_id == 'r1' and back.su_ids == tile.su_ids and back.method == 'regression'
    np.testing.assert_array_equal(back.lateral, tile.lateral)
    np.testing.assert_array_equal(back.jacobian, tile.jacobian)
    with pytest.raises(TileRefused, match=r"lacks \['lateral'\]") as refused:
        tile_from_yaml('{id: r2, su_ids: [1], dof_names: [a], pose: [0.0]}')
    assert refused.value.request_id == 'r2'


def test_a_tile_result_and_a_tile_info_are_read_back_and_checked():
    assert parse_tile_result(tile_result_text('r1', True, 'stored tile 0')) == {
        'id': 'r1', 'stored': True, 'message': 'stored tile 0'}
    tile = Tile([1, 2], ['a', 'b'], [0.1, 0.2], [[0.5, -0.5], [0.25, 0.0]])
    info = parse_tile_info(tile_info_text(0, 0.25, tile, [1, 2], ['a', 'b'], 1, tile.lateral,
                                          None))
    assert info['distance'] == 0.25 and info['su_ids'] == [1, 2] and info['pose'] == {
        'a': 0.1, 'b': 0.2}
    # the arrays it goes with: their digests as a Float32MultiArray carries them
    assert info['table_crc32'] == tile_identity(tile.lateral.astype(np.float32))['table_crc32']
    assert info['table_crc32'] != tile_identity(-tile.lateral)['table_crc32']
    assert info['jacobian'] is False and info['jacobian_crc32'] is None
    with pytest.raises(ValueError, match='distance nan is not a distance'):
        parse_tile_info('{index: 0, distance: .nan, su_ids: [1], dof_names: [a], '
                        'table_crc32: 1}')
    with pytest.raises(ValueError, match="lacks or mistypes 'table_crc32'"):
        parse_tile_info('{index: 0, distance: 0.0, su_ids: [1], dof_names: [a]}')
    with pytest.raises(ValueError, match='lacks or mistypes'):
        parse_tile_info('[1, 2]')


def test_the_info_texts_of_a_publisher_are_tile_info_texts_and_a_repeat_is_not_rewritten():
    tile = Tile([1, 2], ['a', 'b'], [0.1, 0.2], [[0.5, -0.5], [0.25, 0.0]])
    other = Tile([1, 2], ['a', 'b'], [0.1, 0.2], [[0.5, -0.5], [0.25, 0.5]])
    texts = TileInfoTexts()
    first = texts.text(0, 0.25, tile, [1, 2], ['a', 'b'], 2, tile.lateral, None)
    assert first == tile_info_text(0, 0.25, tile, [1, 2], ['a', 'b'], 2, tile.lateral, None)
    # the arm at rest on its tile: the text of the period before, itself
    assert texts.text(0, 0.25, tile, [1, 2], ['a', 'b'], 2, tile.lateral, None) is first
    # anything of the info changed: its own text
    for args, extra in (((0, 0.26, tile, [1, 2], ['a', 'b'], 2, tile.lateral, None), {}),
                        ((0, 0.25, other, [1, 2], ['a', 'b'], 2, other.lateral, None), {}),
                        ((0, 0.25, tile, [1, 2], ['a', 'b'], 2, tile.lateral, None),
                         {'source': 'explored'}),
                        ((0, 0.25, tile, [1, 2], ['a', 'b'], 2, tile.lateral,
                          np.zeros((2, 3, 2))), {})):
        text = texts.text(*args, **extra)
        assert text == tile_info_text(*args, **extra) and text != first
    assert parse_tile_info(texts.text(0, 0.25, tile, [1, 2], ['a', 'b'], 2, tile.lateral,
                                      None))['distance'] == 0.25
    # an arm at rest: its distance differs in the last bits (as read in the sim), the
    # text does not
    at_rest = texts.text(0, 3.821854272169497e-06, tile, [1, 2], ['a', 'b'], 2, tile.lateral,
                         None)
    assert texts.text(0, 3.821854272169496e-06, tile, [1, 2], ['a', 'b'], 2, tile.lateral,
                      None) is at_rest
    assert parse_tile_info(at_rest)['distance'] == 3.82185427217e-06
    assert info_distance(0.0) == 0.0 and info_distance(1e-17) == 1e-17
    assert info_distance(math.inf) == math.inf and math.isnan(info_distance(math.nan))


def a_whole_body_tile(n_units=1260):
    rng = np.random.default_rng(3)
    return Tile(tuple(range(1, n_units + 1)), tuple(f'joint_{k}' for k in range(7)),
                rng.uniform(-2.0, 2.0, 7), rng.uniform(-1.0, 1.0, (n_units, 7)),
                method='regression', jacobian=rng.normal(0.0, 0.1, (n_units, 3, 7)))


def with_each_yaml(monkeypatch, work):
    """Return [work() with libyaml, work() with PyYAML alone]: a result, or why it failed."""
    results = []
    for libyaml in (True, False):
        monkeypatch.setattr(yaml_text, 'LIBYAML', libyaml)
        try:
            results.append(work())
        except ValueError as err:
            # the reason, not libyaml's and PyYAML's wording of where the YAML broke
            results.append(('refused', str(err).split(':')[0]))
    return results


@pytest.mark.skipif(not yaml_text.LIBYAML, reason='PyYAML without libyaml: one reader only')
def test_libyaml_reads_and_refuses_every_text_as_pyyaml_alone_does(monkeypatch):
    tile = a_whole_body_tile()
    smmap = SensoryMotorMap()
    smmap.add(a_whole_body_tile(100))
    laughs = ('a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n' + ''.join(
        f'{chr(98 + k)}: &{chr(98 + k)} [' + ','.join([f'*{chr(97 + k)}'] * 9) + ']\n'
        for k in range(8)))
    texts = [
        smmap_text := yaml_text.dump_yaml_text(smmap.to_dict(), sort_keys=False,
                                               default_flow_style=None),
        tile_info_text(3, 0.0123, tile, tile.su_ids, tile.dof_names, 4, tile.lateral,
                       tile.jacobian, source='explored', blend=[{'index': 3, 'weight': 0.5}]),
        tile_to_yaml(tile, 'r1'), '', '# nothing', 'a: 1\na: 2',
        'x: [1, 2.5, .nan, -.inf, ~, yes]',
        "{'quoted [': \"[[[\", b: 'it''s'}", laughs, 'a: &x [1]\nb: *x\n',
        '- ' * 17 + '1', '- ' * 16 + '1', '[' * 17 + ']' * 17, 'a: [1, 2',
        smmap_text[:len(smmap_text) // 2], 'a: 1\n---\nb: 2\n',
        'x: !!python/object/apply:os.system [ls]', 'a: 1\n\tb: 2', 'a: b: c', '\u00ff: \u2603']
    for text in texts:
        read, alone = with_each_yaml(monkeypatch,
                                     lambda: yaml_text.load_yaml_text(text, 'the text'))
        assert read == alone, text[:80]
    assert with_each_yaml(monkeypatch, lambda: yaml_text.load_yaml_text(
        laughs, 'the text'))[0] == ('refused', 'the text uses YAML aliases (*a), which are '
                                    'not accepted here')
    assert with_each_yaml(monkeypatch, lambda: parse_tile_info(texts[1]))[0]['su_ids'] == list(
        tile.su_ids)


@pytest.mark.skipif(not yaml_text.LIBYAML, reason='PyYAML without libyaml: one writer only')
def test_libyaml_writes_the_text_pyyaml_alone_does(monkeypatch):
    tile = a_whole_body_tile(100)
    smmap = SensoryMotorMap()
    smmap.add(tile)
    for work in (lambda: yaml_text.dump_yaml_text(smmap.to_dict(), sort_keys=False,
                                                  default_flow_style=None),
                 lambda: tile_info_text(0, 1e-5, tile, tile.su_ids, tile.dof_names, 1,
                                        tile.lateral, tile.jacobian, source='explored'),
                 lambda: tile_to_yaml(tile, 'r1'),
                 lambda: tile_result_text('r1', False, 'tile refused: \u2603 "quoted"')):
        written, alone = with_each_yaml(monkeypatch, work)
        assert written == alone


def test_the_mixers_status_says_why_the_arm_is_held_and_a_hostile_one_says_nothing():
    text = mixer_status.status_text({'state': 'stopping', 'why': 'skin data stale',
                                     'joints': [], 'units': [3], 'task': 'stopped'})
    assert text.startswith('state: stopping\n')     # in the status's own order
    assert mixer_status.why_still(text) == 'stopping: skin data stale; the task stopped'
    assert mixer_status.why_still(mixer_status.status_text(
        {'state': 'reflex', 'why': '', 'task': 'passed'})) == 'reflex'
    # another publisher on the topic: a nest that ended PyYAML's composer in a
    # RecursionError, aliases, no mapping, no YAML
    for hostile in ('[' * 2000 + ']' * 2000, '- ' * 2000 + 'x', 'a: &x [1]\nb: *x',
                    '[state, why]', 'state: [', '\x00'):
        assert mixer_status.why_still(hostile) == ''
