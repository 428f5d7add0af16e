"""
The skin bridge's procedure, free of ROS: datagrams in, skin frames out.

A frame is complete when every live unit has sent a new sample, or when a unit sends a
second sample before the others did. Each datagram is counted once: ``accepted``,
``discovery``, or dropped as one of ``BAD``; samples lost on the way are counted from the
gaps in each unit's sequence numbers (``missing``). A unit's lone jump in sequence or
time is dropped, a lasting one (``RESYNC_DATAGRAMS`` in a row that agree) is followed.
Rows of dead units (silent for ``silence_timeout_s`` or with values frozen for
``freeze_samples`` samples) are NaN. Silence is judged on the samples' own stamps, against
the median of the units' last stamps, so one unit whose clock is off blinds nobody.

The node (``nodes/skin_bridge.py``) owns the sockets and the sender, and calls
``datagram`` with each datagram of the skin's sender under its lock; ``settings`` is read
live (``silence_timeout_s``, ``freeze_samples``). Per unit the state is kept in plain
lists: one datagram costs a few list stores, no numpy.
"""

import math

import numpy as np
from skin_reflex.wire import datagram

# datagrams dropped as bad, each kind counted
BAD = ('short', 'long', 'checksum', 'magic', 'version', 'out_of_range', 'unknown_unit',
       'out_of_order', 'jump', 'foreign_sender')
# missing: samples never received, from the gaps in each unit's sequence numbers
# received = accepted + discovery + every kind of BAD: each datagram is counted once
COUNTERS = ('received', 'accepted', 'discovery', 'frames', 'missing') + BAD
# a datagram this far from its unit's last one, in sequence (samples) or in time, beyond
# what the time since then explains, is a jump: dropped, unless RESYNC_DATAGRAMS in a row
# agree on it (then it is followed)
MAX_SEQUENCE_GAP = 1000
MAX_SAMPLE_RATE_HZ = 10_000
MAX_STAMP_JUMP_US = 1_000_000
RESYNC_DATAGRAMS = 3
# the skin's sender is the one learned from its first good datagram; another sender is
# adopted only once this one has been silent this long (kuka_sim restarted, say)
SENDER_TIMEOUT_S = 0.5
# discovery ends once discovery_s has passed and this many rounds of the units found so far
# have come with no new one: time alone would end it on a backlog's first few datagrams
# when the bridge's thread falls behind for discovery_s (a busy machine)
DISCOVERY_ROUNDS = 5


