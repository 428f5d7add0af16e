"""
skin_bridge: the skin's UDP datagrams in, 1 kHz skin frames out.

Publishes ``/skin/accel`` (Float32MultiArray, dims ``unit`` x ``axis``, m/s^2 in each
unit's frame), ``/skin/proximity`` (dims ``unit``, raw ticks) and ``/skin/temperature``
(dims ``unit``, deg C, every ``temperature_decimation`` frames), rows in the order of
the transient-local ``/skin/units`` (UInt16MultiArray of unit ids). The ids come from
the ``su_ids`` parameter or are discovered from the first ``discovery_s`` of traffic.
How datagrams become frames, and which are dropped, is ``core.frame_assembly``'s; this
node holds the sockets, the skin's sender and the publishers. Counters and unit health
go out on ``/diagnostics`` at 1 Hz.
"""

import os
import select
import socket
import threading
import time
import traceback

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rclpy.node import Node
from skin_reflex.core.frame_assembly import BAD, FrameAssembler, SENDER_TIMEOUT_S
from skin_reflex.ros import messages
from skin_reflex.ros.messages import DATAGRAMS_STATUS
from skin_reflex.ros.node_main import run, StartupError, use_sim_time_by_default
from skin_reflex.ros.parameters.schema import declare_table
from skin_reflex.ros.parameters.tables import SKIN_BRIDGE
from skin_reflex.ros.skin_branches import unit_label
from skin_reflex.wire.udp import DatagramReceiver, RECVMMSG, set_receive_buffer
from std_msgs.msg import UInt16MultiArray

# the other senders' datagrams are read at this pace at the most; the rest, dropped by
# the kernel, are counted from /proc/net/udp
OTHERS_PER_SECOND = 10_000
# the skin's datagrams read in one go before they are decoded (under the lock, once)
MAX_BATCH = 256
# the longest datagram read whole: UDP's largest (a section of 4000 units is 48,022 bytes)
MAX_DATAGRAM = 65536


