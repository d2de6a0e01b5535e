"""One outgoing MAVLink frame at a time, numbered as a real link numbers them.

pymavlink's `msg.pack(mav)` stamps the frame with `mav.seq` and leaves the counter where it was;
only `MAVLink.send` (which also writes to its file) moves it on.  Our nodes send their own UDP
datagrams, so they pack and must count themselves: PX4, MAVSDK and QGroundControl number every
frame of a link 0, 1, ... 255, 0, ..., and a receiver reads lost packets from the gaps (MAVProxy's
link statistics, our own drop checks).  Until 2026-12-16 every frame of ours went out as number 0.
"""
from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink2
from pymavlink.dialects.v20.common import MAVLink_message


def pack_next(msg, mav) -> bytes:
    """msg packed as the next frame of mav's link (what MAVLink.send does, without the write).
    Anything else that packs (a fault's raw garbage) takes no number: no sender numbered it."""
    data = msg.pack(mav)
    if isinstance(msg, MAVLink_message):
        mav.seq = (mav.seq + 1) % 256
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(data)
    return data


def parse_datagram(mav, data: bytes) -> tuple[list, bool]:
    """The frames of one UDP datagram, and whether bytes were left over.  A datagram is a whole
    unit: a partial frame at its end (garbage whose first byte looks like a start byte, and a
    length) is dropped with the parser's state, so it cannot swallow the start of the next
    datagram -- until 2026-12-16 the controller's parser kept it, and a burst of garbage beside
    the telemetry cost it about half the vehicle's frames."""
    msgs = mav.parse_buffer(data) or []
    if mav.buf_len() == 0:
        return msgs, False
    mav.buf = bytearray()
    mav.buf_index = 0
    mav.expected_length = mavlink2.HEADER_LEN_V1 + 2      # what a fresh parser expects
    mav.have_prefix_error = False
    return msgs, True


class SeqLoss:
    """Frames missing from each sender's numbering (per system and component id), counted as
    pymavlink's mavutil counts them (PX4's receiver, update_rx_stats, the same but one fewer when
    the gap wraps past 255): whatever did not arrive intact -- lost on the way, dropped from a full
    receive queue, corrupted.  The number is one byte, so a run of more than 255 lost in a row
    reads modulo 256."""

    def __init__(self):
        self._last: dict = {}
        self.lost = 0
        self.received = 0

    def see(self, msg) -> int:
        """One frame accepted from the link: the frames missing before it."""
        key = (msg.get_srcSystem(), msg.get_srcComponent())
        seq = msg.get_seq()
        last = self._last.get(key)
        self._last[key] = seq
        self.received += 1
        if last is None:
            return 0
        gap = (seq - last - 1) % 256
        self.lost += gap
        return gap
