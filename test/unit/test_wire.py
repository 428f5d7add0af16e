"""The formats of wire/: the explorer's progress lines and the tile's texts on the graph."""

import numpy as np
import pytest
from skin_reflex.core.smmap import Tile
from skin_reflex.wire import progress
from skin_reflex.wire.tile_message import (parse_tile_info, parse_tile_result, tile_from_yaml,
                                           tile_identity, tile_info_text, tile_result_text,
                                           tile_to_yaml, TileRefused)


def test_the_progress_lines_are_read_back_as_written():
    line = progress.dof_line('pose 2/3', 3, 7, 'lbr_iiwa_joint_4', attempt=1)
    assert line == 'pose 2/3: dof 4/7 lbr_iiwa_joint_4 (retry 1)'
    assert progress.parse_line(line) == progress.DofLine('pose 2/3', 4, 7, 'lbr_iiwa_joint_4',
                                                         1)
    assert progress.parse_line(progress.aborted_line('why')) == 'aborted'
    assert progress.parse_line(progress.moving_line(1, 2)) is None
    assert progress.parse_line(progress.all_dofs_line('pose', 7)) is None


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
