"""MAVLink 2 signing (reliability row 20): forged, replayed and unsigned frames are refused and
alarmed on, and one forged frame with a future timestamp does not lock the genuine stream out —
the flaw of pymavlink's own check, shown here first so the test of our fix means something."""
import copy
import os

import pytest
from pymavlink.dialects.v20 import common as mav

from drivers import aerial_config
from drivers.errors import ConfigError
from drivers.mavlink_signing import is_signature_reject, link, signing_key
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


def _with_file(value):
    c = aerial_config.load(os.path.join(ROOT, "config", "aerial.yaml"))
    c["link"]["signing_key_file"] = str(value)
    return c


def _key_file(path, content: bytes, mode=0o600):
    path.write_bytes(content)
    os.chmod(path, mode)
    return path


@pytest.mark.parametrize("content", [KEY.hex().encode() + b"\n", KEY.hex().upper().encode(), KEY],
                         ids=["hex+newline", "upper-hex", "raw"])
def test_the_key_from_a_file_is_the_key(tmp_path, content):
    c = aerial_config.load_dict(_with_file(_key_file(tmp_path / "k", content)))
    assert signing_key(c["link"]) == KEY


def test_a_relative_key_file_is_a_systemd_credential(tmp_path, monkeypatch):
    creds = tmp_path / "credentials"
    creds.mkdir()
    _key_file(creds / "mavlink-key", KEY.hex().encode(), 0o400)
    monkeypatch.setenv("CREDENTIALS_DIRECTORY", str(creds))
    monkeypatch.chdir(tmp_path)            # not found here: only the credential directory has it
    c = aerial_config.load_dict(_with_file("mavlink-key"))
    assert signing_key(c["link"]) == KEY
    monkeypatch.delenv("CREDENTIALS_DIRECTORY")
    with pytest.raises(ConfigError, match="cannot read mavlink-key: No such file"):
        aerial_config.load_dict(_with_file("mavlink-key"))


@pytest.mark.parametrize("content,mode,why", [
    (KEY.hex().encode(), 0o644, "has mode 0644: group or others may use it"),
    (KEY.hex().encode(), 0o640, "has mode 0640: group or others may use it"),
    (KEY.hex()[:-2].encode(), 0o600, "holds 62 bytes that are neither 32 raw bytes nor 64 hex digits"),
    (b"z" * 64, 0o600, "holds 64 bytes that are neither"),
    (b"", 0o600, "holds 0 bytes"),
], ids=["world-readable", "group-readable", "short", "not-hex", "empty"])
def test_a_bad_key_file_is_refused_saying_what_is_wrong(tmp_path, content, mode, why):
    with pytest.raises(ConfigError) as e:
        aerial_config.load_dict(_with_file(_key_file(tmp_path / "k", content, mode)))
    text = str(e.value)
    assert "'link.signing_key_file'" in text and why in text and "chmod 600" in text, text


def test_a_missing_key_file_or_a_directory_is_refused(tmp_path):
    for value, why in ((tmp_path / "nope", "No such file"), (tmp_path, "is not a regular file")):
        with pytest.raises(ConfigError, match=why):
            aerial_config.load_dict(_with_file(value))


def test_a_key_from_both_places_is_refused(tmp_path):
    c = _with_file(_key_file(tmp_path / "k", KEY.hex().encode()))
    c["link"]["signing_key_hex"] = KEY.hex()
    with pytest.raises(ConfigError, match="link.signing_key_file.*one source for the key"):
        aerial_config.load_dict(c)


FAKETIME_LIB = "/usr/lib/x86_64-linux-gnu/faketime/libfaketime.so.1"
DAY_IN_SIGNING_UNITS = 86400 * 100_000                 # signing timestamps count 10 us


