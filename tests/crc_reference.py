"""The two E2E CRCs written bit by bit from their definitions, for tests to check the codec's
table-driven versions against (never imported by the product)."""


def crc8_sae_j1850(data: bytes) -> int:
    """poly 0x1D, init 0xFF, xorout 0xFF; catalogue check value of b"123456789" = 0x4B."""
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def crc16_ccitt_false(data: bytes) -> int:
    """poly 0x1021, init 0xFFFF, no xorout; catalogue check value of b"123456789" = 0x29B1."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def frame_crc_ok(frame_id: int, data: bytes) -> bool:
    """Classic frames: CRC-8 in the last byte; 64-byte FD frames: CRC-16 in the last two."""
    tail = frame_id.to_bytes(4, "little")
    if len(data) == 8:
        return crc8_sae_j1850(data[:7] + tail) == data[7]
    return crc16_ccitt_false(data[:-2] + tail) == int.from_bytes(data[-2:], "little")
