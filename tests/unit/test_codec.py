import math
import random

import cantools
import pytest

from drivers.can import codec as cc
from drivers.can.e2e import frame_crc
from drivers.can.receiver import Receiver
from drivers.can.records import RECORD_OF_MESSAGE, ResolverAngle, ValveCmd1, si_name
from tests.conftest import DBC
from tests.crc_reference import crc16_ccitt_false as crc16_ccitt_false_ref


@pytest.fixture(scope="module")
def codec():
    return cc.Codec(DBC)


@pytest.fixture(scope="module")
def db():
    return cantools.database.load_file(str(DBC))


def random_record(db_msg, rng):
    """A record with random in-range values, built from the DBC independently of the codec."""
    values = {}
    for s in db_msg.signals:
        if s.name in ("counter", "crc"):
            continue
        lo, hi = s.minimum, s.maximum
        raw = rng.randint(round((lo - s.offset) / s.scale), round((hi - s.offset) / s.scale))
        phys = raw * s.scale + s.offset
        name, factor = si_name(s.name)
        values[name] = raw if (s.scale == 1 and s.offset == 0) else phys * factor
    return RECORD_OF_MESSAGE[db_msg.name](**values), values


def test_every_message_round_trips_and_cantools_agrees(codec, db):
    rng = random.Random(1)
    for m in db.messages:
        for counter in (0, 7, 14):
            rec, values = random_record(m, rng)
            fid, data, clamped = codec.encode(m.name, rec, counter)
            assert clamped == 0 and fid == m.frame_id and len(data) == m.length
            out = codec.decode(fid, data)
            assert isinstance(out, cc.Decoded), out
            assert out.counter == counter
            # cantools, reading the same bytes on its own, sees the same physical values
            ref = db.decode_message(fid, data, decode_choices=False)
            assert ref["counter"] == counter
            if m.length == 8:
                assert ref["crc"] == frame_crc(fid, data[:7])
            else:   # FD: CRC-16 over everything before it, checked bit by bit
                assert ref["crc"] == crc16_ccitt_false_ref(data[:-2] + fid.to_bytes(4, "little"))
            for s in m.signals:
                if s.name in ("counter", "crc"):
                    continue
                name, factor = si_name(s.name)
                assert getattr(out.record, name) == pytest.approx(ref[s.name] * factor, abs=1e-9)


def test_crc16_catalogue_value():
    from drivers.can.e2e import crc16_ccitt_false
    assert crc16_ccitt_false_ref(b"123456789") == 0x29B1 == crc16_ccitt_false(b"123456789")


def test_fd_frames_are_64_bytes_with_a_16_bit_crc_and_reject_classic_lengths(codec):
    from drivers.can.records import ValveCmdFd
    fid, data, _ = codec.encode("VALVE_CMD_FD", ValveCmdFd(100.0, 0.0, 250.5, 0.0, 0.0, 999.9, 0xA), 5)
    assert len(data) == 64 and fid == 0x0CFF5180
    out = codec.decode(fid, data)
    assert out.counter == 5 and out.record.arm_in_ma == pytest.approx(250.5) and out.record.enable == 0xA
    assert codec.decode(fid, data[:8]).kind == cc.DLC
    bad = bytearray(data)
    bad[40] ^= 0x01             # a padding byte: still covered by the CRC
    assert codec.decode(fid, bytes(bad)).kind == cc.CRC


def test_encode_clamps_out_of_range_and_counts(codec):
    fid, data, clamped = codec.encode("VALVE_CMD_1", ValveCmd1(350.0, 0.0, 1500.0, 10), 0)
    assert clamped == 1
    assert codec.decode(fid, data).record.arm_in_ma == pytest.approx(1000.0)


def _frame(codec, counter=0, angle_deg=10.0):
    return codec.encode("ANG_BOOM", ResolverAngle(math.radians(angle_deg), 0.0, 3), counter)[:2]


