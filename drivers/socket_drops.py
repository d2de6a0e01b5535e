"""How many packets the kernel dropped on arrival at a socket: its receive queue was full.

A node that does not read in time (a stall, a flood beyond its buffer) loses what no longer fits,
and the sender's sequence then shows a gap that looks like the sender's fault.  The kernel keeps
the count per socket (sk_drops), as `ss -m` shows it and `candump -d` reads it.
"""
from __future__ import annotations

import socket
import struct

SO_MEMINFO, SK_MEMINFO_DROPS = 55, 8     # <asm-generic/socket.h>, <linux/sock_diag.h>


def socket_drops(sock) -> int | None:
    """The socket's sk_drops (a full receive queue; on UDP also what a socket filter dropped);
    None if unknown (no socket, or a kernel without SO_MEMINFO)."""
    try:
        raw = sock.getsockopt(socket.SOL_SOCKET, SO_MEMINFO, 4 * (SK_MEMINFO_DROPS + 1))
    except (OSError, AttributeError):
        return None
    if len(raw) < 4 * (SK_MEMINFO_DROPS + 1):
        return None
    return struct.unpack_from("I", raw, 4 * SK_MEMINFO_DROPS)[0]


def set_receive_buffer(sock, size_bytes: int) -> int:
    """SO_RCVBUFFORCE (root: past net.core.rmem_max), else SO_RCVBUF; the kernel doubles it (its
    bookkeeping: a small datagram on loopback takes ~830 bytes of it).  Returns the size it took."""
    try:
        sock.setsockopt(socket.SOL_SOCKET, 33, size_bytes)          # SO_RCVBUFFORCE
    except OSError:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, size_bytes)
    return sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)


def drops_or_unknown(sock) -> int:
    """socket_drops for a summary: -1 where unknown."""
    n = socket_drops(sock)
    return -1 if n is None else n


def next_decade(n: int, due: int) -> int:
    """The next count to say something at, once `n` has reached `due`: 1, 10, 100, ... so a flood
    costs a line per decade."""
    while due <= n:
        due *= 10
    return due


class QueueDropWatch:
    """Each socket's drop count, read once a second (one getsockopt each), with an alarm at its
    1st, 10th, 100th, ... drop: for links whose packets are not CAN frames (MAVLink over UDP),
    as drivers.can.bus.QueueDropAlarm is for the CAN bus.  counts: the latest reading of each
    (-1 unknown)."""

    def __init__(self, socks: list, period_ns: int = 1_000_000_000):
        self.socks = socks
        self.period_ns = period_ns
        self.counts = [-1] * len(socks)
        self._due = [1] * len(socks)
        self._read_at_ns = 0

    def poll(self, now_ns: int, force: bool = False) -> list:
        """[(socket index, drops)] whose alarm is due; reads the sockets when a second has passed
        since the last reading (or when forced)."""
        if not force and now_ns < self._read_at_ns:
            return []
        self._read_at_ns = now_ns + self.period_ns
        due = []
        for i, s in enumerate(self.socks):
            n = self.counts[i] = drops_or_unknown(s)
            if n >= self._due[i]:
                self._due[i] = next_decade(n, self._due[i])
                due.append((i, n))
        return due
