"""The bad frames a foreign node puts on the bus, and how each side must count them.

One table for both buses, so the udp_multicast system test and the SocketCAN vcan test check
exactly the same rejections: on udp_multicast the frames go out as python-can messages, on
vcan0 through can-utils' `cansend`.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

from drivers.can.records import Pressures1

CAN_ERR_FLAG = 0x20000000
CAN_ERR_CRTL = 0x004            # error class "controller problem" (linux/can/error.h)


@dataclass(frozen=True)
class Injection:
    what: str
    frame_id: int
    data: bytes
    controller_kind: str         # how firmware-py must count it
    simulator_kind: str          # how sim-hil must count it (our sensor ids are its own)
    repeat: int = 1
    extended: bool = True
    remote: bool = False
    error: bool = False

    def cansend(self) -> str:
        """The frame in cansend's syntax: 8 hex digits = 29-bit id, 3 = 11-bit, #R = remote."""
        if self.error:
            fid = f"{self.frame_id | CAN_ERR_FLAG:08X}"
        else:
            fid = f"{self.frame_id:08X}" if self.extended else f"{self.frame_id:03X}"
        return f"{fid}#R" if self.remote else f"{fid}#{self.data.hex().upper()}"

    def message(self):
        import can
        return can.Message(arbitration_id=self.frame_id, data=self.data, is_extended_id=self.extended,
                           is_remote_frame=self.remote, is_error_frame=self.error)


def bad_frames(codec) -> list[Injection]:
    press1, ang_boom = codec.frame_id("PRESS_1"), codec.frame_id("ANG_BOOM")
    good = codec.encode("PRESS_1", Pressures1(1e6, 1e6, 1e6), 3)[1]
    bad_crc = good[:7] + bytes((good[7] ^ 0x5A,))
    return [
        Injection("PRESS_1 with a wrong CRC", press1, bad_crc, "crc", "masquerade", repeat=3),
        Injection("ANG_BOOM with 4 data bytes", ang_boom, b"\x01\x02\x03\x04", "dlc", "masquerade"),
        Injection("an id in no DBC", 0x0CFF9999, bytes(8), "unknown_id", "unknown_id", repeat=2),
        Injection("an 11-bit id", 0x123, b"\x11\x22", "standard_id", "standard_id", extended=False),
        Injection("a remote frame for PRESS_1", press1, b"", "remote_frame", "remote_frame", remote=True),
        Injection("an error frame (controller problem)", CAN_ERR_CRTL, bytes((0, 0x08, 0, 0, 0, 0, 0, 0)),
                  "error_frame", "error_frame", extended=False, error=True),
    ]


def expected_counts(injections, side: str) -> Counter:
    key = "controller_kind" if side == "controller" else "simulator_kind"
    out = Counter()
    for inj in injections:
        out[getattr(inj, key)] += inj.repeat
    return out
