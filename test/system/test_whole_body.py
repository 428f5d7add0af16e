"""
A whole-body skin over DDS: 1260 units in 4 section datagrams a millisecond, one reflex path.

kuka_sim stands in for the whole body (``whole_body_units``: the URDF's 15 units and 1245
synthetic ones riding on them, ``sim.whole_body``) and sends version 2 datagrams, four
sections to one port; ``reflex_path``, the launch's default layout, takes them; the map
server gives one tile of 1260 units. A touch of a synthetic unit is commanded: the unit
(its twin, unit 11) evades along its normal.
"""

from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from skin_reflex.core.compare import ideal_lateral
from skin_reflex.core.robot_model import RobotModel
from skin_reflex.core.smmap import SensoryMotorMap, Tile
from skin_reflex.demo.trials import TouchTrials
from skin_reflex.ros import messages
from skin_reflex.ros.messages import datagram_counters
from skin_reflex.wire import mixer_status
from std_msgs.msg import Float32MultiArray, String

pytestmark = pytest.mark.sim

URDF = Path(__file__).resolve().parents[2] / 'urdf' / 'kuka_lbr_skin.urdf'
POSE = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])
UNITS = 1260
SECTIONS = 4
# synthetic unit 26 rides on the URDF's 11th unit (row 10): (26 - 16) % 15 == 10
TOUCHED, TWIN = 26, 11


def whole_body_map(path):
    """One tile at POSE: the URDF units' ideal weights, each synthetic unit its twin's."""
    truth = RobotModel(URDF.read_text())
    jacobian, _ = truth.unit_readings(truth.joint_names, POSE)
    lateral = np.array([ideal_lateral(c) for c in jacobian])
    twins = np.arange(UNITS - 15) % 15
    smmap = SensoryMotorMap()
    smmap.add(Tile(tuple(range(1, UNITS + 1)), truth.joint_names, POSE,
                   np.vstack([lateral, lateral[twins]]), method='regression'))
    smmap.save(path)
    return str(path)


@pytest.fixture(scope='module')
def whole_body(graph, domain_id, tmp_path_factory):
    bringup, client = graph
    port = 42000 + domain_id
    map_file = whole_body_map(tmp_path_factory.mktemp('map') / 'map.yaml')
    bringup.start('kuka_sim', skin_port=port, initial_positions=POSE.tolist(),
                  whole_body_units=UNITS, skin_sections=SECTIONS)
    bringup.start('reflex_path', listen_port=port, reaction='lateral_eq8')
    bringup.start('map_server', map_file=map_file, tile_source='explored')
    client.subscribe(DiagnosticArray, messages.DIAGNOSTICS)
    client.subscribe(Float32MultiArray, messages.SKIN_PROXIMITY, messages.RELIABLE)
    trials = TouchTrials(client, list(range(1, UNITS + 1)))
    trials.wait_ready()
    client.wait(lambda: f'{UNITS} skin units' in bringup.nodes['reflex_path'].output(), 60.0,
                'the mixer to know the units')
    # the map server's tile, and the mixer holding it: its status no longer says "no tile"
    # (a touch before it, on a busy machine, moved nothing)
    client.subscribe(String, messages.ACTIVE_TILE_INFO, messages.LATCHED)
    client.subscribe(String, '/reflex_mixer/status', messages.LATCHED)
    client.wait_for_message(messages.ACTIVE_TILE_INFO, 60.0)
    client.wait(lambda: '/reflex_mixer/status' in client.latest and 'no tile' not in
                mixer_status.why_still(client.latest['/reflex_mixer/status'].data), 60.0,
                'the mixer to hold the tile')
    return bringup, client, trials


def test_the_sim_sends_four_sections_and_the_bridge_makes_whole_frames_of_them(whole_body):
    bringup, client, _ = whole_body
    assert 'skin datagrams to 127.0.0.1 port' in bringup.nodes['kuka_sim'].output()
    assert '(version 2, 4 sections)' in bringup.nodes['kuka_sim'].output()
    frame = client.wait_for_message(messages.SKIN_PROXIMITY, 10.0)
    assert len(frame.data) == UNITS

    def counters():
        latest = client.latest.get(messages.DIAGNOSTICS)
        return {} if latest is None else datagram_counters(latest).get('skin_bridge', {})
    client.wait(lambda: counters().get('section_datagrams', 0) > 4 * 500, 30.0,
                "the bridge's counters of section datagrams")
    counters = counters()
    # counted in unit samples: each section datagram is its 315 units' samples
    assert counters['accepted'] + counters['discovery'] >= 315 * counters['section_datagrams'] \
        * 0.9
    assert counters['checksum'] == counters['count'] == counters['other_section'] == 0


def test_a_touch_of_a_synthetic_unit_is_commanded_and_it_evades(whole_body):
    bringup, client, trials = whole_body
    moved = trials.touch([TOUCHED], duration_s=0.3)[TOUCHED]
    assert moved * 1000.0 < -1.0, moved
    # it rides on its twin: where unit 11 is, and the way it faces
    poses = trials.poses()
    np.testing.assert_array_equal(poses[TOUCHED - 1], poses[TWIN - 1])
    bringup.check_alive()
