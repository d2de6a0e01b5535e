"""What the aerial controller's links deliver that is no message for it (issue 5: garbage, unknown
ids and frames for other systems are counted, never fatal): each kind counted per vehicle and
not passed on.  Frames are packed by independent pymavlink senders."""
import pytest
from pymavlink.dialects.v20 import common as mav

from drivers import aerial_config
from drivers.errors import ConfigError
from drivers.mavlink_signing import link
from firmware_py.aerial.app import AerialApp
from firmware_py.aerial.service import _why_not_up
from tests.conftest import ROOT

KEY = bytes.fromhex("3c" * 32)


def _app(signed=True):
    cfg = aerial_config.load(ROOT / "config" / "aerial.yaml")
    if signed:
        cfg["link"]["signing_key_hex"] = KEY.hex()
    return AerialApp(aerial_config.load_dict(cfg), signing_timestamp=10**9)


def _hb(sender):
    return sender.heartbeat_encode(2, 12, 0, 0, 0).pack(sender)


def test_each_kind_of_drop_is_counted_and_the_genuine_frame_passes():
    app = _app()
    vehicle1 = link(1, 1, KEY, 10**9 + 5)
    assert [m.get_type() for m in app.decode(0, _hb(vehicle1))] == ["HEARTBEAT"]
    assert app.decode(0, _hb(link(1, 1, bytes(32), 10**9 + 9))) == []          # wrong key
    assert app.decode(0, _hb(link(7, 1, KEY, 10**9 + 9))) == []                # another system, signed right
    unknown = bytearray(_hb(link(1, 1, None)))
    assert app.decode(0, b"\x00\x01\x02garbage" + bytes(unknown)) == []       # garbage, then unsigned
    assert app.rx_dropped[1] == dict.fromkeys(app.rx_dropped[1], 0)            # vehicle 2's link: nothing
    d = app.rx_dropped[0]
    assert d["signature_refused"] == 2 and d["other_system"] == 1 and d["bad_data"] >= 1, d
    why = _why_not_up(app)
    assert "vehicle 1:" in why and "2 signature refused" in why and "minute ahead" in why, why


def test_an_id_outside_the_dialect_is_counted_as_unknown():
    app = _app(signed=False)
    sender = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    frame = bytearray(sender.heartbeat_encode(2, 12, 0, 0, 0).pack(sender))
    frame[7:10] = (60000).to_bytes(3, "little")               # msgid no dialect here defines
    # the CRC_EXTRA of an unknown id cannot be checked: robust parsing returns it as unknown
    got = app.decode(0, bytes(frame))
    assert got == [] and app.rx_dropped[0] == {"bad_data": 0, "signature_refused": 0, "unknown_id": 1,
                                               "other_system": 0, "foreign_source": 0}, app.rx_dropped[0]
    assert _why_not_up(_app(signed=False)) == ": nothing was heard from them"


@pytest.mark.parametrize("bad", [0, 65535, 1 << 29, 1.5, "big"])
def test_a_receive_buffer_outside_its_range_is_refused_by_name(bad):
    cfg = aerial_config.load(ROOT / "config" / "aerial.yaml")
    cfg["link"]["receive_buffer_bytes"] = bad
    with pytest.raises(ConfigError) as exc:
        aerial_config.load_dict(cfg)
    assert "link.receive_buffer_bytes" in str(exc.value) and "65536" in str(exc.value), str(exc.value)
