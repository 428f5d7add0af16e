"""
At rest, the arm rests: random touch scripts on the mixer alone (core/mixer.py), no ROS.

Thousands of scripts (``sim.random_touches``: proximity, warm and cold hands, taps, on
any units, overlapping) are played at once on a skin of one block of 15 units per
script, fed to one ``Mixer`` at the bridge's rates: proximity and accelerometer frames
every millisecond, temperature every 100. The units' readings come from the sim's own
models (``sim.skin``: ticks of a distance, the thermal model, the tap) with its noise.

The property: once a script's last touch has ended and every unit of it reads its
normal again (proximity below the threshold, no tap, the temperature within 1 K of
what it read before), eq. 7 gives no unit of it a reaction from 2 s on, so eq. 8 and
normal_dls command nothing; and the commands are zero once every script is at rest.
"""

import numpy as np
import pytest
from skin_reflex.core.joint_names import JointNames
from skin_reflex.core.mixer import Mixer, MODALITIES
from skin_reflex.sim.random_touches import AMBIENT_C, random_touch_script
from skin_reflex.sim.skin import (distance_to_ticks, TAP_AMPLITUDE_M_S2, TAP_DURATION_S,
                                  tap_vibration, unit_temperatures, WARMING_RANGE_M)
from skin_reflex.wire.tile_message import tile_identity
from test_mixer import DEFAULTS, Lines, Settings, wide_limits

pytestmark = pytest.mark.sim

SU_IDS = list(range(1, 16))      # the default robot's skin
JOINTS = [f'j{k}' for k in range(1, 8)]
FRAME_S, TEMPERATURE_EVERY = 0.001, 100   # the bridge's rates (temperature_decimation)
AT_REST_S = 2.0                  # from normal readings to no reaction
NORMAL_K = 1.0                   # a temperature within this of the one before is normal
NOISE = {'ticks': 2.0, 'accel': 0.05, 'temperature': 0.02}   # the sim's defaults


class ScriptedSkin:
    """The readings of a block of units per script, as the sim's skin gives them."""

    def __init__(self, scripts, rng):
        n = len(scripts) * len(SU_IDS)
        self.rng = rng
        self.bank = rng.standard_normal(1 << 20)   # noise, taken in slices
        row = {u: i for i, u in enumerate(SU_IDS)}
        # every hand or tap of every script on each of its units, by start
        starts = [(e.at_s, s * len(SU_IDS) + row[u], e) for s, script in enumerate(scripts)
                  for e in script for u in e.units]
        self.pending = sorted(starts, key=lambda item: item[0])
        self.distance_m = np.full(n, np.inf)
        self.hand_c = np.full(n, np.nan)
        self.until_s = np.full(n, np.inf)
        self.tap_s = np.full(n, np.nan)
        self.temperature_c = np.full(n, AMBIENT_C)
        self.gravity = np.tile([0.0, 0.0, 9.81], (n, 1))
        self.ticks = distance_to_ticks(self.distance_m)
        self.tapped = np.zeros(n, dtype=bool)

    def noise(self, shape, scale):
        size = int(np.prod(shape))
        start = int(self.rng.integers(len(self.bank) - size))
        return self.bank[start:start + size].reshape(shape) * scale

    def step(self, t):
        """Start and end the hands and taps due at t (a touch replaces a unit's hand)."""
        changed = False
        while self.pending and self.pending[0][0] <= t:
            _, r, event = self.pending.pop(0)
            if event.tap:
                self.tap_s[r] = t
            else:
                self.distance_m[r] = event.distance_mm / 1000.0
                self.hand_c[r] = event.temperature_c
                self.until_s[r] = event.at_s + event.duration_s
            changed = True
        gone = self.until_s <= t
        if gone.any():
            self.distance_m[gone], self.hand_c[gone], self.until_s[gone] = np.inf, np.nan, np.inf
            changed = True
        if changed:
            self.ticks = distance_to_ticks(self.distance_m)
        self.tapped = (t - self.tap_s) <= TAP_DURATION_S

    def proximity(self):
        return self.ticks + self.noise(self.ticks.shape, NOISE['ticks'])

    def accel(self, t):
        accel = self.gravity + self.noise(self.gravity.shape, NOISE['accel'])
        if self.tapped.any():
            accel[self.tapped, 2] += tap_vibration(t - self.tap_s[self.tapped],
                                                   TAP_AMPLITUDE_M_S2, TAP_DURATION_S)
        return accel

    def temperature(self, dt_s):
        warming = np.where(self.distance_m < WARMING_RANGE_M, self.hand_c, np.nan)
        self.temperature_c = unit_temperatures(self.temperature_c, AMBIENT_C, warming, dt_s)
        return self.temperature_c + self.noise(self.temperature_c.shape, NOISE['temperature'])

    def normal(self, threshold_ticks):
        """Return, per unit, whether it reads its normal now (noise-free)."""
        return ((self.ticks <= threshold_ticks) & ~self.tapped
                & (np.abs(self.temperature_c - AMBIENT_C) <= NORMAL_K))


