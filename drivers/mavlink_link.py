"""One outgoing MAVLink frame at a time, numbered as a real link numbers them.

pymavlink's `msg.pack(mav)` stamps the frame with `mav.seq` and leaves the counter where it was;
only `MAVLink.send` (which also writes to its file) moves it on.  Our nodes send their own UDP
datagrams, so they pack and must count themselves: PX4, MAVSDK and QGroundControl number every
frame of a link 0, 1, ... 255, 0, ..., and a receiver reads lost packets from the gaps (MAVProxy's
link statistics, our own drop checks).  Until 2026-12-16 every frame of ours went out as number 0.
"""
from __future__ import annotations


def pack_next(msg, mav) -> bytes:
    """msg packed as the next frame of mav's link (what MAVLink.send does, without the write)."""
    data = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    mav.total_packets_sent += 1
    mav.total_bytes_sent += len(data)
    return data
