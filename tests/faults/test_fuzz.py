"""Fuzzing the two inputs a rig cannot trust (issue 6): 10,000 CAN frames into the controller's
receive path and 10,000 MAVLink byte strings into a virtual vehicle.  No exception escapes;
every CAN frame ends either accepted (and then decoded inside its signal ranges) or counted as
rejected; every MAVLink datagram is parsed, counted or handled."""
import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mav

from drivers.can.bus import MemoryBus
from drivers.can.codec import Codec
from drivers.can.e2e import frame_crc
from firmware_py.hardware.excavator_can import RX, ExcavatorCanHardware
from sim_hil.multicopter.px4_link import Px4Link
from sim_hil.multicopter.quad import QuadState
from tests.conftest import DBC

CODEC = Codec(str(DBC))
KNOWN_IDS = [m.frame_id for m in CODEC.db.messages]
SETTINGS = settings(max_examples=10_000, deadline=None, suppress_health_check=list(HealthCheck), database=None)


def _hardware():
    clock = {"t": 0}
    a, b = MemoryBus.pair(lambda: clock["t"])
    return a, ExcavatorCanHardware(b, CODEC), clock


SIM_END, HW, CLOCK = _hardware()


def _frame_ids():  # noqa: D401
    return st.one_of(st.sampled_from(KNOWN_IDS), st.integers(0, 0x1FFFFFFF))


RX_IDS = [CODEC.db.get_message_by_name(n).frame_id for n in RX]
NEXT_COUNTER: dict = {}


@SETTINGS
@given(fid=_frame_ids(), data=st.binary(min_size=0, max_size=64), valid_e2e=st.booleans(), rx_fid=st.sampled_from(RX_IDS),
       payload=st.binary(min_size=8, max_size=8))
def test_can_frames_are_accepted_in_range_or_counted(fid, data, valid_e2e, rx_fid, payload):
    if valid_e2e:
        # half the frames: a message the controller listens to, with a correct counter and CRC and
        # random signal bits, so the decoder and its range checks really see them
        fid = rx_fid
        raw = bytearray(payload)
        c = NEXT_COUNTER.get(fid, 0)
        NEXT_COUNTER[fid] = (c + 1) % 15
        raw[6] = (raw[6] & 0xF0) | c
        raw[7] = frame_crc(fid, bytes(raw[:7]))
        data = bytes(raw)
    accepted, rejected = HW.rx.accepted, HW.rx.rejected
    CLOCK["t"] += 1_000_000
    SIM_END.send(fid, data)
    inp, _ = HW.read()
    assert HW.rx.accepted + HW.rx.rejected == accepted + rejected + 1     # exactly one outcome per frame
    for v in list(inp.angle_rad) + list(inp.pressure_pa) + list(inp.rate_rad_s):
        assert isinstance(v, float) and not math.isinf(v)      # NaN only until the first good frame
    if HW.rx.accepted > accepted:
        # decoded independently (cantools itself does no range check): every signal in its DBC range
        msg = CODEC.db.get_message_by_frame_id(fid)
        assert len(data) == msg.length
        values = CODEC.db.decode_message(fid, data, decode_choices=False)
        for sig in msg.signals:
            if sig.minimum is not None and sig.maximum is not None:
                assert sig.minimum - 1e-6 <= values[sig.name] <= sig.maximum + 1e-6, (msg.name, sig.name, values[sig.name])


LINK = Px4Link(1)
STATE = QuadState((0.0, 0.0, 0.0))
SENDER = mav.MAVLink(None, srcSystem=245, srcComponent=190)


@SETTINGS
@given(blob=st.one_of(st.binary(min_size=0, max_size=300),
                      st.builds(lambda mid, payload: bytes([0xFD, len(payload), 0, 0, 7, 245, 190, mid & 0xFF,
                                                            (mid >> 8) & 0xFF, mid >> 16]) + payload + b"\0\0",
                                st.integers(0, 0xFFFFFF), st.binary(max_size=255)),
                      st.builds(lambda x, y, z, q: SENDER.set_attitude_target_encode(0, 1, 1, 7, q, 0, 0, 0, x).pack(SENDER),
                                st.floats(allow_nan=True, allow_infinity=True, width=32),
                                st.floats(width=32), st.floats(width=32),
                                st.lists(st.floats(allow_nan=True, width=32), min_size=4, max_size=4)),
                      st.builds(lambda tgt, cmd, p: SENDER.command_long_encode(tgt, 1, cmd, 0, *p).pack(SENDER),
                                st.sampled_from([0, 1, 2, 255]), st.sampled_from([176, 400, 511, 512, 21, 0, 65535]),
                                st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), min_size=7, max_size=7)),
                      st.builds(lambda mask, vals: SENDER.set_position_target_local_ned_encode(
                                    0, 1, 1, 1, mask, *vals, 0.0, 0.0).pack(SENDER),
                                st.integers(0, 0xFFFF),
                                st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), min_size=9, max_size=9)),
                      st.builds(lambda name, v: SENDER.param_set_encode(1, 1, name, v, 9).pack(SENDER),
                                st.sampled_from([b"COM_OF_LOSS_T", b"MPC_XY_P", b"NOPE", b"", b"\xff\xfe"]),
                                st.floats(allow_nan=True, allow_infinity=True, width=32))))
def test_mavlink_bytes_never_raise_and_are_counted(blob):
    n0 = sum(LINK.counters.values())
    for msg in LINK.parse(blob):
        LINK.handle(msg, 1.0, STATE)
    assert sum(LINK.counters.values()) >= n0
    if LINK.setpoint is not None and LINK.setpoint[0] == "attitude":
        q, thrust = LINK.setpoint[1], LINK.setpoint[2]
        assert all(math.isfinite(c) for c in q) and 0.0 <= thrust <= 1.0   # NaN never reaches the controller