def batch_mixer(n_scripts, reaction, rng):
    """Return a mixer of one 15-unit block per script, with a random tile and Jacobians."""
    settings = Settings(DEFAULTS, reaction=reaction)
    n = n_scripts * len(SU_IDS)
    mixer = Mixer(settings, MODALITIES, {m: [0.4] for m in MODALITIES}, JOINTS, JointNames(),
                  Lines())
    mixer.limits_for = wide_limits
    su_ids = list(range(1, n + 1))
    mixer.set_units(su_ids, [''], 0.0)
    tile = rng.uniform(-1.0, 1.0, (n, len(JOINTS)))
    jacobian = rng.uniform(-0.5, 0.5, (n, 3, len(JOINTS))) if reaction == 'normal_dls' \
        else None
    mixer.set_tile_info({'index': 0, 'distance': 0.0, 'su_ids': su_ids, 'dof_names': JOINTS,
                         'jacobian': jacobian is not None,
                         **tile_identity(tile, jacobian)}, 0.0)
    return mixer, tile, jacobian


def play(n_scripts, length_s, reaction, seed, max_duration_s=60.0):
    """
    Play n_scripts random scripts at once; return what the property needs to be judged.

    Per script: when it came to rest (its last touch over and every unit normal), and
    when a unit of it last reacted (-inf: never); the largest command once all rested,
    and how many frames reacted while a unit was held touched.
    """
    rng = np.random.default_rng(seed)
    scripts = [random_touch_script(rng, SU_IDS, float(rng.uniform(1.0, length_s)),
                                   max_duration_s=max_duration_s) for _ in range(n_scripts)]
    last_end = np.array([max(e.at_s + (TAP_DURATION_S if e.tap else e.duration_s)
                             for e in script) for script in scripts])
    skin = ScriptedSkin(scripts, rng)
    mixer, tile, jacobian = batch_mixer(n_scripts, reaction, rng)
    threshold = mixer.settings.proximity_threshold_ticks
    rest_s = np.full(n_scripts, np.inf)
    reacted_s = np.full(n_scripts, -np.inf)
    tail_command = 0.0
    touched_frames = unmoved = 0
    ones = np.ones(len(SU_IDS))
    t, k = 0.0, 0
    while True:
        t = k * FRAME_S
        if k % TEMPERATURE_EVERY == 0:
            mixer.set_tile(tile, t)          # the map server's 10 Hz
            if jacobian is not None:
                mixer.set_jacobian(jacobian, t)
            mixer.update_chill(skin.temperature(FRAME_S * TEMPERATURE_EVERY), t)
        skin.step(t)
        mixer.heard('', t)
        mixer.set_joint_state(JOINTS, [0.0] * len(JOINTS), t, wall=t)
        mixer.update_impact([skin.accel(t)], t)
        command = mixer.react(skin.proximity(), t, wall=t)
        # per script, as sums of blocks (a matrix product: any() along rows costs more)
        reacting = np.abs(mixer.unit_reaction).reshape(n_scripts, len(SU_IDS)) @ ones > 0.0
        reacted_s[reacting] = t
        normal = (~skin.normal(threshold)).reshape(n_scripts, len(SU_IDS)) @ ones == 0.0
        rest_s[np.isinf(rest_s) & normal & (t >= last_end)] = t
        # a unit held touched (well above the threshold) reacts: the property is no
        # property of a mixer that never moves
        held = skin.ticks > threshold + 50.0
        touched_frames += int(np.count_nonzero(held))
        unmoved += int(np.count_nonzero(held & (mixer.unit_reaction < 0.4)))
        if np.isfinite(rest_s).all():
            if t >= rest_s.max() + AT_REST_S:
                if command is not None:
                    tail_command = max(tail_command, float(np.max(np.abs(command))))
                if t >= rest_s.max() + AT_REST_S + 1.0:
                    break
        k += 1
    return scripts, rest_s, reacted_s, tail_command, touched_frames, unmoved


@pytest.mark.parametrize('reaction, n_scripts, seed', [('lateral_eq8', 1200, 1),
                                                       ('normal_dls', 800, 2)])
def test_once_every_unit_reads_its_normal_no_unit_reacts_and_nothing_moves(
        reaction, n_scripts, seed):
    scripts, rest_s, reacted_s, tail_command, touched, unmoved = play(
        n_scripts, 20.0, reaction, seed, max_duration_s=20.0)
    late = np.flatnonzero(reacted_s >= rest_s + AT_REST_S)
    assert not late.size, (
        f'{late.size} of {n_scripts} scripts still reacted {AT_REST_S} s after coming to rest,'
        f' for example (rest at {rest_s[late[0]]:.3f} s, last reaction at '
        f'{reacted_s[late[0]]:.3f} s): {scripts[late[0]]}')
    assert tail_command == 0.0
    # the scripts touched and moved: most of them reacted, every held touch did
    assert np.count_nonzero(np.isfinite(reacted_s)) > n_scripts / 2
    assert touched > 10000 and unmoved == 0, (touched, unmoved)
