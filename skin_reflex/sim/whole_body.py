"""
A whole-body skin on the default robot, for the sim: many units without a link each.

The sim's skin costs per unit (a link's kinematics, a ray); a skin of a thousand units
would cost the sim its 1 kHz. ``WholeBodySkin`` stands in for one: it holds the URDF's
units (a ``SimulatedSkin``, whose physics it leaves as they are) and adds synthetic
units up to ``total_units``, with ids after the URDF's. Synthetic unit k rides on URDF
unit k mod n (its twin): the twin's acceleration, pose and normal, with noise of its own.
So an exploration learns each synthetic unit's weights as its twin's, and the whole
system runs at the scale of a whole body.

A hand on a synthetic unit is held at its distance in front of it, following it: its
proximity is the sim's curve of that distance, with the sim's noise; its temperature
follows the hand's as the sim's units do. A hand on a URDF unit is the sim's own (a box
in the world, seen along the units' normals). A tap gives either its vibration.
"""

import math

import numpy as np
from skin_reflex.sim.skin import (distance_to_ticks, PROXIMITY_RANGE_M, SkinFrame,
                                  TAP_AMPLITUDE_M_S2, TAP_DURATION_S, tap_vibration,
                                  unit_temperatures)
from skin_reflex.wire import datagram


class WholeBodySkin:
    """A SimulatedSkin's units and synthetic ones beside them, as one skin."""

    def __init__(self, skin, total_units, seed=0):
        real = list(skin.su_ids)
        if total_units <= len(real):
            raise ValueError(f'a whole-body skin of {total_units} units: the robot has '
                             f'{len(real)} already')
        first = max(real) + 1
        extra = total_units - len(real)
        if first + extra > 1 << 16:
            raise ValueError(f"{total_units} units do not fit the datagrams' 16-bit ids "
                             f'after unit {first - 1}')
        self.skin = skin
        self.arm = skin.arm
        self.real = len(real)
        self.su_ids = real + list(range(first, first + extra))
        self.twins = np.arange(extra) % len(real)       # extra unit k rides on URDF unit
        self.first_synthetic = first
        self.rng = np.random.default_rng(seed + 1)
        self.temperature_c = np.full(extra, float(skin.ambient_c))
        self.hands = {}       # synthetic row -> (distance m, until s, temperature C)
        self.taps = {}        # synthetic row -> (start s, amplitude, duration)
        self._noise = np.array([skin.accel_noise_m_s2] * 3 + [skin.proximity_noise_ticks,
                                                              skin.temperature_noise_c])
        self._counts = np.array([1.0 / datagram.ACCEL_M_S2_PER_COUNT] * 3 + [
            1.0, 1.0 / datagram.TEMPERATURE_C_PER_COUNT])
        self._low = np.array([datagram.ACCEL_COUNT_MIN] * 3 + [0, datagram.TEMPERATURE_MIN_COUNTS])
        self._high = np.array([datagram.ACCEL_COUNT_MAX] * 3 + [
            datagram.PROXIMITY_MAX_TICKS, datagram.TEMPERATURE_MAX_COUNTS])
        self._channels = np.zeros((extra, 5))

    @property
    def positions(self):
        return np.vstack([self.skin.positions, self.skin.positions[self.twins]])

    def normals(self):
        normals = self.skin.normals()
        return np.vstack([normals, normals[self.twins]])

    def synthetic_row(self, unit_id):
        """Return a synthetic unit's row among the synthetic ones, or None (a URDF unit)."""
        unit = int(unit_id)
        if unit in self.su_ids[:self.real]:
            return None
        if not self.first_synthetic <= unit < self.first_synthetic + len(self.twins):
            raise KeyError(f'no skin unit {unit_id} (units: {self.su_ids[0]}..'
                           f'{self.su_ids[-1]})')
        return unit - self.first_synthetic

    # --- the skin's verbs, as SimulatedSkin's ---------------------------------------------

    def touch(self, unit_id, distance_m=0.001, duration_s=math.inf, follow=True,
              temperature_c=31.0):
        row = self.synthetic_row(unit_id)
        if row is None:
            return self.skin.touch(unit_id, distance_m, duration_s, follow, temperature_c)
        if not (math.isfinite(distance_m) and 0.0 <= distance_m <= PROXIMITY_RANGE_M):
            raise ValueError(f'touch distance {distance_m} m is outside 0..{PROXIMITY_RANGE_M}')
        self.hands[row] = (float(distance_m), self.arm.time_s + duration_s,
                           float(temperature_c))
        return None

    def release(self, unit_id=None):
        if unit_id is None:
            self.hands.clear()
            return self.skin.release()
        row = self.synthetic_row(unit_id)
        if row is None:
            return self.skin.release(unit_id)
        self.hands.pop(row, None)
        return None

    def tap(self, unit_id, amplitude_m_s2=TAP_AMPLITUDE_M_S2, duration_s=TAP_DURATION_S):
        row = self.synthetic_row(unit_id)
        if row is None:
            return self.skin.tap(unit_id, amplitude_m_s2, duration_s)
        self.taps[row] = (self.arm.time_s, amplitude_m_s2, duration_s)
        return None

    def update(self):
        self.skin.update()
        now = self.arm.time_s
        for row, (_, until, _) in list(self.hands.items()):
            if now >= until:
                del self.hands[row]
        hand_c = np.full(len(self.twins), np.nan)
        for row, (_, _, temperature) in self.hands.items():
            hand_c[row] = temperature
        self.temperature_c = unit_temperatures(self.temperature_c, self.skin.ambient_c,
                                               hand_c, self.arm.time_step_s)

    def sample(self):
        """Return a SkinFrame of every unit: the URDF's, then the synthetic ones."""
        real = self.skin.sample()
        values = self._channels
        values[:, :3] = self.skin.accel_m_s2[self.twins]
        values[:, 3] = distance_to_ticks(math.inf)
        values[:, 4] = self.temperature_c
        now = self.arm.time_s
        for row, (distance, _, _) in self.hands.items():
            values[row, 3] = distance_to_ticks(distance)
        for row, (start, amplitude, duration) in list(self.taps.items()):
            if now - start > duration:
                del self.taps[row]
            else:
                values[row, 2] += tap_vibration(now - start, amplitude, duration)
        values += self.rng.standard_normal(values.shape) * self._noise
        counts = np.minimum(np.maximum(np.rint(values * self._counts), self._low),
                            self._high).astype(np.int64)
        return SkinFrame(np.vstack([real.accel_counts, counts[:, :3]]),
                         np.concatenate([real.proximity_ticks, counts[:, 3]]),
                         np.concatenate([real.temperature_counts, counts[:, 4]]))
