"""MAVLink 2 message signing with the check pymavlink gets wrong put right.

pymavlink's check_signature records a stream's timestamp *before* it verifies the hash, so one
forged frame carrying a future timestamp locks the genuine signed stream out for as long as that
timestamp lies ahead (ArduPilot/pymavlink #1087, #961; ../shared/reference/reliability.md).  Here
the hash is verified first; only an authentic frame reaches the timestamp rules (monotonic per
stream, a new stream at most a minute behind).  Unsigned frames are refused (no
allow_unsigned_callback); robust parsing turns each refusal into a BAD_DATA message whose reason
says "signature", which the links count and alarm on.
"""
from __future__ import annotations

import hashlib
import time

from pymavlink.dialects.v20 import common as mav

EPOCH_2015_S = 1420070400          # MAVLink signing timestamps: 10 us units since 2015-01-01 UTC


def now_timestamp() -> int:
    return int((time.time() - EPOCH_2015_S) * 1e5)


def key_from_hex(text: str) -> bytes | None:
    """'' -> None (signing off); else exactly 32 bytes as 64 hex digits."""
    if not text:
        return None
    key = bytes.fromhex(text)
    if len(key) != 32:
        raise ValueError(f"a MAVLink signing key is 32 bytes (64 hex digits), not {len(key)}")
    return key


class VerifiedSigningMAVLink(mav.MAVLink):
    def check_signature(self, msgbuf, srcSystem, srcComponent) -> bool:
        digest = hashlib.sha256(self.signing.secret_key + bytes(msgbuf[:-6])).digest()[:6]
        if digest != bytes(msgbuf[-6:]):
            return False                  # forged: its timestamp must not count for the stream
        return super().check_signature(msgbuf, srcSystem, srcComponent)


def link(src_system: int, src_component: int, key: bytes | None = None, initial_timestamp: int = 0):
    """A pymavlink codec for one end of a link: robust parsing; with a key, outgoing frames are
    signed (timestamps from initial_timestamp, +1 a frame) and incoming ones must be."""
    m = VerifiedSigningMAVLink(None, srcSystem=src_system, srcComponent=src_component)
    m.robust_parsing = True
    if key is not None:
        m.signing.secret_key = key
        m.signing.sign_outgoing = True
        m.signing.timestamp = initial_timestamp
        m.signing.link_id = 0
    return m


def is_signature_reject(msg) -> bool:
    return msg.get_type() == "BAD_DATA" and "signature" in str(getattr(msg, "reason", "")).lower()
