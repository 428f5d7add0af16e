"""
skin_bridge: the skin's UDP datagrams in, 1 kHz skin frames out.

Publishes ``/skin/accel`` (Float32MultiArray, dims ``unit`` x ``axis``, m/s^2 in each
unit's frame), ``/skin/proximity`` (dims ``unit``, raw ticks) and ``/skin/temperature``
(dims ``unit``, deg C, every ``temperature_decimation`` frames), rows in the order of
the transient-local ``/skin/units`` (UInt16MultiArray of unit ids). The ids come from
the ``su_ids`` parameter or are discovered from the first ``discovery_s`` of traffic.

A frame goes out when every live unit has sent a new sample, or when a unit sends a
second sample before the others did. Rows of dead units (silent for
``silence_timeout_s`` or with values frozen for ``freeze_samples`` samples) are NaN.
Short, long, corrupt, wrong-version, out-of-range, unknown-unit, out-of-order and foreign
datagrams are counted and dropped; so is a unit's lone jump in sequence or time (a lasting
one is followed, with a log line); samples lost on the way are counted from the gaps in
each unit's sequence numbers; counters and unit health go out on ``/diagnostics`` at 1 Hz.
"""

import math
import os
import select
import socket
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
import rclpy
from rclpy.node import Node
from skin_reflex.core import packet
from skin_reflex.mmsg import DatagramReceiver, RECVMMSG
from skin_reflex.ros import messages
from skin_reflex.ros.node_main import run, StartupError, use_sim_time_by_default
from skin_reflex.ros.params import (declare_table, INTEGER_ARRAY, Param, SCHEDULING,
                                    skin_port)
from skin_reflex.ros.skin_branches import unit_label
from std_msgs.msg import UInt16MultiArray


# datagrams dropped as bad, each kind counted
BAD = ('short', 'long', 'checksum', 'magic', 'version', 'out_of_range', 'unknown_unit',
       'out_of_order', 'jump', 'foreign_sender')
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
# the other senders' datagrams are read at this pace at the most; the rest, dropped by
# the kernel, are counted from /proc/net/udp
OTHERS_PER_SECOND = 10_000
# the skin's datagrams read in one go before they are decoded (under the lock, once)
MAX_BATCH = 256
# missing: samples never received, from the gaps in each unit's sequence numbers
# received = accepted + discovery + every kind of BAD: each datagram is counted once
COUNTERS = ('received', 'accepted', 'discovery', 'frames', 'missing') + BAD


PARAMETERS = (
    Param('listen_address', '127.0.0.1', 'UDP address to listen on', read_only=True),
    Param('listen_port', 0, 'UDP port to listen on (0: 47800 + ROS_DOMAIN_ID, as kuka_sim '
          'sends to by default)', (0, 65535), read_only=True, resolve=skin_port),
    Param('su_ids', [], 'unit ids, in row order (empty: discover them)', read_only=True,
          list_type=INTEGER_ARRAY),
    Param('discovery_s', 0.2, 'how long to listen before the discovered unit list is fixed',
          (0.001, 60.0), read_only=True),
    Param('silence_timeout_s', 0.05, 'a unit silent for this long is dead', (0.001, 10.0)),
    Param('freeze_samples', 500, 'a unit whose raw values do not change for this many '
          'samples is dead', (2, 1_000_000)),
    Param('temperature_decimation', 100, 'publish temperature every N frames', (1, 100000),
          read_only=True),
    Param('sender_address', '', "take datagrams from this IP address only ('': from the "
          'first sender of a good datagram; another one is adopted when it has been silent '
          f'for {SENDER_TIMEOUT_S:g} s)', read_only=True),
    Param('branch', '', "this bridge's skin branch, when several bridges (each its own "
          "port) share the skin topics: its unit dimension is unit:<branch>; '': the one "
          'bridge of the skin (see skin_reflex.ros.skin_branches)', read_only=True),
    *SCHEDULING,
)


