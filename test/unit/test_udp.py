"""Many datagrams a system call: the sim's batches (sendmmsg) and the bridge's reads (recvmmsg)."""

import os
import socket

import numpy as np
import pytest
from skin_reflex.wire import datagram
from skin_reflex.wire.udp import (DatagramReceiver, DatagramSender, RECVMMSG, SENDMMSG,
                                  set_receive_buffer)

RMEM_MAX = '/proc/sys/net/core/rmem_max'

UNITS = np.array([1, 2, 3, 7, 300])


def sample(rng):
    return (rng.integers(datagram.ACCEL_COUNT_MIN, datagram.ACCEL_COUNT_MAX + 1, (len(UNITS), 3)),
            rng.integers(0, datagram.PROXIMITY_MAX_TICKS + 1, len(UNITS)),
            rng.integers(datagram.TEMPERATURE_MIN_COUNTS, datagram.TEMPERATURE_MAX_COUNTS + 1,
                         len(UNITS)))


def expected(sequence, stamp_us, accel, prox, temp):
    return [datagram.encode_fields(int(u), sequence, stamp_us, *map(int, a), int(p), int(t))
            for u, a, p, t in zip(UNITS, accel, prox, temp)]


def test_a_batch_holds_each_units_datagram_as_encode_fields_gives_it():
    batch = datagram.DatagramBatch(UNITS)
    rng = np.random.default_rng(3)
    for sequence in (1, 2, datagram.SEQUENCE_MODULUS + 5):
        accel, prox, temp = sample(rng)
        batch.encode(sequence, 10**12 + sequence, accel, prox, temp)
        data = bytes(batch.buffer)
        assert [data[a:b] for a, b in batch.rows] == expected(sequence, 10**12 + sequence,
                                                              accel, prox, temp)
        assert all(datagram.decode(data[a:b]).sequence == sequence % datagram.SEQUENCE_MODULUS
                   for a, b in batch.rows)


def receivers(count):
    socks = []
    for _ in range(count):
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(('127.0.0.1', 0))
        sock.settimeout(5.0)
        socks.append(sock)
    return socks


@pytest.mark.parametrize('use_sendmmsg', [True, False])
def test_each_datagram_reaches_its_units_port(use_sendmmsg):
    if use_sendmmsg and SENDMMSG is None:
        pytest.skip('no sendmmsg in this C library')
    a, b = receivers(2)
    port_a, port_b = a.getsockname()[1], b.getsockname()[1]
    # the first three units to one bridge, the others to another (skin branches)
    targets = [('localhost', port_a)] * 3 + [('127.0.0.1', port_b)] * 2
    batch = datagram.DatagramBatch(UNITS)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sender = DatagramSender(tx, batch, targets, use_sendmmsg=use_sendmmsg)
    assert (sender.sendmmsg is not None) == use_sendmmsg
    rng = np.random.default_rng(4)
    for sequence in (1, 2):
        accel, prox, temp = sample(rng)
        batch.encode(sequence, 1000 * sequence, accel, prox, temp)
        sender.send()
        want = expected(sequence, 1000 * sequence, accel, prox, temp)
        assert [a.recv(64) for _ in range(3)] == want[:3]
        assert [b.recv(64) for _ in range(2)] == want[3:]
    for sock in (a, b, tx):
        sock.close()


def test_a_target_per_datagram_is_required_and_a_closed_socket_raises():
    batch = datagram.DatagramBatch(UNITS)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    with pytest.raises(ValueError, match='5 datagrams but 2 targets'):
        DatagramSender(tx, batch, [('127.0.0.1', 9)] * 2)
    sender = DatagramSender(tx, batch, [('127.0.0.1', 9)] * 5)
    tx.close()
    with pytest.raises(OSError):
        sender.send()


def connected_pair():
    a, b = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
    a.bind(('127.0.0.1', 0))
    b.bind(('127.0.0.1', 0))
    a.connect(b.getsockname())
    b.connect(a.getsockname())
    a.setblocking(False)
    return a, b


@pytest.mark.skipif(RECVMMSG is None, reason='no recvmmsg in this C library')
def test_one_receive_reads_every_waiting_datagram_up_to_its_capacity():
    rx, tx = connected_pair()
    receiver = DatagramReceiver(4, size=64)
    assert receiver.receive(rx) == 0        # none waiting: no wait either
    sent = [bytes([k]) * (1 + 30 * k) for k in range(6)]    # 1, 31, 61, 91... bytes
    for data in sent:
        tx.send(data)
    assert receiver.receive(rx) == 4
    # a datagram longer than size is cut there, as recvfrom(size) cuts it
    assert [receiver.datagram(k) for k in range(4)] == [d[:64] for d in sent[:4]]
    assert receiver.lengths[:4].tolist() == [1, 31, 61, 64]
    assert receiver.receive(rx) == 2
    assert [receiver.datagram(k) for k in range(2)] == [d[:64] for d in sent[4:]]
    rx.close()
    with pytest.raises(OSError):
        receiver.receive(rx)
    tx.close()


@pytest.mark.skipif(not os.path.exists(RMEM_MAX), reason='Linux: net.core.rmem_max')
def test_the_receive_buffer_granted_is_the_one_asked_up_to_the_kernels_cap():
    cap = int(open(RMEM_MAX, encoding='ascii').read())
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        assert set_receive_buffer(sock, 65536) == 65536
        assert set_receive_buffer(sock, cap + 1024 * 1024) == cap
