"""
The simulated HEX-O-SKIN: accelerometer, proximity and temperature of every ``su_<id>`` link.

Accelerometer (like the BMA150): the specific force a - g at the unit's origin, in the
unit's own frame, +-2 g, 10 bit, with noise. pybullet gives no accelerations and its
link velocities are those of the link's centre of mass, so the velocity of the unit's
origin is v_com + omega x (p_origin - p_com), and its acceleration the change of that
velocity over one time step.

Proximity (like the GP2SD60): a ray along the unit's +z against the hands (never the
robot). Raw ticks from the distance d::

    ticks(d) = 30 + 970 exp(-d / 1.856 mm)

360 ticks at 2.0 mm, 350 at 2.06 mm (the paper: 350 ticks, "closer than roughly 2 mm"),
96 at 5 mm, 30 (nothing seen) beyond the 30 mm range.

Temperature: each unit relaxes to the ambient temperature, and towards a hand's
temperature while one is within 10 mm.

Touch: a virtual hand (a flat box) held at a given distance in front of a unit, either
following the unit (a person keeping a hand near the skin) or fixed in the world. A hand
is seen, not felt: each unit's proximity is the distance along its normal to the nearest
hand's box (``ray_box_distances``), and the hand's body in the pybullet world is only
drawn (in the GUI), never collides: a hand that reaches into a link beside its unit (a
curved link) does not strike the arm.
"""

from dataclasses import dataclass
import math

import numpy as np
import pybullet
from skin_reflex.wire import datagram


PROXIMITY_BASE_TICKS = 30.0
PROXIMITY_SPAN_TICKS = 970.0
PROXIMITY_DECAY_M = 1.856e-3
PROXIMITY_RANGE_M = 0.030
GRAVITY = np.array([0.0, 0.0, -9.81])
HAND_HALF_EXTENTS = (0.012, 0.012, 0.005)   # a fingertip: covers one unit
WARMING_RANGE_M = 0.010
# how fast a unit's temperature follows the air, and a hand within WARMING_RANGE_M
AMBIENT_TIME_CONSTANT_S = 5.0
HAND_TIME_CONSTANT_S = 1.0


def distance_to_ticks(distance_m):
    """Return the noise-free raw proximity ticks for a distance in metres (inf: nothing)."""
    d = np.asarray(distance_m, dtype=np.float64)
    return PROXIMITY_BASE_TICKS + PROXIMITY_SPAN_TICKS * np.exp(-np.maximum(d, 0.0)
                                                                / PROXIMITY_DECAY_M)


def unit_temperatures(temperature_c, ambient_c, hand_c, dt_s):
    """
    Return the units' temperatures dt_s later (deg C).

    Each relaxes towards the hand warming it (``hand_c``, NaN: none) or else the
    ambient temperature, first order.
    """
    warmed = np.isfinite(hand_c)
    target = np.where(warmed, hand_c, ambient_c)
    rate = np.where(warmed, dt_s / HAND_TIME_CONSTANT_S, dt_s / AMBIENT_TIME_CONSTANT_S)
    return temperature_c + np.minimum(rate, 1.0) * (target - temperature_c)


TAP_FREQUENCY_HZ = 150.0
TAP_AMPLITUDE_M_S2, TAP_DURATION_S = 60.0, 0.05


def tap_vibration(age_s, amplitude_m_s2, duration_s):
    """Return a tap's acceleration along the unit's z, age_s after it began (0 after it)."""
    age_s = np.asarray(age_s, dtype=np.float64)
    return np.where((age_s >= 0.0) & (age_s <= duration_s),
                    amplitude_m_s2 * np.exp(-age_s / (duration_s / 3))
                    * np.sin(2 * math.pi * TAP_FREQUENCY_HZ * age_s), 0.0)


def _clip_round(values, low, high):
    """Return values rounded (half to even, as np.round) and clipped, as int64."""
    return np.minimum(np.maximum(np.rint(values), low), high).astype(np.int64)


# the Levi-Civita symbol: (a x b)_i = eps_ijk a_j b_k, row-wise in one einsum (np.cross
# and six products cost several times more on 15 rows)
_EPSILON = np.zeros((3, 3, 3))
_EPSILON[0, 1, 2] = _EPSILON[1, 2, 0] = _EPSILON[2, 0, 1] = 1.0
_EPSILON[0, 2, 1] = _EPSILON[2, 1, 0] = _EPSILON[1, 0, 2] = -1.0


def _cross(a, b):
    """Return row-wise a x b of (n, 3) arrays."""
    return np.einsum('ijk,nj,nk->ni', _EPSILON, a, b)


