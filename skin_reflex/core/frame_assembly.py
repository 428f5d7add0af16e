"""
The skin bridge's procedure, free of ROS: datagrams in, skin frames out.

Both datagram versions come in on one port, judged by their version byte: version 1
carries one unit's sample, version 2 a section's sample tick of all its units
(``wire/datagram.py``). Either way the samples reach ``take_samples`` as arrays, one entry
a unit, and every rule below is applied to them as arrays: a section of a thousand units
costs a few numpy operations, not a Python step per unit. The version 1 datagrams that
a read brings are decoded together too.

A frame is complete when every live unit has sent a new sample, or when a unit sends a
second sample before the others did; a section datagram, one tick of its units, goes
into one frame whole, and one that follows a tick its section lost begins a frame. Each
unit sample is counted once: ``accepted``, ``discovery``, or dropped as one of ``BAD``;
samples lost on the way are counted from the gaps in each unit's sequence numbers
(``missing``). A version 2 datagram that cannot be read as a whole (its length, N, CRC,
magic, version) is dropped, counted as its N unit samples where that N is what its
length says, else as one; what is wrong with one unit of a readable one (a value beyond
its sensor's range, an id twice, a unit of another section) costs that unit's sample
alone. A unit's lone jump in sequence or time is dropped, a lasting one
(``RESYNC_DATAGRAMS`` in a row that agree) is followed. Rows of dead units
(silent for ``silence_timeout_s`` or with values frozen for ``freeze_samples`` samples)
are NaN. Silence is judged on the samples' own stamps, against the median of the units'
last stamps, so one unit whose clock is off blinds nobody.

The node (``nodes/skin_bridge.py``) owns the sockets and the sender, and calls
``take_datagrams`` with the skin's sender's datagrams of each read under its lock;
``settings`` is read live (``silence_timeout_s``, ``freeze_samples``).
"""

import binascii
import math

import numpy as np
from skin_reflex.wire import datagram

# unit samples dropped as bad, each kind counted
BAD = ('short', 'long', 'checksum', 'magic', 'version', 'count', 'out_of_range',
       'unknown_unit', 'duplicate_unit', 'other_section', 'out_of_order', 'jump',
       'foreign_sender')
