"""Wire time of CAN frames, bit for bit: classic CAN 2.0B and CAN FD (ISO 11898-1:2015).

Pure functions of the id and the data.  Classic frames are built bit by bit (SOF to the end of
the CRC-15) and stuffed exactly (a complement bit after five equal bits), then the fixed-form
tail is added (CRC delimiter, ACK slot and delimiter, 7-bit EOF, 3-bit intermission).  CAN FD:
dynamic stuffing from SOF to the end of the data, then the stuff-count field and the CRC-17/21
with their fixed stuff bits (one every 4 bits); arbitration and tail at the nominal bit rate,
ESI to the CRC at the data bit rate (bit-rate switch).  Worst-case stuffing bounds are given
beside for design margins (Davis et al., 2007: floor((g + 8n - 1) / 4) extra bits).
"""
from __future__ import annotations

TAIL_CLASSIC = 1 + 1 + 1 + 7 + 3      # CRC delimiter, ACK slot, ACK delimiter, EOF, intermission
TAIL_FD = TAIL_CLASSIC                # CRC delimiter (back at nominal), ACK, EOF, intermission
FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)


def _bits(value: int, width: int) -> list:
    return [(value >> (width - 1 - i)) & 1 for i in range(width)]


def crc15(bits) -> int:
    """CAN's CRC-15 (poly 0x4599, init 0) over a bit sequence, as the controller shifts it."""
    crc = 0
    for b in bits:
        nxt = b ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= 0x4599
    return crc


def stuff_count(bits) -> int:
    """Stuff bits a transmitter inserts into `bits` (after every run of five equal bits)."""
    n, run, last = 0, 0, None
    for b in bits:
        if b == last:
            run += 1
        else:
            last, run = b, 1
        if run == 5:
            n += 1
            last, run = 1 - b, 1          # the stuff bit starts a new run
    return n


def _arbitration(frame_id: int, extended: bool, fd: bool) -> list:
    if extended:
        head = [0] + _bits(frame_id >> 18, 11) + [1, 1] + _bits(frame_id & 0x3FFFF, 18)
        return head + ([0, 1, 0] if fd else [0, 0, 0])      # FD: RRS, FDF, res | classic: RTR, r1, r0
    head = [0] + _bits(frame_id, 11)
    return head + ([0, 0, 1, 0] if fd else [0, 0, 0])        # FD: RRS, IDE, FDF, res | classic: RTR, IDE, r0


def classic_frame_bits(frame_id: int, data: bytes, extended: bool = True) -> int:
    """Bits on the wire for one classic data frame, exact stuffing, intermission included."""
    if len(data) > 8:
        raise ValueError(f"classic CAN carries at most 8 data bytes, not {len(data)}")
    body = _arbitration(frame_id, extended, False) + _bits(len(data), 4)
    for byte in data:
        body += _bits(byte, 8)
    body += _bits(crc15(body), 15)
    return len(body) + stuff_count(body) + TAIL_CLASSIC


def classic_worst_bits(n_bytes: int, extended: bool = True) -> int:
    g = 54 if extended else 34        # stuffable header + CRC bits
    return g + 8 * n_bytes + TAIL_CLASSIC + (g + 8 * n_bytes - 1) // 4


def fd_frame_time_s(frame_id: int, data: bytes, nominal_bps: float, data_bps: float,
                    extended: bool = True) -> float:
    """Seconds on the wire for one CAN FD frame with bit-rate switch (BRS), exact stuffing."""
    if len(data) not in FD_LENGTHS:
        raise ValueError(f"CAN FD carries {FD_LENGTHS} data bytes, not {len(data)}")
    arb = _arbitration(frame_id, extended, True) + [1]          # + BRS
    dat = [0] + _bits(FD_LENGTHS.index(len(data)), 4)           # ESI, DLC
    for byte in data:
        dat += _bits(byte, 8)
    # dynamic stuff bits counted over the whole stuffed region, each credited to its phase
    n_arb = stuff_count(arb)
    n_dyn = stuff_count(arb + dat)
    crc_len = 17 if len(data) <= 16 else 21
    fixed = 1 + (4 + crc_len) // 4                              # before the stuff count, then every 4 bits
    nominal_bits = len(arb) + n_arb + TAIL_FD
    data_bits = len(dat) + (n_dyn - n_arb) + 4 + crc_len + fixed
    return nominal_bits / nominal_bps + data_bits / data_bps


def fd_worst_time_s(n_bytes: int, nominal_bps: float, data_bps: float, extended: bool = True) -> float:
    arb = (33 if extended else 14) + 1
    dat = 5 + 8 * n_bytes
    crc_len = 17 if n_bytes <= 16 else 21
    dyn = (arb + dat - 1) // 4
    return (arb + TAIL_FD) / nominal_bps + (dat + dyn + 4 + crc_len + 1 + (4 + crc_len) // 4) / data_bps