class SkinBridge(Node):
    """Decodes skin datagrams and publishes skin frames."""

    def __init__(self):
        super().__init__('skin_bridge')
        use_sim_time_by_default(self)
        p = declare_table(self, PARAMETERS)
        self.address, self.port = p['listen_address'], p['listen_port']
        su_ids = p['su_ids']
        self.discovery_s = p['discovery_s']
        self.silence_timeout_s = p['silence_timeout_s']
        self.freeze_samples = p['freeze_samples']
        self.temperature_decimation = p['temperature_decimation']
        self.sender_address = p['sender_address']
        self.unit_label = unit_label(p['branch'].strip())
        self.sender = None            # (address, port) of the skin
        self.sender_seen_s = -math.inf
        self.foreign_logged_s = -math.inf
        self.add_post_set_parameters_callback(self.on_parameters_set)
        self.counters = dict.fromkeys(COUNTERS, 0)
        self.lock = threading.Lock()
        self.units_pub = self.create_publisher(UInt16MultiArray, messages.SKIN_UNITS,
                                               messages.LATCHED)
        # a deep history: a recorder that falls behind for a moment loses no frame
        self.accel_pub = self.create_publisher(messages.Float32MultiArray, messages.SKIN_ACCEL,
                                               messages.RECORDING)
        self.prox_pub = self.create_publisher(messages.Float32MultiArray,
                                              messages.SKIN_PROXIMITY, messages.RELIABLE)
        self.temp_pub = self.create_publisher(messages.Float32MultiArray,
                                              messages.SKIN_TEMPERATURE, messages.RELIABLE)
        self.diag_pub = self.create_publisher(DiagnosticArray, messages.DIAGNOSTICS, 10)
        self.su_ids = None
        # called with (accel, prox) of every frame, in the receive thread, and with the unit
        # list when it is set: the reflex mixer when both run in one process (reflex_path)
        self.frame_listeners = []
        self.unit_listeners = []
        self.discovered = set()
        self.discovery_start_s = None
        if su_ids:
            if len(set(su_ids)) != len(su_ids) or min(su_ids) < 0 or max(su_ids) > 65535:
                raise StartupError(f'su_ids must be distinct ids 0..65535, got {su_ids}')
            self.set_units(list(su_ids))
        try:
            self.socket = self.open_socket()
        except OSError as err:
            raise StartupError(f'cannot listen on {self.address}:{self.port}: {err}') from None
        # once the skin's sender is known, its datagrams come on a socket connected to it,
        # and the kernel keeps everyone else's in the first one: a flood from another
        # sender fills that socket's queue, not the skin's (see others_loop)
        self.skin_socket = None
        # the skin's socket is read by recvmmsg where there is one: a batch a system call
        self.receiver = DatagramReceiver(MAX_BATCH) if RECVMMSG is not None else None
        self.old_sockets = []
        self.listen_drops = 0
        self.diag_timer = self.create_timer(1.0, self.publish_diagnostics)
        self.running = True
        self.thread = threading.Thread(target=self.receive_loop, daemon=True)
        self.thread.start()
        self.others_thread = threading.Thread(target=self.others_loop, daemon=True)
        self.others_thread.start()
        self.get_logger().info(f'listening on {self.address}:{self.port}, units '
                               f'{self.su_ids if self.su_ids else "to be discovered"}')

    def set_units(self, su_ids):
        n = len(su_ids)
        self.su_ids = list(su_ids)
        self.row = {u: i for i, u in enumerate(self.su_ids)}
        # per unit, in plain lists: one datagram costs a few list stores, no numpy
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
        self.units_msg = messages.to_multiarray(np.array(self.su_ids), (self.unit_label,),
                                                UInt16MultiArray)
        self.units_pub.publish(self.units_msg)
        for listener in self.unit_listeners:
            listener(self.units_msg)
        # the frames are published as CDR bytes: their layout is fixed by the unit list
        self.accel_layout = messages.skin_frame_layout(n, (self.unit_label, 'axis'))
        self.unit_layout = messages.skin_frame_layout(n, (self.unit_label,))

    # --- receiving -----------------------------------------------------------------------

    def open_socket(self, peer=None):
        """Return a UDP socket on the listening address, connected to peer if given."""
        if peer is None:
            # SO_REUSEADDR lets any socket that sets it share a UDP port, another bridge's
            # too (which would take the skin's datagrams from this one): a plain bind
            # first finds a port that someone holds
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
                probe.bind((self.address, self.port))
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # the connected socket shares the port with the first: both allow it
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 * 1024 * 1024)
        sock.bind((self.address, self.port))
        if peer is not None:
            sock.connect(peer)
        # non-blocking: one system call a datagram (a socket with a timeout polls first)
        sock.setblocking(False)
        return sock

    def receive_loop(self):
        """Take the skin's datagrams: from the listening socket until its sender is known."""
        poller, polled = None, None
        while self.running and rclpy.ok():
            sock = self.skin_socket or self.socket
            if sock is not polled:
                poller, polled = select.poll(), sock
                poller.register(sock, select.POLLIN)
            if not poller.poll(100):
                continue
            # what came since the last wake-up, at once (a frame is a burst of datagrams)
            if not self.take(self.read_batch(sock, MAX_BATCH)):
                return

    def read_batch(self, sock, limit):
        """
        Return up to limit (datagram, sender) pairs waiting in a socket, without waiting.

        The skin's own socket is read in one system call where recvmmsg is there (up to
        MAX_BATCH): it is connected, so every datagram in it is the skin's.
        """
        batch = []
        try:
            if sock is self.skin_socket and self.receiver is not None:
                count = self.receiver.receive(sock)
                return [(self.receiver.datagram(k), self.sender) for k in range(count)]
            while len(batch) < limit:
                try:
                    batch.append(sock.recvfrom(256))
                except BlockingIOError:     # none left
                    break
        except OSError:
            if self.running and sock is self.skin_socket:
                self.get_logger().error('skin socket failed', throttle_duration_sec=5.0)
        return batch

    def others_loop(self):
        """
        Count the datagrams of other senders, and adopt a new skin once the old is silent.

        They are read at a bounded pace (OTHERS_PER_SECOND at the most): what the kernel
        drops from their queue meanwhile is counted too (``/proc/net/udp``), so a flood
        costs the bridge little CPU and the skin's socket loses nothing to it.
        """
        while self.running and rclpy.ok():
            if self.skin_socket is None:
                time.sleep(0.05)
                continue
            # another sender's, or the skin's own queued before it was connected, or a new
            # skin after a silence
            if not self.take(self.read_batch(self.socket, OTHERS_PER_SECOND // 100)):
                return
            time.sleep(0.01)

    def take(self, batch):
        """
        Decode the skin's datagrams of a batch, count and drop other senders'.

        ``batch`` is a list of (datagram, sender); returns False when shutting down.
        """
        now = time.monotonic()
        try:
            with self.lock:
                for data, sender in batch:
                    if sender != self.sender and self.foreign(sender, now):
                        self.counters['received'] += 1
                        self.counters['foreign_sender'] += 1
                    else:
                        self.on_datagram(data, now, sender)
        except Exception:  # noqa: B902  the context may go away while shutting down
            if self.running and rclpy.ok():
                raise
            return False
        return True

    def on_datagram(self, data, now, sender=None):
        """Decode one datagram (received at monotonic time now); publish complete frames."""
        self.counters['received'] += 1
        try:
            unit, sequence, stamp_us, ax, ay, az, prox, temp = packet.decode_fields(data)
        except packet.PacketError as err:
            self.counters[err.kind] += 1
            return
        if sender != self.sender:
            self.adopt_sender(sender)
        self.sender_seen_s = now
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
            ahead = (sequence - last) % packet.SEQUENCE_MODULUS
            if ahead == 0 or packet.SEQUENCE_MODULUS - ahead <= MAX_SEQUENCE_GAP:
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
            self.publish_frame(now)
        self.accel[i] = (ax, ay, az)
        self.prox[i] = prox
        self.temp[i] = temp
        self.pending[i] = True
        self.n_pending += 1
        # the live units are counted once a frame, not on every datagram
        if self.n_pending >= self.n_alive:
            self.publish_frame(now)

    def resynchronise(self, i, unit, sequence, stamp_us):
        """
        Take a datagram that jumps in sequence or time: True once the jump has lasted.

        A lone outlier (a corrupt counter, a clock glitch) is counted and dropped, and
        the unit's next regular datagram goes on as before; ``RESYNC_DATAGRAMS`` in a
        row that agree with each other (a unit restarted, its clock reset) are adopted.
        """
        candidate = self.candidate[i]
        follows = candidate is not None and 0 < (sequence - candidate[0]) \
            % packet.SEQUENCE_MODULUS <= MAX_SEQUENCE_GAP \
            and abs(stamp_us - candidate[1]) <= MAX_STAMP_JUMP_US
        count = candidate[2] + 1 if follows else 1
        if count < RESYNC_DATAGRAMS:
            self.candidate[i] = (sequence, stamp_us, count)
            self.counters['jump'] += 1
            return False
        self.get_logger().warn(
            f'unit {unit} jumped from sequence {self.last_seq[i]} at {self.last_stamp_us[i]} '
            f'us to {sequence} at {stamp_us} us for {count} datagrams: following it')
        self.candidate[i] = None
        return True

    def foreign(self, sender, now):
        """Return True when a datagram from sender (not the skin's) is to be dropped."""
        if self.sender_address:
            refused = sender is not None and sender[0] != self.sender_address
        else:
            refused = now - self.sender_seen_s < SENDER_TIMEOUT_S
        if refused and now - self.foreign_logged_s >= 10.0:
            # the logger's own throttle costs microseconds a call: too much for a flood
            self.foreign_logged_s = now
            self.get_logger().warn(
                f'datagrams from {sender[0]}:{sender[1]} dropped: the skin sends from '
                f'{self.skin_sender_text()} ({self.counters["foreign_sender"] + 1} dropped '
                'so far)')
        return refused

    def skin_sender_text(self):
        if self.sender is None:
            return self.sender_address or 'nowhere yet'
        return f'{self.sender[0]}:{self.sender[1]}'

    def adopt_sender(self, sender):
        """Take sender as the skin's, on a socket of its own; a new one starts afresh."""
        if sender is not None and not self.sender_address:
            try:
                connected = self.open_socket(sender)
                if self.skin_socket is not None:
                    self.old_sockets.append(self.skin_socket)   # closed at the end
                self.skin_socket = connected
            except OSError as err:
                self.get_logger().error(f'cannot connect to the skin at {sender}: {err}')
        if self.sender is not None:
            self.get_logger().warn(f'the skin now sends from {sender[0]}:{sender[1]} (was '
                                   f'{self.skin_sender_text()}, silent for '
                                   f'{SENDER_TIMEOUT_S:g} s)')
            if self.su_ids is not None:
                self.last_seq = [None] * len(self.su_ids)
        elif sender is not None:
            self.get_logger().info(f'skin datagrams from {sender[0]}:{sender[1]}')
        self.sender = sender

    def discover(self, unit_id, now):
        if self.discovery_start_s is None:
            self.discovery_start_s = now
        self.discovered.add(unit_id)
        if now - self.discovery_start_s >= self.discovery_s:
            self.set_units(sorted(self.discovered))
            self.get_logger().info(f'discovered {len(self.su_ids)} units: {self.su_ids}')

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
        oldest_us = (heard[len(heard) // 2] if heard else -math.inf) \
            - self.silence_timeout_s * 1e6
        return oldest_us, max(self.silence_timeout_s, 0.5)

    def frozen(self):
        """Return which units' raw values have not changed for freeze_samples samples."""
        return np.array(self.same_count) >= self.freeze_samples

    def all_alive(self, now):
        """
        Return True when no unit is dead: silent() and frozen() would find none.

        The usual frame's question, in a few Python operations: the arrays of both
        are made only when some unit may be dead.
        """
        if max(self.same_count) >= self.freeze_samples:
            return False
        oldest_us, quiet_s = self.silence_bounds()
        return (min(self.last_stamp_us) >= oldest_us
                and now - min(self.last_seen_s) <= quiet_s)

    def publish_frame(self, now):
        if self.all_alive(now):
            n_dead = 0
        else:
            silent, frozen = self.silent(now), self.frozen()
            n_dead = int(np.count_nonzero(silent | frozen))
        accel = np.array(self.accel, dtype=np.float32) * np.float32(packet.ACCEL_M_S2_PER_COUNT)
        prox = np.array(self.prox, dtype=np.float32)
        temp = None
        self.frame_count += 1
        if self.frame_count % self.temperature_decimation == 0:
            temp = np.array(self.temp, dtype=np.float32) * np.float32(
                packet.TEMPERATURE_C_PER_COUNT)
        if n_dead:
            # a dead unit's row is NaN, unless a silent one just sent this frame's sample
            invalid = (silent & ~np.array(self.pending)) | frozen
            for values in (accel, prox) if temp is None else (accel, prox, temp):
                values[invalid] = np.nan
        self.accel_pub.publish(self.accel_layout.encode(data=accel.reshape(-1)))
        self.prox_pub.publish(self.unit_layout.encode(data=prox))
        for listener in self.frame_listeners:
            listener(accel, prox)     # a node of this process (reflex_path): no DDS hop
        if temp is not None:
            self.temp_pub.publish(self.unit_layout.encode(data=temp))
        self.counters['frames'] += 1
        self.pending = [False] * len(self.su_ids)
        self.n_pending = 0
        self.n_alive = max(len(self.su_ids) - n_dead, 1)

    def on_parameters_set(self, parameters):
        with self.lock:
            for p in parameters:
                if p.name in ('silence_timeout_s', 'freeze_samples'):
                    setattr(self, p.name, p.value)

    # --- health ----------------------------------------------------------------------------

    def count_kernel_drops(self):
        """Count what the kernel dropped from the other senders' queue (Linux only)."""
        try:
            drops = udp_drops(self.socket)
        except (OSError, ValueError, IndexError):
            return
        if self.skin_socket is not None and drops > self.listen_drops:
            new = drops - self.listen_drops
            self.counters['received'] += new
            self.counters['foreign_sender'] += new
        self.listen_drops = drops

    def publish_diagnostics(self):
        with self.lock:
            self.count_kernel_drops()
            now = time.monotonic()
            counters = dict(self.counters)
            dropped = sum(counters[k] for k in BAD)
            units = []
            if self.su_ids is not None:
                silent, frozen = self.silent(now), self.frozen()
                for i, unit in enumerate(self.su_ids):
                    if frozen[i]:
                        level, text = DiagnosticStatus.ERROR, 'dead: values frozen'
                    elif silent[i]:
                        quiet_s = now - self.last_seen_s[i]
                        level = DiagnosticStatus.ERROR
                        text = ('dead: never heard' if not np.isfinite(quiet_s)
                                else f'dead: silent for {quiet_s:.3f} s')
                    else:
                        level, text = DiagnosticStatus.OK, 'alive'
                    units.append(DiagnosticStatus(
                        level=level, name=f'{self.get_name()}: unit {unit}', message=text,
                        hardware_id=f'su_{unit}'))
        summary = DiagnosticStatus(
            level=DiagnosticStatus.WARN if dropped else DiagnosticStatus.OK,
            # named after the node: several bridges (skin branches) stay apart
            name=f'{self.get_name()}{DATAGRAMS_STATUS}',
            message=f'{counters["received"]} received, {dropped} dropped',
            values=[KeyValue(key=k, value=str(v)) for k, v in counters.items()])
        msg = DiagnosticArray(status=[summary] + units)
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(msg)

    def close(self):
        self.running = False
        self.thread.join(timeout=1.0)
        self.others_thread.join(timeout=1.0)
        for sock in [self.socket, self.skin_socket] + self.old_sockets:
            if sock is not None:
                sock.close()


def udp_drops(sock):
    """Return how many datagrams the kernel dropped from a socket's full queue."""
    inode = str(os.fstat(sock.fileno()).st_ino)
    with open('/proc/net/udp', encoding='ascii') as table:
        for line in table:
            fields = line.split()
            if len(fields) > 12 and fields[9] == inode:
                return int(fields[-1])
    raise ValueError('socket not in /proc/net/udp')


DATAGRAMS_STATUS = ': datagrams'   # a bridge's summary status: "<node name>: datagrams"


def datagram_counters(msg):
    """Return {bridge node name: {counter: value}} of a /diagnostics message."""
    return {status.name[:-len(DATAGRAMS_STATUS)]: {kv.key: int(kv.value)
                                                   for kv in status.values}
            for status in msg.status if status.name.endswith(DATAGRAMS_STATUS)}


def main(args=None):
    return run(SkinBridge, args)


if __name__ == '__main__':
    raise SystemExit(main())
