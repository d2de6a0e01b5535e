"""MAVLink 2 signing (reliability row 20): forged, replayed and unsigned frames are refused and
alarmed on, and one forged frame with a future timestamp does not lock the genuine stream out —
the flaw of pymavlink's own check, shown here first so the test of our fix means something."""
import copy
import os

import pytest
from pymavlink.dialects.v20 import common as mav

from drivers import aerial_config
from drivers.errors import ConfigError
from drivers.mavlink_signing import is_signature_reject, link
from rig.aerial import run
from tests.aerial.conftest import ROOT

KEY = bytes.fromhex("5a" * 32)


def _hb(sender):
    return sender.heartbeat_encode(6, 12, 0, 0, 0).pack(sender)


def _stock_receiver(key):
    m = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    m.robust_parsing = True
    m.signing.secret_key = key
    return m


def _accepted(receiver, data):
    return [m.get_type() for m in receiver.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]


def test_pymavlink_alone_is_locked_out_by_one_forged_frame():
    genuine = link(245, 190, KEY, 1000)
    forger = link(245, 190, bytes(32), 10**12)            # wrong key, far-future timestamp
    stock = _stock_receiver(KEY)
    assert _accepted(stock, _hb(genuine)) == ["HEARTBEAT"]
    assert _accepted(stock, _hb(forger)) == []             # refused, but its timestamp was recorded
    assert _accepted(stock, _hb(genuine)) == []             # ... and now the real stream is refused


def test_ours_refuses_forged_replayed_and_unsigned_and_keeps_the_real_stream():
    genuine = link(245, 190, KEY, 1000)
    forger = link(245, 190, bytes(32), 10**12)
    rx = link(1, 1, KEY, 0)
    first = _hb(genuine)
    assert _accepted(rx, first) == ["HEARTBEAT"]
    forged = rx.parse_buffer(_hb(forger))
    assert len(forged) == 1 and is_signature_reject(forged[0])
    assert _accepted(rx, _hb(genuine)) == ["HEARTBEAT"]          # not locked out
    assert _accepted(rx, first) == []                              # a replay: its timestamp is old
    unsigned = link(245, 190, None)
    u = rx.parse_buffer(_hb(unsigned))
    assert len(u) == 1 and is_signature_reject(u[0])


@pytest.fixture(scope="module")
def cfg():
    return aerial_config.load(os.path.join(ROOT, "config", "aerial.yaml"))


def _fly(cfg, key_hex, faults):
    c = copy.deepcopy(cfg)
    c["link"]["signing_key_hex"] = key_hex
    c["faults"] = faults
    c = aerial_config.load_dict(c)
    return run(c, c["controller"], "ntsm", True, duration_s=5.0)


ATTACK = [{"kind": "forged_setpoint", "vehicle": 0, "at_s": 11.0, "duration_s": 1.0}]


def test_a_signed_flight_refuses_the_attacker_and_alarms(cfg):
    r = _fly(cfg, KEY.hex(), ATTACK)
    link0 = r["sim"].vehicles[0].link
    sent = r["sim"].faults.applied["forged_setpoint"]
    assert sent >= 40 and link0.counters["bad_signature"] == sent
    assert any("ALARM" in text for _, text in link0.events)
    assert r["clients"] == [("FLYING", ""), ("FLYING", "")]
    assert min(-x["p"][0][2] for x in r["rows"]) > 1.5              # vehicle 1 stays near its 2 m
    assert link0.mav.signing.goodsig_count >= 0.9 * r["sim"].t / 0.02   # every 20 ms setpoint was signed and checked


def test_without_signing_the_same_attack_brings_the_vehicle_down(cfg):
    r = _fly(cfg, "", ATTACK)
    assert min(-x["p"][0][2] for x in r["rows"]) < 1.0, "the forged zero-thrust setpoints were obeyed"


def test_a_bad_key_is_refused_with_its_key():
    c = aerial_config.load(os.path.join(ROOT, "config", "aerial.yaml"))
    c["link"]["signing_key_hex"] = "abc"
    with pytest.raises(ConfigError) as e:
        aerial_config.load_dict(c)
    assert "link.signing_key_hex" in str(e.value)