@dataclass
class Hand:
    """A virtual hand in front of one unit."""

    body: int
    distance_m: float
    follow: bool
    temperature_c: float
    until_s: float
    anchor: tuple = None   # world position and orientation when fixed
    centre: np.ndarray = None     # the box's centre and rotation in the world, as placed
    rotation: np.ndarray = None


@dataclass
class SkinFrame:
    """One sample of every unit: raw counts, as the datagrams carry them."""

    accel_counts: np.ndarray      # (units, 3) int
    proximity_ticks: np.ndarray   # (units,) int
    temperature_counts: np.ndarray  # (units,) int


class SimulatedSkin:
    """The skin units of a SimulatedArm."""

    def __init__(self, arm, accel_noise_m_s2=0.05, proximity_noise_ticks=2.0,
                 temperature_noise_c=0.02, ambient_c=25.0, seed=0):
        self.arm = arm
        self.su_ids = list(arm.su_ids)
        self.accel_noise_m_s2 = accel_noise_m_s2
        self.proximity_noise_ticks = proximity_noise_ticks
        self.temperature_noise_c = temperature_noise_c
        self.ambient_c = ambient_c
        self.rng = np.random.default_rng(seed)
        self.temperature_c = np.full(len(self.su_ids), float(ambient_c))
        self.hands = {}
        self.taps = {}
        self._previous_velocity = None
        self.positions = self.rotations = None
        self.accel_m_s2 = np.zeros((len(self.su_ids), 3))
        self.distances_m = np.full(len(self.su_ids), np.inf)
        self._ticks = None     # the noise-free proximity of distances_m
        self._hands_seen = False
        self._hand_visual = pybullet.createVisualShape(
            pybullet.GEOM_BOX, halfExtents=HAND_HALF_EXTENTS, rgbaColor=(0.95, 0.75, 0.6, 0.8),
            physicsClientId=arm.client)
        self._spare_hands = []
        # per channel (accel x, y, z in m/s^2, proximity ticks, temperature deg C): the
        # noise, the counts a unit, and the sensors' range in counts
        self._channels = np.zeros((len(self.su_ids), 5))
        self._channel_noise = np.array([accel_noise_m_s2] * 3 + [proximity_noise_ticks,
                                                                 temperature_noise_c])
        self._channel_counts = np.array([1.0 / datagram.ACCEL_M_S2_PER_COUNT] * 3 + [
            1.0, 1.0 / datagram.TEMPERATURE_C_PER_COUNT])
        self._channel_range = (
            np.array([datagram.ACCEL_COUNT_MIN] * 3 + [0, datagram.TEMPERATURE_MIN_COUNTS]),
            np.array([datagram.ACCEL_COUNT_MAX] * 3 + [datagram.PROXIMITY_MAX_TICKS,
                                                       datagram.TEMPERATURE_MAX_COUNTS]))
        self._update_kinematics()

    # --- kinematics and the accelerometer ----------------------------------------------

    def _update_kinematics(self):
        states = pybullet.getLinkStates(self.arm.body, self.arm.su_links, computeLinkVelocity=1,
                                        computeForwardKinematics=1,
                                        physicsClientId=self.arm.client)
        # per link: COM position, link origin, link orientation, COM velocity, angular
        # velocity (getLinkState's fields 0, 4, 5, 6, 7), one array for all links
        flat = np.array([st[0] + st[4] + st[6] + st[7] for st in states])
        com, origin, v_com, omega = flat[:, 0:3], flat[:, 3:6], flat[:, 6:9], flat[:, 9:12]
        self.positions = origin
        self.rotations = np.array([pybullet.getMatrixFromQuaternion(st[5]) for st in states]
                                  ).reshape(-1, 3, 3)
        return v_com + _cross(omega, origin - com)

    def update(self):
        """Read the world after a step: unit poses, accelerations, hands, temperatures."""
        velocity = self._update_kinematics()
        dt = self.arm.time_step_s
        if self._previous_velocity is not None:
            accel = (velocity - self._previous_velocity) / dt
        else:
            accel = np.zeros_like(velocity)
        self._previous_velocity = velocity
        force_world = accel - GRAVITY
        self.accel_m_s2 = np.einsum('nji,nj->ni', self.rotations, force_world)
        self._update_hands()
        # without hands every distance stays infinite: computed once after the last one went
        if self.hands or self._ticks is None or self._hands_seen:
            self.distances_m = self.proximity_distances()
            self._ticks = distance_to_ticks(self.distances_m)
            self._hands_seen = bool(self.hands)
        self._update_temperature(dt)

    def sample(self):
        """Return a SkinFrame of raw counts with sensor noise (call after update)."""
        # the five channels of every unit as one array, and ufuncs only (np.clip and
        # np.round cost several times more on arrays this small): the sim samples every
        # unit every millisecond
        values = self._channels
        values[:, :3] = self.accel_m_s2
        if self.taps:
            values[:, :3] += self._tap_signal()
        values[:, 3] = self._ticks
        values[:, 4] = self.temperature_c
        values += self.rng.standard_normal(values.shape) * self._channel_noise
        counts = _clip_round(values * self._channel_counts, *self._channel_range)
        return SkinFrame(counts[:, :3], counts[:, 3], counts[:, 4])

    def normals(self):
        """Return each unit's surface normal (its +z) in the world frame."""
        return self.rotations[:, :, 2]

    # --- proximity ---------------------------------------------------------------------

    def proximity_distances(self):
        """Return the distance along each unit's +z to the nearest hand, inf if none."""
        if not self.hands:
            return np.full(len(self.su_ids), np.inf)
        hands = list(self.hands.values())
        return ray_box_distances(self.positions, self.normals(),
                                 np.array([h.centre for h in hands]),
                                 np.array([h.rotation for h in hands]),
                                 np.array(HAND_HALF_EXTENTS), PROXIMITY_RANGE_M)

    # --- touch -------------------------------------------------------------------------

    def index_of(self, unit_id):
        """Return the row of a unit id, or raise KeyError naming the known ids."""
        try:
            return self.su_ids.index(int(unit_id))
        except ValueError:
            raise KeyError(f'no skin unit {unit_id} (units: {self.su_ids})') from None

    def touch(self, unit_id, distance_m=0.001, duration_s=math.inf, follow=True,
              temperature_c=31.0):
        """Hold a virtual hand distance_m in front of a unit for duration_s seconds."""
        index = self.index_of(unit_id)
        if not (math.isfinite(distance_m) and 0.0 <= distance_m <= PROXIMITY_RANGE_M):
            raise ValueError(f'touch distance {distance_m} m is outside 0..{PROXIMITY_RANGE_M}')
        self.release(unit_id)
        # drawn only: no collision shape, so it collides with nothing
        body = self._spare_hands.pop() if self._spare_hands else pybullet.createMultiBody(
            baseMass=0.0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=self._hand_visual,
            physicsClientId=self.arm.client)
        hand = Hand(body, float(distance_m), bool(follow), float(temperature_c),
                    self.arm.time_s + duration_s)
        self.hands[self.su_ids[index]] = hand
        self._place_hand(index, hand)
        if not follow:
            hand.anchor = pybullet.getBasePositionAndOrientation(
                body, physicsClientId=self.arm.client)

    def release(self, unit_id=None):
        """Take the hand away from one unit, or from all of them."""
        ids = list(self.hands) if unit_id is None else [int(unit_id)]
        for uid in ids:
            hand = self.hands.pop(uid, None)
            if hand is not None:
                pybullet.resetBasePositionAndOrientation(hand.body, (0, 0, -10), (0, 0, 0, 1),
                                                         physicsClientId=self.arm.client)
                self._spare_hands.append(hand.body)

    def tap(self, unit_id, amplitude_m_s2=TAP_AMPLITUDE_M_S2, duration_s=TAP_DURATION_S):
        """Give a unit an impact: a decaying 150 Hz vibration along its z axis."""
        self.taps[self.su_ids[self.index_of(unit_id)]] = (self.arm.time_s, amplitude_m_s2,
                                                          duration_s)

    def _tap_signal(self):
        signal = np.zeros((len(self.su_ids), 3))
        for uid, (start, amplitude, duration) in list(self.taps.items()):
            age = self.arm.time_s - start
            if age > duration:
                del self.taps[uid]
                continue
            signal[self.su_ids.index(uid), 2] = tap_vibration(age, amplitude, duration)
        return signal

    def _place_hand(self, index, hand):
        normal = self.rotations[index][:, 2]
        centre = self.positions[index] + (hand.distance_m + HAND_HALF_EXTENTS[2]) * normal
        hand.centre, hand.rotation = centre, self.rotations[index].copy()
        quat = _quaternion_from_matrix(self.rotations[index])
        pybullet.resetBasePositionAndOrientation(hand.body, centre.tolist(), quat,
                                                 physicsClientId=self.arm.client)

    def _update_hands(self):
        for uid, hand in list(self.hands.items()):
            if self.arm.time_s >= hand.until_s:
                self.release(uid)
            elif hand.follow:
                self._place_hand(self.su_ids.index(uid), hand)

    def _update_temperature(self, dt):
        if not self.hands:
            self.temperature_c += (min(dt / AMBIENT_TIME_CONSTANT_S, 1.0)
                                   * (self.ambient_c - self.temperature_c))
            return
        hand_c = np.full(len(self.su_ids), np.nan)
        for uid, hand in self.hands.items():
            i = self.su_ids.index(uid)
            if self.distances_m[i] < WARMING_RANGE_M:
                hand_c[i] = hand.temperature_c
        self.temperature_c = unit_temperatures(self.temperature_c, self.ambient_c, hand_c, dt)


