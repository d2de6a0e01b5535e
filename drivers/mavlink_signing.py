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
import os
import stat
import time
from pathlib import Path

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


KEY_FILE_ALLOWED = ("a regular file readable by its owner only (chmod 600 or 400) holding the 32-byte key "
                    "as 64 hex digits or as 32 raw bytes")


def key_file_path(value: str, environ=None) -> Path:
    """Where link.signing_key_file points.  A relative name is a systemd credential when the
    service manager passed any (LoadCredential=NAME:PATH puts the key at
    $CREDENTIALS_DIRECTORY/NAME, readable by the service alone); otherwise it is relative to
    the working directory."""
    environ = os.environ if environ is None else environ
    p = Path(value)
    creds = environ.get("CREDENTIALS_DIRECTORY", "")
    return Path(creds) / p if creds and not p.is_absolute() else p


def read_key_file(path: Path) -> bytes:
    """The key in a key file; ValueError saying what is wrong with the file otherwise.  A key
    that group or others can read is refused, as ssh refuses such a private key: whoever can
    read it can fly the vehicles."""
    try:
        st = os.stat(path)
    except OSError as exc:
        raise ValueError(f"cannot read {path}: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"{path} is not a regular file")
    if st.st_mode & 0o077:
        raise ValueError(f"{path} has mode {stat.S_IMODE(st.st_mode):04o}: group or others may use it")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ValueError(f"cannot read {path}: {exc.strerror}") from None
    if len(raw) == 32:
        return raw
    try:
        text = raw.decode("ascii").strip()
        if len(text) == 64:
            return bytes.fromhex(text)
    except (UnicodeDecodeError, ValueError):
        pass
    raise ValueError(f"{path} holds {len(raw)} bytes that are neither 32 raw bytes nor 64 hex digits")


def signing_key(link_cfg: dict, environ=None) -> bytes | None:
    """The link's key: from signing_key_hex, or from the file signing_key_file names; None when
    both are '' (signing off).  The configuration check has refused both set at once."""
    if link_cfg.get("signing_key_hex"):
        return key_from_hex(link_cfg["signing_key_hex"])
    if link_cfg.get("signing_key_file"):
        return read_key_file(key_file_path(link_cfg["signing_key_file"], environ))
    return None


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