class SkinBridge(Node):
    """Decodes skin datagrams and publishes skin frames."""

    def __init__(self, **node_options):
        super().__init__('skin_bridge', **node_options)
        use_sim_time_by_default(self)
        self.settings = p = declare_table(self, SKIN_BRIDGE)
        self.address, self.port = p.listen_address, p.listen_port
        self.unit_label = unit_label(p.branch.strip())
        self.sender = None            # (address, port) of the skin
        self.sender_seen_s = -float('inf')
        self.foreign_logged_s = -float('inf')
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
        # called in the receive thread with (accel, prox, frames) of the newest frame of a
        # read that drained the socket (frames: how many came since the one handed before),
        # and with the unit list when it is set: the reflex mixer when both run in one
        # process (reflex_path)
        self.frame_listeners = []
        self.emitted = []        # the frames of the datagrams being taken: (accel, prox, temp)
        self.unhanded = 0        # frames since the last one handed on
        self.unit_listeners = []
        self.units_msg = None
        self.frame_number = 0         # frames since the last one published on /skin/*
        self.frames = FrameAssembler(p, self.get_logger(), self.publish_units,
                                     self.keep_frame)
        self.counters = self.frames.counters
        su_ids = list(p.su_ids)
        if su_ids:
            if len(set(su_ids)) != len(su_ids) or min(su_ids) < 0 or max(su_ids) > 65535:
                raise StartupError(f'su_ids must be distinct ids 0..65535, got {su_ids}')
            self.frames.set_units(su_ids)
        try:
            self.socket = self.open_socket()
        except OSError as err:
            raise StartupError(f'cannot listen on {self.address}:{self.port}: {err}') from None
        # once the skin's sender is known, its datagrams come on a socket connected to it,
        # and the kernel keeps everyone else's in the first one: a flood from another
        # sender fills that socket's queue, not the skin's (see others_loop)
        self.skin_socket = None
        # the skin's socket is read by recvmmsg where there is one: a batch a system call
        self.receiver = DatagramReceiver(MAX_BATCH, MAX_DATAGRAM) if RECVMMSG is not None \
            else None
        self.old_sockets = []
        self.listen_drops = 0
        self.diag_timer = self.create_timer(1.0, self.publish_diagnostics)
        self.running = True
        self.thread = threading.Thread(target=self.receive_loop, daemon=True)
        self.thread.start()
        self.others_thread = threading.Thread(target=self.others_loop, daemon=True)
        self.others_thread.start()
        self.get_logger().info(f'listening on {self.address}:{self.port}, units '
                               f'{su_ids if su_ids else "to be discovered"}')

    @property
    def su_ids(self):
        return self.frames.su_ids

    # --- what goes out -------------------------------------------------------------------

    def publish_units(self, su_ids):
        """Announce the unit list (transient local); the frames' layout follows from it."""
        n = len(su_ids)
        self.units_msg = messages.to_multiarray(np.array(su_ids), (self.unit_label,),
                                                UInt16MultiArray)
        self.units_pub.publish(self.units_msg)
        for listener in self.unit_listeners:
            listener(self.units_msg)
        # the frames are published as CDR bytes: their layout is fixed by the unit list
        self.accel_layout = messages.skin_frame_layout(n, (self.unit_label, 'axis'))
        self.unit_layout = messages.skin_frame_layout(n, (self.unit_label,))

    def keep_frame(self, accel, prox, temp):
        """Keep a complete frame of the datagrams being taken (``emit`` sends it on)."""
        self.emitted.append((accel, prox, temp))

    def emit(self, drained):
        """
        Publish the frames of a read in order, and hand the newest on as it goes out.

        Every frame is published (every skin_topic_decimation-th on /skin/accel and
        /skin/proximity). A read that ``drained`` the socket hands its newest frame on,
        right after it is published (a node of this process: no DDS hop); one that left
        datagrams waiting hands none. The reflex reacts to the newest frame of those that
        came, as the mixer on DDS does: after a stall the frames queued in the kernel are
        all published, but a reflex that took each in turn acted on the skin of seconds
        before (a touch reacted to 1.4 s late) and sent its commands in a burst.
        """
        frames, self.emitted = self.emitted, []
        newest = len(frames) - 1 if drained and self.frame_listeners else None
        for k, (accel, prox, temp) in enumerate(frames):
            self.frame_number += 1
            if self.frame_number >= self.settings.skin_topic_decimation:
                self.frame_number = 0
                self.accel_pub.publish(self.accel_layout.encode(data=accel.reshape(-1)))
                self.prox_pub.publish(self.unit_layout.encode(data=prox))
            self.unhanded += 1
            if k == newest:
                for listener in self.frame_listeners:
                    listener(accel, prox, self.unhanded)
                self.unhanded = 0
            if temp is not None:
                self.temp_pub.publish(self.unit_layout.encode(data=temp))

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
        asked = self.settings.receive_buffer_bytes
        granted = set_receive_buffer(sock, asked)
        if granted < asked and peer is None:
            self.get_logger().warn(
                f'the skin socket has a receive buffer of {granted} bytes, not the {asked} '
                'asked (receive_buffer_bytes; the kernel caps it at net.core.rmem_max): a '
                'stall of the bridge longer than the buffer holds loses samples (sudo sysctl '
                f'-w net.core.rmem_max={asked})')
        sock.bind((self.address, self.port))
        if peer is not None:
            sock.connect(peer)
        # non-blocking: one system call a datagram (a socket with a timeout polls first)
        sock.setblocking(False)
        return sock

    def receive_loop(self):
        """Take the skin's datagrams: from the listening socket until its sender is known."""
        poller, polled = None, None
        while self.running and self.context.ok():
            sock = self.skin_socket or self.socket
            if sock is not polled:
                poller, polled = select.poll(), sock
                poller.register(sock, select.POLLIN)
            if not poller.poll(100):
                continue
            # what came since the last wake-up, at once (a frame is a burst of datagrams)
            batch = self.read_batch(sock, MAX_BATCH)
            # fewer than a full read: none left waiting, the newest frame is fresh
            if not self.take(batch, drained=len(batch) < MAX_BATCH):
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
                    batch.append(sock.recvfrom(MAX_DATAGRAM))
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
        while self.running and self.context.ok():
            if self.skin_socket is None:
                time.sleep(0.05)
                continue
            # another sender's, or the skin's own queued before it was connected, or a new
            # skin after a silence
            if not self.take(self.read_batch(self.socket, OTHERS_PER_SECOND // 100)):
                return
            time.sleep(0.01)

    def take(self, batch, drained=False):
        """
        Decode the skin's datagrams of a batch, count and drop other senders'.

        ``batch`` is a list of (datagram, sender); ``drained``: no datagram of the skin
        waits after it (its newest frame goes to the reflex, ``emit``). Returns False when
        shutting down.
        """
        now = time.monotonic()
        frames = self.frames
        try:
            with self.lock:
                skin = []           # the skin's datagrams, taken together
                for data, sender in batch:
                    if sender != self.sender:
                        if self.foreign(sender, now):
                            self.counters['received'] += 1
                            self.counters['foreign_sender'] += 1
                            continue
                        if frames.readable(data):
                            # a new skin from its first datagram that can be read
                            self.take_skin(skin, now)
                            skin = []
                            self.adopt_sender(sender)
                    skin.append(data)
                self.take_skin(skin, now)
                self.emit(drained)
        except Exception:  # noqa: B902  one bad read must not end the skin's frames
            if not (self.running and self.context.ok()):
                return False      # the context went away while shutting down
            self.get_logger().error(f'datagrams not taken:\n{traceback.format_exc()}',
                                    throttle_duration_sec=2.0)
        return True

    def take_skin(self, datagrams, now):
        """Hand the skin's datagrams to the frames (lock held); one read is a sign of life."""
        if self.frames.take_datagrams(datagrams, now):
            self.sender_seen_s = now

    def foreign(self, sender, now):
        """Return True when a datagram from sender (not the skin's) is to be dropped."""
        if self.settings.sender_address:
            refused = sender is not None and sender[0] != self.settings.sender_address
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
            return self.settings.sender_address or 'nowhere yet'
        return f'{self.sender[0]}:{self.sender[1]}'

    def adopt_sender(self, sender):
        """Take sender as the skin's, on a socket of its own; a new one starts afresh."""
        if sender is not None and not self.settings.sender_address:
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
            self.frames.forget_sequences()
        elif sender is not None:
            self.get_logger().info(f'skin datagrams from {sender[0]}:{sender[1]}')
        self.sender = sender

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
            counters = dict(self.counters)
            health = self.frames.unit_health(time.monotonic())
        dropped = sum(counters[k] for k in BAD)
        units = [DiagnosticStatus(
            level=DiagnosticStatus.ERROR if dead else DiagnosticStatus.OK,
            name=f'{self.get_name()}: unit {unit}', message=text, hardware_id=f'su_{unit}')
            for unit, dead, text in health]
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


def main(args=None):
    return run(SkinBridge, args)


if __name__ == '__main__':
    raise SystemExit(main())