def ray_box_distances(origins, directions, centres, rotations, half_extents, range_m):
    """
    Return each ray's distance to the nearest box it meets within range_m, inf if none.

    ``origins`` and ``directions`` (unit vectors): n x 3, the units' positions and
    normals; ``centres`` (k x 3), ``rotations`` (k x 3 x 3, box to world) and
    ``half_extents`` (3) the boxes. The slab test in each box's frame: a ray that starts
    inside a box is at 0 from it.
    """
    if not len(centres):
        return np.full(len(origins), np.inf)
    # every ray in every box's frame: k x n x 3
    o = np.einsum('kji,knj->kni', rotations, origins[None] - centres[:, None])
    d = np.einsum('kji,nj->kni', rotations, directions)
    with np.errstate(divide='ignore', invalid='ignore'):
        t1, t2 = (-half_extents - o) / d, (half_extents - o) / d
    # a ray parallel to a slab: inside it for every t, or outside it for every t
    parallel = d == 0.0
    inside = np.abs(o) <= half_extents
    near = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    far = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    enter, leave = near.max(axis=2), far.min(axis=2)
    hit = (leave >= np.maximum(enter, 0.0)) & (enter <= range_m)
    return np.where(hit, np.maximum(enter, 0.0), np.inf).min(axis=0)


