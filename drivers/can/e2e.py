"""End-to-end protection: CRC-8/SAE-J1850 over data and id, 4-bit alive counter.

CRC parameters as AUTOSAR E2E profile 11 / SAE J1850: poly 0x1D, init 0xFF, xorout 0xFF,
no reflection; catalogue check value of b"123456789" is 0x4B.  The 29-bit id (4 bytes,
little-endian) is folded in after the data, so a frame re-sent under another id fails.
"""
from __future__ import annotations

COUNTER_MODULO = 15  # alive counter runs 0..14; 15 never appears on a healthy bus


def _table(poly: int, width: int) -> tuple:
    """Lookup table of a non-reflected CRC: the register after shifting in one byte."""
    top, mask = 1 << (width - 1), (1 << width) - 1
    out = []
    for byte in range(256):
        crc = byte << (width - 8)
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & mask if crc & top else (crc << 1) & mask
        out.append(crc)
    return tuple(out)


_TABLE = _table(0x1D, 8)


def crc8_j1850(data: bytes, crc: int = 0xFF) -> int:
    """CRC-8/SAE-J1850 of data (init 0xFF, xorout 0xFF)."""
    t = _TABLE
    for b in data:
        crc = t[crc ^ b]
    return crc ^ 0xFF


TABLE8 = _TABLE      # for generated code that unrolls the byte loop (drivers.can.codec)


def crc8_tail_table(arbitration_id: int) -> tuple:
    """For one id: the register after bytes 0..6 -> the frame's CRC.  The id's four bytes come
    last in every frame of that id, so their lookups and the xorout fold into one table lookup."""
    tail = arbitration_id.to_bytes(4, "little")
    out = []
    for crc in range(256):
        for b in tail:
            crc = _TABLE[crc ^ b]
        out.append(crc ^ 0xFF)
    return tuple(out)


def frame_crc(arbitration_id: int, payload7: bytes) -> int:
    """CRC of bytes 0..6 followed by the id bytes, as carried in byte 7."""
    return crc8_j1850(bytes(payload7) + arbitration_id.to_bytes(4, "little"))


_TABLE16 = _table(0x1021, 16)
TABLE16 = _TABLE16   # for the compiled receiver (drivers.can.fast_receiver)


def crc16_ccitt_false(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no xorout; check value of
    b"123456789" = 0x29B1), the CRC of AUTOSAR E2E profile 5: for the 64-byte CAN FD frames,
    where 8 bits would guard 512 bits too weakly."""
    t = _TABLE16
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ t[(crc >> 8) ^ b]
    return crc


def frame_crc16(arbitration_id: int, payload: bytes) -> int:
    """CRC-16 of the bytes before the CRC, then the 4 id bytes (little-endian)."""
    return crc16_ccitt_false(bytes(payload) + arbitration_id.to_bytes(4, "little"))


def next_counter(counter: int) -> int:
    return (counter + 1) % COUNTER_MODULO