def test_a_controller_restarted_a_day_behind_is_taken_back_with_keys_from_files(tmp_path):
    """Reliability row 22 on the signed MAVLink link, over the two real processes.  The vehicles
    keep running while the controller flies, stops, and flies again with its wall clock a day
    behind (libfaketime in that process alone; the host's clock is never touched), as a
    companion computer without a real-time clock starts after a reboot.  Its signing
    timestamps then start a day behind the stream the vehicles hold for it; the first signed
    frame it hears from each vehicle must put its own timestamp past that, so that nothing it
    sends is refused.  (With a receive parser apart from the sending link, the second flight
    had 100+ frames refused and ended in FAULT, its arm command unanswered: 2026-12-16.)
    The keys come from files: the vehicles' as a systemd credential (a relative name under
    $CREDENTIALS_DIRECTORY), the controller's raw by absolute path; replay reads it again."""
    import glob
    import json
    import signal
    import subprocess
    import sys
    from datetime import datetime, timedelta

    from drivers.children import popen_child, run_child
    from drivers.mcap_read import read_mcap
    if not os.path.exists(FAKETIME_LIB):
        pytest.skip("libfaketime is not installed (Debian: faketime; make test installs it as root)")
    bindir, config = os.path.dirname(sys.executable), os.path.join(ROOT, "config", "aerial.yaml")
    creds = tmp_path / "credentials"
    creds.mkdir()
    _key_file(creds / "mavlink-key", KEY.hex().encode() + b"\n", 0o400)
    own_key = _key_file(tmp_path / "controller.key", KEY)
    ports = ["--set", "link.vehicle_base_port=24780", "--set", "link.client_base_port=24740"]
    sim = popen_child([os.path.join(bindir, "sim-hil"), "multicopter", "--config", config, *ports,
                       "--set", "link.signing_key_file=mavlink-key", "--set", f"logging.directory={tmp_path / 'sim'}"],
                      env=dict(os.environ, CREDENTIALS_DIRECTORY=str(creds)),
                      stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    runs = []
    try:
        assert sim.stdout.readline().strip() == "READY"
        # the monotonic clock stays real, and so must the deadlines of waits on it: libfaketime's
        # "monotonic fix" (on by default with this glibc) reads them as faked, so the GIL's timed
        # waits return at once and the threads spin.  With it on, the day-behind controller had
        # 25 loop gaps of up to 0.32 s in a 4.5 s flight, ~4.5x the futex calls and 3x the CPU; off,
        # none (2026-12-17)
        day_behind = {"FAKETIME": "-1d", "DONT_FAKE_MONOTONIC": "1", "FAKETIME_FORCE_MONOTONIC_FIX": "0",
                      "LD_PRELOAD": FAKETIME_LIB}
        for n, clock in enumerate(({}, day_behind)):
            fw = run_child([os.path.join(bindir, "firmware-py"), "run", "--config", config, "--duration", "3", *ports,
                            "--set", f"link.signing_key_file={own_key}", "--set", f"logging.directory={tmp_path / str(n)}"],
                           env=dict(os.environ, **clock), capture_output=True, text=True, timeout=120)
            assert fw.returncode == 0, fw.stderr[-2000:]
            runs.append(json.loads(fw.stdout.strip().splitlines()[-1]))
    finally:
        sim.send_signal(signal.SIGTERM)
        sim.communicate(timeout=30)
    for r in runs:
        assert r["at_stop"] == [["FLYING", ""], ["FLYING", ""]], r["at_stop"]
        assert r["clients"] == [["HOLD", ""], ["HOLD", ""]], r["clients"]       # and left in Hold
    logs = [read_mcap(r["log"]) for r in runs]
    stamps = [datetime.strptime(os.path.basename(r["log"])[:16], "%Y%m%dT%H%M%SZ") for r in runs]
    # the file names carry each process's own wall clock: the second flew later, a day earlier
    assert timedelta(days=1) - timedelta(minutes=5) < stamps[0] - stamps[1] < timedelta(days=1), stamps
    first_ts = [int(lg.metadata["software"]["signing_initial_timestamp"]) for lg in logs]
    assert abs((first_ts[0] - first_ts[1]) - DAY_IN_SIGNING_UNITS) < 120 * 100_000, first_ts   # a day behind
    vehicles = read_mcap(glob.glob(str(tmp_path / "sim" / "*_multicopter_*.mcap"))[0]).metadata["run_summary"]["vehicles"]
    for v in vehicles:
        assert v["counters"]["bad_signature"] == 0 and v["counters"]["setpoints"] > 2 * 100, v["counters"]
    for lg in logs:
        assert lg.metadata["config"]["resolved"]["link"]["signing_key_file"] == str(own_key)
    rep = subprocess.run([os.path.join(bindir, "firmware-py"), "replay", runs[1]["log"], "--json"],
                         capture_output=True, text=True, timeout=120)
    r = json.loads(rep.stdout)
    # every cycle the run had, replayed to the bit.  (Not a count from the 20 ms period: a loaded
    # machine misses releases, 129 of them once with a CPU hog beside the suite, and the run then
    # has fewer cycles than its 3 s would hold; the log says how many it had)
    assert r["mismatched_cycles"] == 0 and r["cycles"] == runs[1]["timing"]["cycles"] > 0, (r, runs[1]["timing"])
    assert r["cycles_after_a_gap_not_replayed"] == 0 and r["recording_complete"], r


def _with_host(host, **link):
    c = aerial_config.load(os.path.join(ROOT, "config", "aerial.yaml"))
    c["link"].update(host=host, **link)
    return c


@pytest.mark.parametrize("host,why", [("0.0.0.0", "not a wildcard"), ("::1", "the IPv4 address of one interface"),
                                      ("localhost", "the IPv4 address of one interface")])
def test_a_wildcard_or_a_name_is_refused_as_the_link_address(host, why):
    with pytest.raises(ConfigError, match=why) as e:
        aerial_config.load_dict(_with_host(host))
    assert "'link.host'" in str(e.value)


def test_beyond_loopback_the_link_must_be_signed_or_unsigned_by_choice():
    """The reference's rule: unsigned traffic only by explicit choice.  On loopback only this
    machine's processes reach the ports; on any other address the whole network does."""
    for host in ("127.0.0.1", "127.0.0.2"):
        assert aerial_config.load_dict(_with_host(host))["link"]["host"] == host
    with pytest.raises(ConfigError, match="a loopback address while signing is off") as e:
        aerial_config.load_dict(_with_host("192.0.2.2"))
    assert "'link.host'" in str(e.value) and "link.allow_unsigned_beyond_loopback" in str(e.value)
    assert aerial_config.load_dict(_with_host("192.0.2.2", signing_key_hex=KEY.hex()))["link"]["host"] == "192.0.2.2"
    assert aerial_config.load_dict(_with_host("192.0.2.2", allow_unsigned_beyond_loopback=True))["link"]["host"]
