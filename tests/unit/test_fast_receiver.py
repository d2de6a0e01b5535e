"""The compiled receiver against the reference one: the same streams, frame by frame, must give
the same outcome, rejection detail, counts and latest values.  The streams mix healthy frames
with every fault the receiver knows: lost and repeated counters, the never-sent counter 15,
flipped bits, wrong lengths, out-of-range signals under a valid CRC, foreign senders of our ids,
unknown ids, error, remote and 11-bit frames, random bytes."""
from __future__ import annotations

import dataclasses
import math
import random
from pathlib import Path

import pytest

from drivers.can import codec as cc
from drivers.can.e2e import frame_crc, frame_crc16
from drivers.can.fast_receiver import FastReceiver
from drivers.can.receiver import Receiver
from drivers.can.records import RECORD_OF_MESSAGE, SENSOR_MESSAGES

DBC = Path(__file__).resolve().parents[2] / "config" / "excavator.dbc"
RX_SLOW = ("VALVE_FB_1", "VALVE_FB_2", "SIM_HB")


@pytest.fixture(scope="module")
def codec():
    return cc.Codec(DBC)


def _random_record(codec, name, rng):
    """A record inside the DBC ranges (integer fields random within theirs)."""
    msg = codec.by_name[name]
    vals = []
    for s in msg.signals:
        lo = s.raw_min * s.scale + s.offset
        hi = s.raw_max * s.scale + s.offset
        if s.integer:
            vals.append(rng.randint(s.raw_min, s.raw_max))
        else:
            vals.append(rng.uniform(lo, hi) * s.si_factor)
    return RECORD_OF_MESSAGE[name](*vals)


def _seal(codec, name, data: bytearray) -> bytes:
    """Recompute the frame's CRC after its payload was changed (a well-formed frame of bad content)."""
    msg = codec.by_name[name]
    body = msg.length - msg.crc_bytes
    if msg.crc_bytes == 1:
        data[body] = frame_crc(msg.frame_id, bytes(data[:body]))
    else:
        data[body:] = frame_crc16(msg.frame_id, bytes(data[:body])).to_bytes(2, "little")
    return bytes(data)


def _stream(codec, rx_names, tx_names, seed, n):
    rng = random.Random(seed)
    counters = {name: 0 for name in rx_names}
    for i in range(n):
        name = rng.choice(rx_names)
        msg = codec.by_name[name]
        roll = rng.random()
        if roll < 0.05:
            counters[name] = (counters[name] + rng.randint(2, 6)) % 15      # lost frames
        elif roll < 0.08:
            counters[name] = (counters[name] - 1) % 15                      # repeated
        fid, data, _ = codec.encode(name, _random_record(codec, name, rng), counters[name])
        counters[name] = (counters[name] + 1) % 15
        flags = {}
        roll = rng.random()
        if roll < 0.04:
            b = bytearray(data)
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)                # bit error: CRC
            data = bytes(b)
        elif roll < 0.07:
            data = data[:rng.randrange(len(data))] if rng.random() < 0.5 else data + b"\x00"
        elif roll < 0.11:                                                    # out of range, CRC valid
            s = rng.choice(msg.signals)
            b = bytearray(data)
            raw = int.from_bytes(b, "little") | (s.mask << s.start)         # all ones: over any limit < mask
            b[:] = raw.to_bytes(len(b), "little")
            data = _seal(codec, name, b)
        elif roll < 0.13:                                                    # counter 15, never sent
            b = bytearray(data)
            raw = int.from_bytes(b, "little") | (0xF << msg.counter_start)
            data = _seal(codec, name, bytearray(raw.to_bytes(len(b), "little")))
        elif roll < 0.15:
            fid = codec.frame_id(rng.choice(tx_names))                       # masquerade
        elif roll < 0.16:
            fid = rng.randrange(1 << 29)                                     # unknown
        elif roll < 0.17:
            flags = rng.choice(({"is_error": True}, {"is_remote": True}, {"is_extended": False}))
        elif roll < 0.19:
            data = bytes(rng.randrange(256) for _ in range(msg.length))      # garbage
        yield fid, data, 1000 + i, flags