def test_rejections_by_kind(codec):
    fid, data = _frame(codec)
    assert codec.decode(fid, data[:7]).kind == cc.DLC
    assert codec.decode(fid, data + b"\0\0\0\0").kind == cc.DLC          # cantools would decode 12 bytes
    assert codec.decode(0x0CFF9999, data).kind == cc.UNKNOWN_ID
    bad = bytearray(data)
    bad[2] ^= 0x10
    assert codec.decode(fid, bytes(bad)).kind == cc.CRC
    # masquerade: valid CRC computed under a different id
    other = codec.frame_id("ANG_ARM")
    assert codec.decode(other, data).kind == cc.CRC
    # raw 0xFFFFFF angle = +262 deg, outside the DBC's [-180, 180]
    raw = bytearray(data)
    raw[0:3] = b"\xff\xff\xff"
    raw[7] = frame_crc(fid, bytes(raw[:7]))
    out = codec.decode(fid, bytes(raw))
    assert out.kind == cc.RANGE and "angle_deg" in out.detail


def test_receiver_counter_masquerade_and_counts(codec):
    rx = Receiver(codec, ["ANG_BOOM"], ["VALVE_CMD_1"])
    fid, d0 = _frame(codec, 0)
    assert isinstance(rx.feed(fid, d0, 1), cc.Decoded)
    assert rx.feed(fid, d0, 2).kind == cc.COUNTER_REPEATED       # frozen counter
    _, d5 = _frame(codec, 5)
    assert rx.feed(fid, d5, 3).kind == cc.COUNTER_JUMP           # 0 -> 5 skips 4 frames
    _, d6 = _frame(codec, 6)
    assert isinstance(rx.feed(fid, d6, 4), cc.Decoded)           # resynchronised
    _, d8 = _frame(codec, 8)
    assert isinstance(rx.feed(fid, d8, 5), cc.Decoded)           # one lost frame is tolerated
    cmd_id, cmd = codec.encode("VALVE_CMD_1", ValveCmd1(0, 0, 0, 0), 0)[:2]
    assert rx.feed(cmd_id, cmd, 6).kind == cc.MASQUERADE
    assert rx.feed(codec.frame_id("PRESS_1"), d0, 7).kind == cc.UNKNOWN_ID   # known id, not ours to receive
    assert rx.feed(fid, d6, 8, is_error=True).kind == cc.ERROR_FRAME
    assert rx.feed(fid, d6, 9, is_remote=True).kind == cc.REMOTE_FRAME
    assert rx.feed(0x123, d6, 10, is_extended=False).kind == cc.STANDARD_ID
    assert rx.accepted == 3
    assert rx.rejects[cc.COUNTER_REPEATED] == 1 and rx.rejects[cc.COUNTER_JUMP] == 1
    assert rx.rejects[cc.MASQUERADE] == 1 and rx.rejected == 7
    assert rx.cache["ANG_BOOM"].rx_ns == 5 and rx.seq("ANG_BOOM") == 3
    assert rx.age_ns("ANG_BOOM", 105) == 100


def test_records_match_dbc_or_codec_refuses(tmp_path):
    text = DBC.read_text().replace("SG_ boom_head_bar", "SG_ boom_heed_bar")
    bad = tmp_path / "bad.dbc"
    bad.write_text(text)
    with pytest.raises(ValueError, match="PRESS_1"):
        cc.Codec(bad)


def test_every_single_bit_flip_of_a_classic_frame_is_refused(codec):
    """The generated decoder writes the CRC's byte lookups out one by one: a flip in any bit of
    any byte (data, counter or the CRC itself) must still be a CRC rejection."""
    fid, data = _frame(codec, 3, 12.5)
    for i in range(8):
        for bit in range(8):
            bad = bytearray(data)
            bad[i] ^= 1 << bit
            assert codec.decode(fid, bytes(bad)).kind == cc.CRC, (i, bit)


def test_generated_encoder_matches_the_dbc_arithmetic(codec, db):
    """Every signal of every message, encoded by the codec and then by cantools from the same
    physical values (its own scaling and packing), gives the same bytes before the CRC."""
    rng = random.Random(5)
    for m in db.messages:
        rec, values = random_record(m, rng)
        fid, data, _ = codec.encode(m.name, rec, 9)
        phys = {s.name: (values[si_name(s.name)[0]] / si_name(s.name)[1]) for s in m.signals
                if s.name not in ("counter", "crc")}
        ref = db.encode_message(fid, {**phys, "counter": 9, "crc": 0}, scaling=True, strict=False)
        body = m.length - (1 if m.length == 8 else 2)
        assert data[:body] == ref[:body], m.name