class FrameAssembler:
    """The units' samples, put together into frames."""

    def __init__(self, settings, logger, on_units, on_frame):
        """
        Start with no units (set_units, or discovery from the first ``discovery_s``).

        ``on_units(su_ids)`` is called when the list is fixed, ``on_frame(accel m/s^2
        units x 3, proximity ticks, temperature deg C or None)`` with every frame.
        """
        self.settings, self.logger = settings, logger
        self.on_units, self.on_frame = on_units, on_frame
        self.counters = dict.fromkeys(COUNTERS, 0)
        self.su_ids = None
        self.discovered = set()
        self.discovery_start_s = None
        self.since_new_unit = 0    # datagrams of known units since the last new one

    def set_units(self, su_ids):
        """Fix the unit list, in row order."""
        n = len(su_ids)
        self.su_ids = list(su_ids)
        self.row = {u: i for i, u in enumerate(self.su_ids)}
        self.accel = [(0, 0, 0)] * n          # raw counts
        self.prox = [0] * n
        self.temp = [0] * n
        self.last_seq = [None] * n
        self.last_seen_s = [-math.inf] * n    # time.monotonic() of the last datagram
        self.last_stamp_us = [-math.inf] * n
        self.candidate = [None] * n           # (sequence, stamp, count) of a jump
        self.last_raw = [None] * n
        self.same_count = [0] * n
        self.pending = [False] * n
        self.n_pending = 0
        self.n_alive = n
        self.frame_count = 0
        self.on_units(self.su_ids)

    def forget_sequences(self):
        """Take every unit's next datagram as it comes (a new sender: a restarted skin)."""
        if self.su_ids is not None:
            self.last_seq = [None] * len(self.su_ids)

    def decode(self, data):
        """Return a datagram's fields, or None (counted by its kind) if it is not one."""
        self.counters['received'] += 1
        try:
            return datagram.decode_fields(data)
        except datagram.PacketError as err:
            self.counters[err.kind] += 1
            return None

    def take(self, fields, now):
        """Take a decoded datagram (received at monotonic time now); emit complete frames."""
        unit, sequence, stamp_us, ax, ay, az, prox, temp = fields
        if self.su_ids is None:
            self.counters['discovery'] += 1
            self.discover(unit, now)
            return
        i = self.row.get(unit)
        if i is None:
            self.counters['unknown_unit'] += 1
            return
        last = self.last_seq[i]
        if last is not None:
            ahead = (sequence - last) % datagram.SEQUENCE_MODULUS
            if ahead == 0 or datagram.SEQUENCE_MODULUS - ahead <= MAX_SEQUENCE_GAP:
                self.counters['out_of_order'] += 1     # a late or repeated datagram
                return
            # what the unit may have done since its last datagram, by the bridge's clock
            elapsed_s = now - self.last_seen_s[i]
            if ahead > MAX_SEQUENCE_GAP + elapsed_s * MAX_SAMPLE_RATE_HZ or abs(
                    stamp_us - self.last_stamp_us[i] - elapsed_s * 1e6) > MAX_STAMP_JUMP_US:
                if not self.resynchronise(i, unit, sequence, stamp_us):
                    return
            else:
                if self.candidate[i] is not None:
                    self.candidate[i] = None
                if ahead > 1:
                    self.counters['missing'] += ahead - 1
        self.last_seq[i] = sequence
        self.counters['accepted'] += 1
        raw = (ax, ay, az, prox)
        self.same_count[i] = self.same_count[i] + 1 if raw == self.last_raw[i] else 0
        self.last_raw[i] = raw
        self.last_seen_s[i] = now
        self.last_stamp_us[i] = stamp_us
        if self.pending[i]:
            # a second sample before the others sent theirs: they are late or dead
            self.emit_frame(now)
        self.accel[i] = (ax, ay, az)
        self.prox[i] = prox
        self.temp[i] = temp
        self.pending[i] = True
        self.n_pending += 1
        # the live units are counted once a frame, not on every datagram
        if self.n_pending >= self.n_alive:
            self.emit_frame(now)

    def resynchronise(self, i, unit, sequence, stamp_us):
        """
        Take a datagram that jumps in sequence or time: True once the jump has lasted.

        A lone outlier (a corrupt counter, a clock glitch) is counted and dropped, and
        the unit's next regular datagram goes on as before; ``RESYNC_DATAGRAMS`` in a
        row that agree with each other (a unit restarted, its clock reset) are adopted.
        """
        candidate = self.candidate[i]
        follows = candidate is not None and 0 < (sequence - candidate[0]) \
            % datagram.SEQUENCE_MODULUS <= MAX_SEQUENCE_GAP \
            and abs(stamp_us - candidate[1]) <= MAX_STAMP_JUMP_US
        count = candidate[2] + 1 if follows else 1
        if count < RESYNC_DATAGRAMS:
            self.candidate[i] = (sequence, stamp_us, count)
            self.counters['jump'] += 1
            return False
        self.logger.warn(
            f'unit {unit} jumped from sequence {self.last_seq[i]} at {self.last_stamp_us[i]} '
            f'us to {sequence} at {stamp_us} us for {count} datagrams: following it')
        self.candidate[i] = None
        return True

    def discover(self, unit_id, now):
        if self.discovery_start_s is None:
            self.discovery_start_s = now
        if unit_id in self.discovered:
            self.since_new_unit += 1
        else:
            self.discovered.add(unit_id)
            self.since_new_unit = 0
        if (now - self.discovery_start_s >= self.settings.discovery_s
                and self.since_new_unit >= DISCOVERY_ROUNDS * len(self.discovered)):
            self.set_units(sorted(self.discovered))
            self.logger.info(f'discovered {len(self.su_ids)} units: {self.su_ids}')

    # --- which units are alive ----------------------------------------------------------

    def silent(self, now):
        """
        Return a bool array: which units have gone quiet (a unit never heard has).

        Silence is judged on the samples' own timestamps (a unit whose last sample is
        older than the skin's time by the timeout), so that a bridge that falls behind
        its input under load does not take every unit for dead; the monotonic clock only
        tells when the whole skin has gone quiet. The skin's time is the median of the
        units' last stamps: one unit whose clock is off does not make the others silent.
        """
        oldest_us, quiet_s = self.silence_bounds()
        return np.array([s < oldest_us or now - seen > quiet_s
                         for s, seen in zip(self.last_stamp_us, self.last_seen_s)])

    def silence_bounds(self):
        """
        Return the limits of a live unit: (oldest stamp, us; longest quiet, s).

        The oldest stamp its last sample may have, and how long it may have been quiet:
        what silent() and all_alive() judge by.
        """
        # plain Python on a few dozen numbers: a tenth of numpy's cost here, once a frame,
        # and no overflow for uint64 stamps
        heard = sorted(s for s in self.last_stamp_us if s != -math.inf)
        timeout_s = self.settings.silence_timeout_s
        oldest_us = (heard[len(heard) // 2] if heard else -math.inf) - timeout_s * 1e6
        return oldest_us, max(timeout_s, 0.5)

    def frozen(self):
        """Return which units' raw values have not changed for freeze_samples samples."""
        return np.array(self.same_count) >= self.settings.freeze_samples

    def all_alive(self, now):
        """
        Return True when no unit is dead: silent() and frozen() would find none.

        The usual frame's question, in a few Python operations: the arrays of both
        are made only when some unit may be dead.
        """
        if max(self.same_count) >= self.settings.freeze_samples:
            return False
        oldest_us, quiet_s = self.silence_bounds()
        return (min(self.last_stamp_us) >= oldest_us
                and now - min(self.last_seen_s) <= quiet_s)

    def emit_frame(self, now):
        """Hand on the frame of the samples so far (dead units' rows NaN); start the next."""
        if self.all_alive(now):
            n_dead = 0
        else:
            silent, frozen = self.silent(now), self.frozen()
            n_dead = int(np.count_nonzero(silent | frozen))
        accel = np.array(self.accel, dtype=np.float32) * np.float32(
            datagram.ACCEL_M_S2_PER_COUNT)
        prox = np.array(self.prox, dtype=np.float32)
        temp = None
        self.frame_count += 1
        if self.frame_count % self.settings.temperature_decimation == 0:
            temp = np.array(self.temp, dtype=np.float32) * np.float32(
                datagram.TEMPERATURE_C_PER_COUNT)
        if n_dead:
            # a dead unit's row is NaN, unless a silent one just sent this frame's sample
            invalid = (silent & ~np.array(self.pending)) | frozen
            for values in (accel, prox) if temp is None else (accel, prox, temp):
                values[invalid] = np.nan
        self.on_frame(accel, prox, temp)
        self.counters['frames'] += 1
        self.pending = [False] * len(self.su_ids)
        self.n_pending = 0
        self.n_alive = max(len(self.su_ids) - n_dead, 1)

    def unit_health(self, now):
        """Return [(unit, dead, text)] of every unit, as /diagnostics says it."""
        if self.su_ids is None:
            return []
        silent, frozen = self.silent(now), self.frozen()
        health = []
        for i, unit in enumerate(self.su_ids):
            if frozen[i]:
                health.append((unit, True, 'dead: values frozen'))
            elif silent[i]:
                quiet_s = now - self.last_seen_s[i]
                health.append((unit, True, 'dead: never heard' if not np.isfinite(quiet_s)
                               else f'dead: silent for {quiet_s:.3f} s'))
            else:
                health.append((unit, False, 'alive'))
        return health
