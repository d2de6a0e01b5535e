"""The compiled encoder against the codec's generated one: every DBC message, random values in
and out of range, exact half-way raw values (Python rounds half to even), NaN; the same bytes
and the same count of clamped signals."""
from __future__ import annotations

import dataclasses
import math
import random
from pathlib import Path

import numpy as np
import pytest

from drivers.can import codec as cc
from drivers.can.fast_encoder import FastEncoder
from drivers.can.records import RECORD_OF_MESSAGE

DBC = Path(__file__).resolve().parents[2] / "config" / "excavator.dbc"


@pytest.fixture(scope="module")
def codec():
    return cc.Codec(DBC)


def _value(s, rng):
    if s.integer:
        return rng.choice([rng.randint(s.raw_min, s.raw_max), rng.randint(-3, s.raw_max + 5)])
    roll = rng.random()
    if roll < 0.1:
        return math.nan
    if roll < 0.3:      # exactly half-way between two raw steps, where rounding mode shows
        return ((rng.randint(s.raw_min, s.raw_max) + 0.5) * s.scale + s.offset) * s.si_factor
    lo, hi = s.raw_min * s.scale + s.offset, s.raw_max * s.scale + s.offset
    span = hi - lo
    return rng.uniform(lo - 0.2 * span, hi + 0.2 * span) * s.si_factor * (1e6 if roll > 0.97 else 1.0)


def test_fast_encoder_matches_codec(codec):
    names = list(RECORD_OF_MESSAGE)
    layouts = {n: tuple(RECORD_OF_MESSAGE[n].__dataclass_fields__) for n in names}
    enc = FastEncoder(codec, layouts)
    rng = random.Random(7)
    clamps = 0
    for i in range(6000):
        name = rng.choice(names)
        msg = codec.by_name[name]
        vals = [_value(s, rng) for s in msg.signals]
        counter = rng.randrange(16)
        fid, data, clamped = codec.encode(name, RECORD_OF_MESSAGE[name](*vals), counter)
        got = enc.encode(enc.index[name], np.array(vals, dtype=float), counter)
        assert got == (fid, data, clamped), (i, name, vals, counter)
        clamps += clamped
    assert clamps > 500          # the clamping branch was really exercised


def test_fast_encoder_shared_layout(codec):
    """Both classic command frames from one array of six currents and the enable nibble."""
    layout = ("boom_up_ma", "boom_down_ma", "arm_in_ma", "arm_out_ma", "bucket_curl_ma", "bucket_dump_ma", "enable")
    enc = FastEncoder(codec, {"VALVE_CMD_1": layout, "VALVE_CMD_2": layout, "VALVE_CMD_FD": layout})
    cmd = np.array([512.25, 0.0, 300.05, 0.0, 0.0, 1000.4, 0xA])
    r1 = RECORD_OF_MESSAGE["VALVE_CMD_1"](512.25, 0.0, 300.05, 0xA)
    r2 = RECORD_OF_MESSAGE["VALVE_CMD_2"](0.0, 0.0, 1000.4, 0xA)
    rfd = RECORD_OF_MESSAGE["VALVE_CMD_FD"](*cmd[:6].tolist(), 0xA)
    assert enc.encode(0, cmd, 3) == codec.encode("VALVE_CMD_1", r1, 3)
    assert enc.encode(1, cmd, 4) == codec.encode("VALVE_CMD_2", r2, 4)
    assert enc.encode(2, cmd, 5) == codec.encode("VALVE_CMD_FD", rfd, 5)
    # 1000.4 mA is above the DBC's 1000 mA: clamped and counted; the decoded frame says 1000 mA
    assert enc.encode(1, cmd, 4)[2] == 1
    assert codec.decode(*enc.encode(1, cmd, 4)[:2]).record.bucket_dump_ma == 1000.0
    with pytest.raises(ValueError, match="VALVE_CMD_1.boom_up_ma"):
        FastEncoder(codec, {"VALVE_CMD_1": layout[1:]})
    assert dataclasses.is_dataclass(r1)