# missing: samples never received, from the gaps in each unit's sequence numbers
# received = accepted + discovery + every kind of BAD: each unit sample is counted once
# (section_datagrams: the version 2 datagrams among them, each counted once more there)
COUNTERS = ('received', 'accepted', 'discovery', 'frames', 'missing') + BAD \
    + ('section_datagrams',)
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
# a unit heard in one section (or in version 1: NO_SECTION) is taken from another only
# once it has been quiet this long in the first (or silence_timeout_s, if longer)
SECTION_TIMEOUT_S = 0.5
NO_SECTION = -1        # version 1: a unit's own datagram
UNHEARD = -2
_V1_SIZE = datagram.SIZE
_V1_CRC_END = datagram.SIZE - 2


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
        self.since_new_unit = 0    # samples of known units since the last new one
        self.steady = {}           # section id -> SteadySection (set_units makes it anew)

    def set_units(self, su_ids):
        """Fix the unit list, in row order."""
        n = len(su_ids)
        self.su_ids = list(su_ids)
        self.row_of = np.full(1 << 16, -1, np.int64)      # unit id -> row
        self.row_of[np.asarray(self.su_ids, dtype=np.int64)] = np.arange(n)
        # each unit's last sample, raw counts (NaN: none yet), which "frozen" compares with
        self.accel = np.full((n, 3), np.nan, np.float32)
        self.prox = np.full(n, np.nan, np.float32)
        self.temp = np.full(n, np.nan, np.float32)
        self.last_seq = np.full(n, -1, np.int64)              # -1: none yet
        self.last_seen_s = np.full(n, -math.inf)              # time.monotonic() of the last
        self.last_stamp_us = np.full(n, -math.inf)
        self.section_of = np.full(n, UNHEARD, np.int64)
        self.candidate = {}                   # row -> (sequence, stamp, count) of a jump
        self.steady = {}
        self.same_count = np.zeros(n, np.int64)
        self.pending = np.zeros(n, bool)
        self.n_pending = 0
        self.n_alive = n
        self.frame_count = 0
        self.on_units(self.su_ids)

    def forget_sequences(self):
        """Take every unit's next datagram as it comes (a new sender: a restarted skin)."""
        if self.su_ids is not None:
            self.last_seq[:] = -1
            self.steady.clear()

    # --- datagrams in ----------------------------------------------------------------------

    def decode(self, data):
        """Return a version 1 datagram's fields, or None (counted by its kind) if not one."""
        self.counters['received'] += 1
        try:
            return datagram.decode_fields(data)
        except datagram.PacketError as err:
            self.counters[err.kind] += 1
            return None

    def take(self, fields, now):
        """Take one decoded version 1 datagram (received at monotonic time now)."""
        unit, sequence, stamp_us, ax, ay, az, prox, temp = fields
        self.take_samples(np.array([unit]), sequence, float(stamp_us),
                          np.array([[ax, ay, az]]), np.array([prox]), np.array([temp]),
                          NO_SECTION, now)

    def take_datagrams(self, datagrams, now):
        """
        Take the datagrams of one read, in order (received at monotonic time now).

        Each is counted once as its unit samples (the module's doc). Returns how many
        could be read (whatever became of their samples then).
        """
        good = 0
        run = []             # version 1 datagrams in a row, decoded together
        for data in datagrams:
            if len(data) > 2 and data[2] == datagram.SECTION_VERSION:
                good += self.take_v1(run, now)
                run = []
                good += self.take_section(data, now)
            else:
                run.append(data)
        return good + self.take_v1(run, now)

    def readable(self, data):
        """Return True when a datagram of either version decodes (nothing counted)."""
        try:
            if len(data) > 2 and data[2] == datagram.SECTION_VERSION:
                datagram.decode_section(data)
            else:
                datagram.decode_fields(data)
        except datagram.PacketError:
            return False
        return True

    def take_section(self, data, now):
        """Take one version 2 datagram; return 1 if it could be read, else 0."""
        counters = self.counters
        counters['section_datagrams'] += 1
        try:
            section = datagram.decode_section(data)
        except datagram.PacketError as err:
            # a bad CRC comes after the length matched N: those N samples are lost
            samples = (len(data) - datagram.section_size(0)) // datagram.SECTION_UNIT.itemsize \
                if err.kind == 'checksum' else 1
            counters['received'] += samples
            counters[err.kind] += samples
            return 0
        units = section.units
        counters['received'] += len(units)
        if self.take_steady(section, now):
            return 1
        ids = units['unit'].astype(np.int64)
        keep = datagram.in_range(units['accel'], units['proximity'], units['temperature'])
        if not keep.all():
            counters['out_of_range'] += int(np.count_nonzero(~keep))
        # an id twice in one datagram: neither of its samples can be trusted
        order = np.sort(ids)
        twice = order[1:][order[1:] == order[:-1]]
        if twice.size:
            doubled = np.isin(ids, twice)
            counters['duplicate_unit'] += int(np.count_nonzero(doubled & keep))
            keep &= ~doubled
        whole = bool(keep.all())
        if not whole:
            units, ids = units[keep], ids[keep]
        taken = self.take_samples(ids, section.sequence, float(section.stamp_us),
                                  units['accel'], units['proximity'], units['temperature'],
                                  section.section, now) if len(ids) else 0
        if whole and taken == len(ids) and self.su_ids is not None:
            rows = self.row_of[ids]
            if len(rows) and rows[-1] - rows[0] == len(rows) - 1 \
                    and np.all(np.diff(rows) == 1):
                rows = slice(int(rows[0]), int(rows[-1]) + 1)    # in place of a gather
            self.steady[section.section] = SteadySection(
                units['unit'].tobytes(), rows, section.sequence, float(section.stamp_us), now)
        else:
            self.steady.pop(section.section, None)
        return 1

    def take_steady(self, section, now):
        """
        Take a section datagram that follows its section's last as it should; or return False.

        The section's last datagram was taken whole: the same units, in the same order, one
        tick or a few on, every value in range. Then its units' sequence and time are one
        number each, judged once for all (as take_samples would judge each unit's).
        """
        steady = self.steady.get(section.section)
        units = section.units
        if steady is None or self.candidate or units['unit'].tobytes() != steady.ids \
                or not datagram.all_in_range(units['accel'], units['proximity'],
                                             units['temperature']):
            return False
        ahead = (section.sequence - steady.sequence) % datagram.SEQUENCE_MODULUS
        elapsed_s = now - steady.seen_s
        stamp_us = float(section.stamp_us)
        if (datagram.SEQUENCE_MODULUS - ahead <= MAX_SEQUENCE_GAP
                or ahead > MAX_SEQUENCE_GAP + elapsed_s * MAX_SAMPLE_RATE_HZ
                or abs(stamp_us - steady.stamp_us - elapsed_s * 1e6) > MAX_STAMP_JUMP_US):
            return False      # late, repeated or a jump: each unit judged by take_samples
        if ahead > 1:
            self.counters['missing'] += (ahead - 1) * len(units)
        steady.sequence, steady.stamp_us, steady.seen_s = section.sequence, stamp_us, now
        self.accept(steady.rows, section.sequence, stamp_us, units['accel'],
                    units['proximity'], units['temperature'], now, ticks=ahead)
        return True

    def take_v1(self, run, now):
        """Take version 1 datagrams in a row, decoded as one array; return how many read."""
        if not run:
            return 0
        counters = self.counters
        counters['received'] += len(run)
        sized = []
        for data in run:
            size = len(data)
            if size == _V1_SIZE:
                sized.append(data)
            else:
                counters['short' if size < _V1_SIZE else 'long'] += 1
        if not sized:
            return 0
        records = np.frombuffer(b''.join(sized), datagram.DATAGRAM)
        crc = np.fromiter((binascii.crc_hqx(memoryview(d)[:_V1_CRC_END], 0xFFFF)
                           for d in sized), np.uint16, len(sized))
        ok = records['crc'] == crc
        if not ok.all():
            counters['checksum'] += int(np.count_nonzero(~ok))
        # each datagram counted as the first thing wrong with it, in decode_fields' order
        for kind, bad in (('magic', records['magic'] != datagram.MAGIC),
                          ('version', records['version'] != datagram.VERSION),
                          ('out_of_range', ~datagram.in_range(
                              records['accel'], records['proximity'],
                              records['temperature']))):
            bad = bad & ok
            if bad.any():
                counters[kind] += int(np.count_nonzero(bad))
                ok &= ~bad
        if not ok.all():
            records = records[ok]
        ids = records['unit'].astype(np.int64)
        # a unit's second datagram of the read goes in a group of its own: each group's
        # sequence rules are judged against its units' samples before it
        start = 0
        while start < len(ids):
            end = first_repeat(ids, start)
            group = records[start:end]
            self.take_samples(ids[start:end], group['sequence'].astype(np.int64),
                              group['stamp_us'].astype(float), group['accel'],
                              group['proximity'], group['temperature'], NO_SECTION, now)
            start = end
        return len(records)

    # --- samples into frames ---------------------------------------------------------------

    def take_samples(self, ids, sequence, stamp_us, accel, proximity, temperature, section,
                     now):
        """
        Take unit samples that came in one read: distinct unit ids, in the order they came.

        ``sequence`` and ``stamp_us``: one a unit, or one for all (a section's); accel
        units x 3 counts; ``section``: its id, or NO_SECTION (version 1).
        """
        counters = self.counters
        if self.su_ids is None:
            ids = self.discover_samples(ids, now)
            if ids is None:
                return 0
            taken = len(accel) - len(ids)
            accel, proximity, temperature = accel[taken:], proximity[taken:], temperature[taken:]
            sequence, stamp_us = tail(sequence, taken), tail(stamp_us, taken)
        rows = self.row_of[ids]
        # a section's datagram: one tick of its units (version 1's: None, each its own);
        # a tick it lost is judged by the section's own sequence only (take_steady)
        ticks = 1 if section != NO_SECTION else None
        if self.steady_samples(rows, sequence, stamp_us, section, now):
            self.accept(rows, sequence, stamp_us, accel, proximity, temperature, now, ticks)
            return len(rows)
        keep = rows >= 0
        if not keep.all():
            counters['unknown_unit'] += int(np.count_nonzero(~keep))
        keep &= self.section_keeps(rows, keep, section, now)
        last = np.where(keep, self.last_seq[rows], -1)
        known = last >= 0
        ahead = (sequence - last) % datagram.SEQUENCE_MODULUS
        late = known & ((ahead == 0) | (datagram.SEQUENCE_MODULUS - ahead <= MAX_SEQUENCE_GAP))
        if late.any():
            counters['out_of_order'] += int(np.count_nonzero(late))
            keep &= ~late
            known &= ~late
        # what the unit may have done since its last datagram, by the bridge's clock
        elapsed_s = now - self.last_seen_s[rows]
        with np.errstate(invalid='ignore'):
            jumped = known & ((ahead > MAX_SEQUENCE_GAP + elapsed_s * MAX_SAMPLE_RATE_HZ) | (
                np.abs(stamp_us - self.last_stamp_us[rows] - elapsed_s * 1e6)
                > MAX_STAMP_JUMP_US))
        if jumped.any():
            for k in np.flatnonzero(jumped):
                if not self.resynchronise(rows[k], ids[k], int(at(sequence, k)),
                                          float(at(stamp_us, k))):
                    keep[k] = False
        steady = known & ~jumped
        if self.candidate:
            for row in rows[steady]:
                self.candidate.pop(int(row), None)
        gaps = ahead[steady]
        if gaps.size and gaps.max() > 1:
            counters['missing'] += int(np.sum(gaps[gaps > 1] - 1))
        if not keep.all():
            rows, accel, proximity, temperature = (
                rows[keep], accel[keep], proximity[keep], temperature[keep])
            sequence, stamp_us = pick(sequence, keep), pick(stamp_us, keep)
        if not len(rows):
            return 0
        self.section_of[rows] = section
        self.accept(rows, sequence, stamp_us, accel, proximity, temperature, now, ticks)
        return len(rows)

    def steady_samples(self, rows, sequence, stamp_us, section, now):
        """
        Return True when every sample follows its unit's last by one, as the usual read's do.

        Known units of this section, each one sequence on and in time with it: nothing the
        full checks of take_samples would count, drop or follow (which they do otherwise).
        """
        if self.candidate or not len(rows) or rows.min() < 0:
            return False
        if np.count_nonzero(self.section_of[rows] != section):
            return False
        last = self.last_seq[rows]
        if np.count_nonzero((sequence - last) % datagram.SEQUENCE_MODULUS != 1) \
                or np.count_nonzero(last < 0):
            return False
        drift = stamp_us - self.last_stamp_us[rows] - (now - self.last_seen_s[rows]) * 1e6
        return not np.count_nonzero(np.abs(drift) > MAX_STAMP_JUMP_US)

    def accept(self, rows, sequence, stamp_us, accel, proximity, temperature, now,
               ticks=None):
        """
        Take samples that passed every check: the units' state, then the frame.

        ``ticks``: a section datagram's ticks since its section's last one (``put_tick``),
        None for version 1 samples (``put``).
        """
        self.counters['accepted'] += len(accel)
        self.last_seq[rows] = sequence
        # frozen: the same accelerometer and proximity counts as the unit's last sample
        # (axis by axis: cheaper than an all() along each row's three values)
        last = self.accel[rows]
        same = ((accel[:, 0] == last[:, 0]) & (accel[:, 1] == last[:, 1])
                & (accel[:, 2] == last[:, 2]) & (proximity == self.prox[rows]))
        counts = self.same_count[rows] + 1
        counts[~same] = 0
        self.same_count[rows] = counts
        self.last_seen_s[rows] = now
        self.last_stamp_us[rows] = stamp_us
        if ticks is None:
            self.put(rows, accel, proximity, temperature, now)
        else:
            self.put_tick(rows, accel, proximity, temperature, now, ticks)

    def put_tick(self, rows, accel, proximity, temperature, now, ticks):
        """
        Write a section datagram's samples into the frame; emit the frame once complete.

        They are one tick of the section's units, so they go into one frame whole. The
        frame in progress ends before them when it holds one of their units already (it
        is an earlier tick's), or when the section lost a tick since its last datagram
        (``ticks`` > 1: the frame holds the other sections' samples of the tick it lost).
        Split between two frames (its first unit's sample lost or dropped), a datagram
        would leave every frame after it holding most units' samples of the tick before.
        """
        if self.n_pending and (ticks > 1 or np.count_nonzero(self.pending[rows])):
            self.emit_frame(now)
        self.accel[rows] = accel
        self.prox[rows] = proximity
        self.temp[rows] = temperature
        self.pending[rows] = True
        self.n_pending += len(accel)
        if self.n_pending >= self.n_alive:
            self.emit_frame(now)

    def put(self, rows, accel, proximity, temperature, now):
        """
        Write version 1 samples into the frame, in order; emit each frame as it completes.

        As if one at a time: a unit already in the frame ends it before its new sample
        goes in (it is the next frame's), and the frame ends once every live unit is in.
        """
        start, count = 0, len(accel)
        while start < count:
            clash = self.pending[part_of(rows, start, count)]
            upto = count if not clash.any() else start + int(np.argmax(clash))
            if upto == start:
                self.emit_frame(now)     # a second sample before the others sent theirs
                continue
            end = min(upto, start + self.n_alive - self.n_pending)
            part = part_of(rows, start, end)
            self.accel[part] = accel[start:end]
            self.prox[part] = proximity[start:end]
            self.temp[part] = temperature[start:end]
            self.pending[part] = True
            self.n_pending += end - start
            start = end
            # the live units are counted once a frame, not on every sample
            if self.n_pending >= self.n_alive:
                self.emit_frame(now)

    def section_keeps(self, rows, keep, section, now):
        """
        Return which samples (of known units) come from their unit's section.

        A unit heard in another section (or in the other version) is dropped while it
        is live there (``other_section``); once it has been quiet there for
        SECTION_TIMEOUT_S, it is taken from the new one, with a log line.
        """
        known_rows = np.where(keep, rows, 0)
        was = np.where(keep, self.section_of[known_rows], section)
        moved = keep & (was != section) & (was != UNHEARD)
        if not moved.any():
            return np.ones(len(rows), bool)
        quiet_s = max(SECTION_TIMEOUT_S, self.settings.silence_timeout_s)
        stays = moved & (now - self.last_seen_s[known_rows] <= quiet_s)
        if stays.any():
            self.counters['other_section'] += int(np.count_nonzero(stays))
        follows = moved & ~stays
        if follows.any():
            self.steady.clear()      # a section's units are not what they were
            units = [self.su_ids[r] for r in known_rows[follows]]
            self.logger.warn(f'units {units} now come in {section_name(section)} (were in '
                             f'{section_name(int(was[follows][0]))}, quiet there for '
                             f'{quiet_s:g} s)')
        return ~stays

    def resynchronise(self, row, unit, sequence, stamp_us):
        """
        Take a datagram that jumps in sequence or time: True once the jump has lasted.

        A lone outlier (a corrupt counter, a clock glitch) is counted and dropped, and
        the unit's next regular datagram goes on as before; ``RESYNC_DATAGRAMS`` in a
        row that agree with each other (a unit restarted, its clock reset) are adopted.
        """
        row = int(row)
        candidate = self.candidate.get(row)
        follows = candidate is not None and 0 < (sequence - candidate[0]) \
            % datagram.SEQUENCE_MODULUS <= MAX_SEQUENCE_GAP \
            and abs(stamp_us - candidate[1]) <= MAX_STAMP_JUMP_US
        count = candidate[2] + 1 if follows else 1
        if count < RESYNC_DATAGRAMS:
            self.candidate[row] = (sequence, stamp_us, count)
            self.counters['jump'] += 1
            return False
        self.logger.warn(
            f'unit {unit} jumped from sequence {self.last_seq[row]} at '
            f'{self.last_stamp_us[row]:.0f} us to {sequence} at {stamp_us:.0f} us for {count} '
            'datagrams: following it')
        self.candidate.pop(row, None)
        return True

    def discover_samples(self, ids, now):
        """
        Take samples while the unit list is not fixed; return the ids from its end on.

        Each sample before the end counts as ``discovery``; None: all of them did. The
        sample that ends it is the first one taken: the first frame begins with it (left
        out, its unit's next sample would end every frame, the others' a tick late).
        """
        for k, unit in enumerate(ids.tolist()):
            self.discover(unit, now)
            if self.su_ids is not None:
                return ids[k:]
            self.counters['discovery'] += 1
        return None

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
        return (self.last_stamp_us < oldest_us) | (now - self.last_seen_s > quiet_s)

    def silence_bounds(self):
        """
        Return the limits of a live unit: (oldest stamp, us; longest quiet, s).

        The oldest stamp its last sample may have, and how long it may have been quiet:
        what silent() and all_alive() judge by.
        """
        heard = self.last_stamp_us[self.last_stamp_us != -math.inf]
        timeout_s = self.settings.silence_timeout_s
        middle = len(heard) // 2          # the upper median of an even count
        oldest_us = (np.partition(heard, middle)[middle] if len(heard) else -math.inf) \
            - timeout_s * 1e6
        return oldest_us, max(timeout_s, 0.5)

    def frozen(self):
        """Return which units' raw values have not changed for freeze_samples samples."""
        return self.same_count >= self.settings.freeze_samples

    def all_alive(self, now):
        """Return True when no unit is dead: silent() and frozen() would find none."""
        if self.same_count.max() >= self.settings.freeze_samples:
            return False
        oldest_us, quiet_s = self.silence_bounds()
        return bool(self.last_stamp_us.min() >= oldest_us
                    and now - self.last_seen_s.min() <= quiet_s)

    def emit_frame(self, now):
        """Hand on the frame of the samples so far (dead units' rows NaN); start the next."""
        if self.all_alive(now):
            n_dead = 0
        else:
            silent, frozen = self.silent(now), self.frozen()
            n_dead = int(np.count_nonzero(silent | frozen))
        accel = self.accel * np.float32(datagram.ACCEL_M_S2_PER_COUNT)
        prox = self.prox.copy()
        temp = None
        self.frame_count += 1
        if self.frame_count % self.settings.temperature_decimation == 0:
            temp = self.temp * np.float32(datagram.TEMPERATURE_C_PER_COUNT)
        if n_dead:
            # a dead unit's row is NaN, unless a silent one just sent this frame's sample
            invalid = (silent & ~self.pending) | frozen
            for values in (accel, prox) if temp is None else (accel, prox, temp):
                values[invalid] = np.nan
        self.on_frame(accel, prox, temp)
        self.counters['frames'] += 1
        self.pending[:] = False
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


