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


def drops_or_unknown(sock) -> int:
    """socket_drops for a summary: -1 where unknown."""
    n = socket_drops(sock)
    return -1 if n is None else n
