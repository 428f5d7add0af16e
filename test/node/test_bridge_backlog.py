"""
A bridge behind its skin hands the reflex its newest frame, not each queued one in turn.

A busy machine stalls the bridge; the skin's datagrams queue in the kernel meanwhile. A
reflex that took the queued frames one by one acted on the skin of a second before (seen:
a touch reacted to 1.4 s late, after the hand had gone). Here the real skin_bridge node
runs in this process with a listener in the place of reflex_path's mixer; the test holds
the bridge's lock (its receive thread waits, as a stalled one does), sends a burst of
frames over real UDP, and lets go.
"""

import socket
import threading
import time

import pytest
import rclpy
from skin_reflex.nodes.skin_bridge import SkinBridge
from skin_reflex.wire import datagram
from skin_reflex.wire.datagram import SkinSample

UNITS = [3, 7, 11]
FRAMES = 50     # 150 datagrams: within the kernel's default socket buffer


@pytest.fixture(scope='module')
def bridge(domain_id):
    context = rclpy.Context()
    port = 43000 + domain_id
    rclpy.init(context=context, domain_id=domain_id, args=[
        '--ros-args', '-p', 'use_sim_time:=false', '-p', f'listen_port:={port}',
        '-p', f'su_ids:={UNITS}'])
    node = SkinBridge(context=context)
    handed, came = [], threading.Event()

    def listener(accel, prox, frames):
        handed.append((prox.copy(), frames))
        came.set()

    node.frame_listeners.append(listener)
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    yield node, sender, port, handed, came
    sender.close()
    node.close()
    node.destroy_node()
    rclpy.shutdown(context=context)


def send_frames(sender, port, first, count):
    """Send frames first .. first+count-1; frame k's proximity is k, k+1, k+2."""
    for k in range(first, first + count):
        for row, unit in enumerate(UNITS):
            sender.sendto(datagram.encode(SkinSample(unit, k, k * 1000, (k % 2, 0, 256),
                                                     k + row, 2500)), ('127.0.0.1', port))


def test_after_a_stall_the_reflex_is_handed_the_newest_frame_alone(bridge):
    node, sender, port, handed, came = bridge
    for first in range(1, 100, 5):         # the units are known, the skin is going
        send_frames(sender, port, first, 5)
        if came.wait(0.2):
            break
    assert came.is_set(), 'no frame handed on'
    first = first + 5
    time.sleep(0.5)                         # the warm-up's frames all handed
    with node.lock:                          # the receive thread stalls at the next batch
        came.clear()
        send_frames(sender, port, first, FRAMES)
    last = first + FRAMES - 1
    deadline = time.monotonic() + 10.0
    while not (handed and handed[-1][0][0] == last) and time.monotonic() < deadline:
        came.wait(0.1)
        came.clear()
    burst = [(prox, frames) for prox, frames in handed if prox[0] >= first]
    assert burst and burst[-1][0][0] == last, handed[-3:]
    # the burst's newest, and before it at most the newest of the read the receive thread
    # had begun when it stalled; each counting the frames it superseded: never each frame
    assert len(burst) <= 2, [frames for _, frames in burst]
    # (and any of the warm-up's that were published but superseded before the stall)
    assert FRAMES <= sum(frames for _, frames in burst) <= FRAMES + 5, burst