def _same_cache(a: dict, b: dict) -> bool:
    if a.keys() != b.keys():
        return False
    for k in a:
        ra, rb = dataclasses.astuple(a[k].record), dataclasses.astuple(b[k].record)
        if a[k].rx_ns != b[k].rx_ns or a[k].seq != b[k].seq or len(ra) != len(rb):
            return False
        if any(type(x) is not type(y) or not (x == y or (math.isnan(x) and math.isnan(y))) for x, y in zip(ra, rb)):
            return False
    return True


@pytest.mark.parametrize("kind", ["classic", "fd"])
@pytest.mark.parametrize("seed", [1, 2])
def test_fast_receiver_matches_reference(codec, kind, seed):
    rx_names = SENSOR_MESSAGES[kind] + RX_SLOW
    tx_names = ("VALVE_CMD_1", "VALVE_CMD_2", "CTRL_HB") if kind == "classic" else ("VALVE_CMD_FD", "CTRL_HB")
    ref, fast = Receiver(codec, rx_names, tx_names), FastReceiver(codec, rx_names, tx_names)
    kinds = set()
    for i, (fid, data, rx_ns, flags) in enumerate(_stream(codec, rx_names, tx_names, seed, 3000)):
        a = ref.feed(fid, data, rx_ns, **flags)
        b = fast.feed(fid, data, rx_ns, **flags)
        assert type(a) is type(b), (i, a, b)
        if isinstance(a, cc.Rejection):
            assert a == b, i
            kinds.add(a.kind)
        else:
            assert (a.name, a.frame_id, a.counter) == (b.name, b.frame_id, b.counter)
            assert _same_cache({"x": _entry(a, rx_ns)}, {"x": _entry(b, rx_ns)}), i
            kinds.add("ok")
        if i % 97 == 0:
            assert _same_cache(ref.cache, fast.cache), i
    assert ref.rejects == fast.rejects and ref.accepted == fast.accepted
    assert list(ref.recent_rejections) == list(fast.recent_rejections)
    assert _same_cache(ref.cache, fast.cache)
    for name in rx_names:
        assert ref.seq(name) == fast.seq(name) and ref.age_ns(name, 10 ** 6) == fast.age_ns(name, 10 ** 6)
    # the stream really exercised every outcome (else the comparison proves little)
    assert kinds >= {"ok", cc.DLC, cc.CRC, cc.RANGE, cc.COUNTER_REPEATED, cc.COUNTER_JUMP, cc.MASQUERADE,
                     cc.UNKNOWN_ID, cc.ERROR_FRAME, cc.REMOTE_FRAME, cc.STANDARD_ID}, kinds


def _entry(decoded, rx_ns):
    from drivers.can.receiver import CacheEntry
    return CacheEntry(decoded.record, rx_ns, 0)


def test_fast_receiver_values_are_nan_until_accepted(codec):
    fast = FastReceiver(codec, ("ANG_BOOM", "PRESS_1"), ("VALVE_CMD_1",))
    assert all(math.isnan(v) for v in fast.values)
    fid, data, _ = codec.encode("ANG_BOOM", RECORD_OF_MESSAGE["ANG_BOOM"](0.5, -0.25, 3), 0)
    assert fast.feed_kind(fid, data, 7) == "ok"
    # the decoded angle against the DBC's scaling worked by hand: raw = round((deg + 250) * 32768)
    deg = math.degrees(0.5)
    raw = round((deg + 250.0) / 3.0517578125e-05)
    assert fast.values[fast.slot["ANG_BOOM.angle_rad"]] == (raw * 3.0517578125e-05 - 250.0) * (math.pi / 180.0)
    assert fast.values[fast.slot["ANG_BOOM.fom"]] == 3.0
    assert math.isnan(fast.values[fast.slot["PRESS_1.boom_head_pa"]])
    assert fast.feed_kind(fid, data, 8) == cc.COUNTER_REPEATED and fast.seq("ANG_BOOM") == 1
