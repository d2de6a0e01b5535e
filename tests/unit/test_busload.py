"""Bus load: the frame-time arithmetic against an independent, string-based build of each CAN
frame, and `firmware-py busload` against that and against the reference's figure (51 % of
250 kbit/s at 100 Hz, shared/reference/can-bus.md)."""
import json
import os
import random
import subprocess
import sys

import pytest

from drivers.can import busload as bl

BIN = os.path.dirname(sys.executable)


def _crc15_string(bits: str) -> str:
    """CRC-15/CAN by long division of bits * x^15 by x^15+x^14+x^10+x^8+x^7+x^4+x^3+1."""
    poly = "1100010110011001"
    work = list(bits + "0" * 15)
    for i in range(len(bits)):
        if work[i] == "1":
            for j, p in enumerate(poly):
                work[i + j] = "0" if work[i + j] == p else "1"
    return "".join(work[-15:])


def independent_frame_bits(frame_id: int, data: bytes) -> int:
    """Extended data frame, from the layout in ISO 11898-1: every field written out as text."""
    ident = format(frame_id, "029b")
    fields = ("0" + ident[:11] + "1" + "1" + ident[11:] + "0" + "00" + format(len(data), "04b")
              + "".join(format(b, "08b") for b in data))
    fields += _crc15_string(fields)
    stuffed, run = "", ""
    for bit in fields:
        stuffed += bit
        run = run + bit if run.endswith(bit) else bit
        if len(run) == 5:
            comp = "1" if bit == "0" else "0"
            stuffed += comp
            run = comp
    return len(stuffed) + 1 + 2 + 7 + 3      # CRC delimiter, ACK slot + delimiter, EOF, intermission


def test_crc15_catalogue_value():
    bits = "".join(format(b, "08b") for b in b"123456789")
    assert int(_crc15_string(bits), 2) == 0x059E
    assert bl.crc15([int(c) for c in bits]) == 0x059E


def test_frame_bits_match_the_independent_build_for_random_frames():
    rng = random.Random(7)
    for _ in range(2000):
        fid = rng.getrandbits(29)
        data = bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 8)))
        assert bl.classic_frame_bits(fid, data) == independent_frame_bits(fid, data)
    # the extremes: no stuffing possible below 131 bits, never above the worst-case bound
    assert bl.classic_frame_bits(0, bytes(8)) <= bl.classic_worst_bits(8) == 160


def test_fd_frame_times():
    # 64 bytes at 500 k / 2 M: ~36 arbitration + 13 tail bits at 2 us, ~560 data-phase bits at 0.5 us
    t = bl.fd_frame_time_s(0x0CFF5099, bytes(range(64)), 500e3, 2e6)
    assert 380e-6 < t < bl.fd_worst_time_s(64, 500e3, 2e6) < 450e-6
    with pytest.raises(ValueError, match="CAN FD carries"):
        bl.fd_frame_time_s(1, bytes(9), 500e3, 2e6)


@pytest.fixture(scope="module")
def busload():
    out = subprocess.run([os.path.join(BIN, "firmware-py"), "busload", "--json"], capture_output=True, text=True,
                         timeout=300, check=True)
    return json.loads(out.stdout)


def test_classic_250k_at_100hz_within_5_percent_of_an_independent_computation(busload):
    import cantools
    from tests.conftest import DBC
    db = cantools.database.load_file(str(DBC))
    per_cycle = ("ANG_BOOM", "ANG_ARM", "ANG_BUCKET", "ANG_SWING", "PRESS_1", "PRESS_2", "PRESS_3",
                 "VALVE_CMD_1", "VALVE_CMD_2")
    bits_s = 0.0
    for msg in db.messages:
        if msg.is_fd:
            continue
        samples = [bytes.fromhex(h) for h in busload["sample"][msg.name]]
        mean = sum(independent_frame_bits(msg.frame_id, d) for d in samples) / len(samples)
        bits_s += mean * (100.0 if msg.name in per_cycle else 1000.0 / msg.cycle_time)
    independent = bits_s / 250_000
    row = next(r for r in busload["classic"] if r["rate_hz"] == 100 and r["bitrate_bps"] == 250_000)
    assert row["load"] == pytest.approx(independent, rel=0.05)
    assert row["load"] == pytest.approx(0.51, rel=0.05)          # the reference's exact-stuffing figure
    assert row["load_worst"] > row["load"]


def test_classic_cannot_carry_1khz_and_fd_can(busload):
    classic = {(r["rate_hz"], r["bitrate_bps"]): r for r in busload["classic"]}
    fd = {(r["rate_hz"], r["nominal_bps"]): r for r in busload["fd"]}
    assert classic[(1000, 500_000)]["load"] > 2.0 and classic[(200, 250_000)]["load"] > 1.0
    assert fd[(1000, 500_000)]["load_worst"] < 1.0 and fd[(1000, 1_000_000)]["load"] < 0.5
