"""
Many UDP datagrams in one system call: Linux's sendmmsg and recvmmsg, through ctypes.

A real skin sends one UDP datagram per unit and sample, and so does the sim: 15 a
millisecond for the default robot, each ``socket.sendto`` or ``recvfrom`` a call of Python
and a system call; Linux's ``sendmmsg`` sends the same datagrams, to the same addresses, in one
call, and ``recvmmsg`` reads every datagram waiting in a socket into one buffer (glibc's,
through ctypes; the standard library has no binding). Where they are missing the
datagrams go one ``sendto`` or ``recvfrom`` at a time (``SENDMMSG``, ``RECVMMSG`` None).
"""

import ctypes
import ctypes.util
import errno
import os
import socket
import sys

import numpy as np


class _IoVec(ctypes.Structure):
    _fields_ = [('iov_base', ctypes.c_void_p), ('iov_len', ctypes.c_size_t)]


class _MsgHdr(ctypes.Structure):
    _fields_ = [('msg_name', ctypes.c_void_p), ('msg_namelen', ctypes.c_uint32),
                ('msg_iov', ctypes.POINTER(_IoVec)), ('msg_iovlen', ctypes.c_size_t),
                ('msg_control', ctypes.c_void_p), ('msg_controllen', ctypes.c_size_t),
                ('msg_flags', ctypes.c_int)]


class _MMsgHdr(ctypes.Structure):
    _fields_ = [('msg_hdr', _MsgHdr), ('msg_len', ctypes.c_uint)]


class _SockAddrIn(ctypes.Structure):
    _fields_ = [('sin_family', ctypes.c_ushort), ('sin_port', ctypes.c_uint16),
                ('sin_addr', ctypes.c_uint8 * 4), ('sin_zero', ctypes.c_uint8 * 8)]


def _libc_function(name, argtypes):
    try:
        libc = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6', use_errno=True)
        function = getattr(libc, name)
    except (OSError, AttributeError):
        return None
    function.argtypes = argtypes
    function.restype = ctypes.c_int
    return function


# int sendmmsg(int fd, struct mmsghdr *msgvec, unsigned int vlen, int flags)
SENDMMSG = _libc_function('sendmmsg', [ctypes.c_int, ctypes.c_void_p, ctypes.c_uint,
                                       ctypes.c_int])
# int recvmmsg(int fd, struct mmsghdr *msgvec, unsigned int vlen, int flags,
#              struct timespec *timeout)
RECVMMSG = _libc_function('recvmmsg', [ctypes.c_int, ctypes.c_void_p, ctypes.c_uint,
                                       ctypes.c_int, ctypes.c_void_p])
MSG_DONTWAIT = 0x40


class DatagramSender:
    """
    Send the datagrams of a ``packet.DatagramBatch``, row k to ``targets[k]``.

    ``sock`` is an IPv4 UDP socket; ``targets`` (host, port) pairs, resolved once here.
    ``send`` raises OSError as ``sendto`` does.
    """

    def __init__(self, sock, batch, targets, use_sendmmsg=True):
        self.sock = sock
        self.batch = batch
        self.targets = [(socket.gethostbyname(host), port) for host, port in targets]
        if len(self.targets) != len(batch.rows):
            raise ValueError(f'{len(batch.rows)} datagrams but {len(self.targets)} targets')
        self.sendmmsg = SENDMMSG if use_sendmmsg else None
        if self.sendmmsg is not None:
            self._prepare()

    def _prepare(self):
        n = len(self.targets)
        # ctypes memory over the batch's numpy buffer: the datagrams are sent from where
        # DatagramBatch.encode writes them
        records = self.batch.records
        base = records.ctypes.data
        self._keep = records       # the buffer outlives the message headers
        self.addresses = (_SockAddrIn * n)()
        self.iovecs = (_IoVec * n)()
        self.messages = (_MMsgHdr * n)()
        for k, ((host, port), (start, end)) in enumerate(zip(self.targets, self.batch.rows)):
            address = self.addresses[k]
            address.sin_family = socket.AF_INET
            address.sin_port = socket.htons(port)
            address.sin_addr[:] = list(socket.inet_aton(host))
            self.iovecs[k].iov_base = base + start
            self.iovecs[k].iov_len = end - start
            header = self.messages[k].msg_hdr
            header.msg_name = ctypes.addressof(address)
            header.msg_namelen = ctypes.sizeof(_SockAddrIn)
            header.msg_iov = ctypes.pointer(self.iovecs[k])
            header.msg_iovlen = 1
        self.first = ctypes.addressof(self.messages)

    def send(self):
        """Send every datagram of the batch (one system call where sendmmsg is there)."""
        if self.sendmmsg is None:
            buffer = self.batch.buffer
            for (start, end), target in zip(self.batch.rows, self.targets):
                self.sock.sendto(buffer[start:end], target)
            return
        # the socket's descriptor now: -1 once closed (EBADF), never a reused number
        fd, n, done = self.sock.fileno(), len(self.targets), 0
        while done < n:
            sent = self.sendmmsg(fd, self.first + done * ctypes.sizeof(_MMsgHdr),
                                 n - done, 0)
            if sent < 0:
                error = ctypes.get_errno()
                raise OSError(error, os.strerror(error))
            done += sent


class DatagramReceiver:
    """
    Read the datagrams waiting in a connected UDP socket, up to ``capacity``, in one call.

    Datagram k of the last ``receive`` is ``buffer[k, :lengths[k]]`` (at most ``size``
    bytes: a longer one is cut there, as ``recvfrom(size)`` cuts it). Needs RECVMMSG.
    """

    def __init__(self, capacity, size=256):
        if RECVMMSG is None:
            raise OSError('no recvmmsg in this C library')
        self.buffer = np.zeros((capacity, size), np.uint8)
        self.messages = (_MMsgHdr * capacity)()
        self.iovecs = (_IoVec * capacity)()
        base = self.buffer.ctypes.data
        for k in range(capacity):
            self.iovecs[k].iov_base = base + k * size
            self.iovecs[k].iov_len = size
            self.messages[k].msg_hdr.msg_iov = ctypes.pointer(self.iovecs[k])
            self.messages[k].msg_hdr.msg_iovlen = 1
        self.first = ctypes.addressof(self.messages)
        # each message's msg_len, where recvmmsg writes it, as one numpy array
        self.lengths = np.ndarray((capacity,), np.uint32, buffer=self.messages,
                                  offset=_MMsgHdr.msg_len.offset,
                                  strides=(ctypes.sizeof(_MMsgHdr),))

    def receive(self, sock):
        """Read what waits in sock without waiting; return how many datagrams (0: none)."""
        count = RECVMMSG(sock.fileno(), self.first, len(self.messages), MSG_DONTWAIT, None)
        if count < 0:
            error = ctypes.get_errno()
            if error in (errno.EAGAIN, errno.EWOULDBLOCK):
                return 0
            raise OSError(error, os.strerror(error))
        return count

    def datagram(self, k):
        """Return the bytes of datagram k of the last receive."""
        return self.buffer[k, :self.lengths[k]].tobytes()


def set_receive_buffer(sock, size_bytes):
    """
    Ask a socket's kernel receive buffer of size_bytes; return what the kernel granted.

    The kernel caps the request at ``net.core.rmem_max``. Linux reports twice what it
    granted (the other half is its bookkeeping): the figure returned is the granted one,
    to be held against the request.
    """
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, int(size_bytes))
    granted = sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
    return granted // 2 if sys.platform.startswith('linux') else granted
