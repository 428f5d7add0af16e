"""
``map rebuild``'s search of a bag (clients/map_rebuild.py), on messages made here.

The whole rebuild of a recorded exploration, with the real nodes and recorder, is
test/system/test_map_rebuild_and_replay.py; here the explorer's lines and frames are
written by the test, so that every order of them can be asked for.
"""

import numpy as np
from skin_reflex.clients import map_rebuild
from skin_reflex.ros import messages
from skin_reflex.wire.progress import aborted_line, dof_line, frame_digest, recorded_line

RNG = np.random.default_rng(5)
FRAMES = RNG.normal(0.0, 9.81, (40, 3, 3)).astype(np.float32)


def test_each_joint_keeps_the_first_frame_of_its_last_attempts_record():
    lines = [dof_line('pose', 0, 2, 'a'), recorded_line(dof_line('pose', 0, 2, 'a'), FRAMES),
             # played again (its record refused): the record of the retry, whose line is
             # lost here, is not the first one's
             dof_line('pose', 0, 2, 'a', attempt=1),
             dof_line('pose', 1, 2, 'b'), recorded_line(dof_line('pose', 1, 2, 'b'),
                                                        FRAMES[7:])]
    exploration, = map_rebuild.find_explorations([(k, line) for k, line in enumerate(lines)])
    assert exploration.joints == ['a', 'b']
    assert exploration.first_frame == {'b': frame_digest(FRAMES[7])}
    # a record line of another exploration's joint, or after an abort, names nothing
    lines = [dof_line('pose', 0, 2, 'a'), recorded_line(dof_line('pose', 0, 3, 'a'), FRAMES),
             aborted_line('touched'), recorded_line(dof_line('pose', 1, 2, 'b'), FRAMES)]
    exploration, = map_rebuild.find_explorations([(k, line) for k, line in enumerate(lines)])
    assert exploration.first_frame == {} and exploration.aborted


def test_a_records_first_frame_is_found_nearest_to_where_its_line_falls():
    layout = messages.skin_frame_layout(3, ('unit', 'axis'))
    reader = messages.SkinFrameReader(3)
    # the same frame twice (a skin that stood still), and one that does not fit
    frames = np.concatenate([FRAMES, FRAMES[5:6]])
    accel = [(k, layout.encode(data=frame.reshape(-1))) for k, frame in enumerate(frames)]
    accel.insert(20, (20, b'\x00\x01\x00\x00 not a frame'))
    digest = frame_digest(FRAMES[5])
    assert map_rebuild.find_frame(accel, reader, 8, digest) == 5
    assert map_rebuild.find_frame(accel, reader, 38, digest) == 41
    assert map_rebuild.find_frame(accel, reader, 8, None) is None
    assert map_rebuild.find_frame(accel, reader, 8, digest ^ 1) is None