def part_of(rows, start, end):
    """Return entries start..end of rows: an index array, or a slice of the rows."""
    if isinstance(rows, slice):
        return slice(rows.start + start, rows.start + end)
    return rows[start:end]


def first_repeat(ids, start):
    """Return the index after the longest run from start with no unit id twice."""
    run = ids[start:].tolist()
    if len(set(run)) == len(run):
        return len(ids)
    seen = set()
    for k, unit in enumerate(run):
        if unit in seen:
            return start + k
        seen.add(unit)
    return len(ids)


def section_name(section):
    return 'version 1 datagrams' if section == NO_SECTION else f'section {section}'


def at(values, k):
    """Return entry k of an array, or a scalar that stands for all of them."""
    return values[k] if np.ndim(values) else values


def tail(values, skip):
    return values[skip:] if np.ndim(values) else values


def pick(values, mask):
    return values[mask] if np.ndim(values) else values


class SteadySection:
    """
    A section whose last datagram was taken whole: its units' rows, sequence, time.

    ``rows`` is a slice where the section's units are rows in a row (the usual skin's
    sections, its units in id order), else an index array.
    """

    __slots__ = ('ids', 'rows', 'sequence', 'stamp_us', 'seen_s')

    def __init__(self, ids, rows, sequence, stamp_us, seen_s):
        self.ids, self.rows = ids, rows
        self.sequence, self.stamp_us, self.seen_s = sequence, stamp_us, seen_s