def _quaternion_from_matrix(m):
    w = math.sqrt(max(0.0, 1.0 + m[0, 0] + m[1, 1] + m[2, 2])) / 2.0
    x = math.copysign(math.sqrt(max(0.0, 1.0 + m[0, 0] - m[1, 1] - m[2, 2])) / 2.0,
                      m[2, 1] - m[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - m[0, 0] + m[1, 1] - m[2, 2])) / 2.0,
                      m[0, 2] - m[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1.0 - m[0, 0] - m[1, 1] + m[2, 2])) / 2.0,
                      m[1, 0] - m[0, 1])
    return (x, y, z, w)


class StuckSensors:
    """
    Units whose sensors are stuck: each sends, from when it sticks, the sample it had then.

    A stuck sensor (a hung unit, a cut bus line behind a repeating section unit) is one a
    bridge must take for dead (its ``freeze_samples``); kuka_sim's ``stuck_unit`` rehearses
    it on a running system.
    """

    def __init__(self, su_ids):
        self.row_of = {unit: k for k, unit in enumerate(su_ids)}
        self.units = ()
        self.rows = np.zeros(0, dtype=int)
        self.held = None

    def unknown(self, units):
        """Return the ids among units that are no unit of this skin."""
        return [unit for unit in units if unit not in self.row_of]

    def apply(self, frame, units):
        """Hold the samples of the stuck units (ids) in frame; a new list sticks them now."""
        units = tuple(units)
        if units != self.units:
            self.units = units
            self.rows = np.array(sorted({self.row_of[u] for u in units if u in self.row_of}),
                                 dtype=int)
            self.held = (frame.accel_counts[self.rows].copy(),
                         frame.proximity_ticks[self.rows].copy(),
                         frame.temperature_counts[self.rows].copy())
        if len(self.rows):
            frame.accel_counts[self.rows], frame.proximity_ticks[self.rows], \
                frame.temperature_counts[self.rows] = self.held
        return frame


class TouchScriptPlayer:
    """Plays TouchEvents on a SimulatedSkin against the sim clock."""

    def __init__(self, skin, events, start_s):
        self.skin = skin
        self.pending = list(events)
        self.start_s = start_s

    @property
    def done(self):
        return not self.pending

    def step(self, now_s):
        """Start every event whose time has come."""
        while self.pending and now_s - self.start_s >= self.pending[0].at_s:
            event = self.pending.pop(0)
            for unit in event.units:
                if event.tap:
                    self.skin.tap(unit)
                else:
                    self.skin.touch(unit, event.distance_mm / 1000.0, event.duration_s,
                                    event.follow, event.temperature_c)
