"""The virtual PX4 vehicles as a real MAVLink client sees them: a separate `sim-hil multicopter`
process on loopback UDP (PX4 SITL ports), driven by pymavlink from this test, with the
reaction times read back from the simulator's MCAP log."""
import json
import os
import re
import signal
import socket
import struct
import subprocess
import sys
import time

import pytest
from pymavlink import mavutil

from drivers.mcap_read import read_mcap

from tests.aerial.conftest import vehicles
from drivers.children import popen_child, run_child

pytestmark = pytest.mark.system
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BIN = os.path.dirname(sys.executable)
VPORT, CPORT = 24580, 24540     # own port range: never collides with a real SITL on 14540


class Client:
    """A well-behaved offboard client: drains its socket all the time, so no reply is lost."""

    def __init__(self, i):
        self.m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{CPORT + i}", source_system=245)
        self.hb = self.m.wait_heartbeat(timeout=10)
        self.last = {}
        self.acks = []

    def pump(self, dt=0.0):
        end = time.monotonic() + dt
        while True:
            msg = self.m.recv_match(blocking=False)
            while msg is not None:
                self.last[msg.get_type()] = msg
                if msg.get_type() == "COMMAND_ACK":
                    self.acks.append(msg)
                msg = self.m.recv_match(blocking=False)
            if time.monotonic() >= end:
                return
            time.sleep(0.005)

    def command(self, cmd, *p, stream=None):
        self.acks.clear()
        p = list(p) + [0.0] * (7 - len(p))
        self.m.mav.command_long_send(self.m.target_system, 1, cmd, 0, *p)
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            if stream:
                stream()
            self.pump(0.02)
            for a in self.acks:
                if a.command == cmd:
                    return a.result
        return None

    def position_sp(self, x, y, z):
        self.m.mav.set_position_target_local_ned_send(0, self.m.target_system, 1, 1, 0b110111111000,
                                                      x, y, z, 0, 0, 0, 0, 0, 0, 0, 0)


@pytest.fixture
def sim(tmp_path):
    with vehicles(tmp_path, VPORT, CPORT, 40) as p:
        yield p


def _finish(p):
    p.send_signal(signal.SIGTERM)
    out, _ = p.communicate(timeout=20)
    return json.loads(out.strip().splitlines()[-1])


def test_heartbeat_is_px4s_and_ids_follow_the_instance(sim):
    for i in range(2):
        c = Client(i)
        assert (c.hb.autopilot, c.hb.type) == (mavutil.mavlink.MAV_AUTOPILOT_PX4, mavutil.mavlink.MAV_TYPE_QUADROTOR)
        assert c.m.target_system == i + 1
        assert c.hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert c.hb.custom_mode == 3 << 16          # POSCTL at boot


def test_offboard_rules_flight_and_loss_failsafe(sim):
    c = Client(0)
    TEMPORARILY = mavutil.mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert c.command(176, 1, 6, 0) == TEMPORARILY                 # no setpoint stream yet
    stream = lambda: c.position_sp(0.0, 0.0, -2.0)               # noqa: E731
    for _ in range(40):                                            # 2 s of setpoints at 20 Hz
        stream()
        c.pump(0.05)
    assert c.command(400, 1, stream=stream) == mavutil.mavlink.MAV_RESULT_ACCEPTED
    assert c.command(176, 1, 6, 0, stream=stream) == mavutil.mavlink.MAV_RESULT_ACCEPTED
    for _ in range(120):                                           # 6 s of flight
        stream()
        c.pump(0.05)
    hb, pos = c.last["HEARTBEAT"], c.last["LOCAL_POSITION_NED"]
    assert hb.custom_mode == 6 << 16 and hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert abs(pos.z + 2.0) < 0.2 and abs(pos.x) < 0.2 and abs(pos.y) < 0.2, pos
    c.pump(2.5)                                                    # the controller goes silent
    assert c.last["HEARTBEAT"].custom_mode != 6 << 16             # left OFFBOARD
    z_hold = c.last["LOCAL_POSITION_NED"].z
    assert abs(z_hold + 2.0) < 0.3                                 # and holds where it was
    summary = _finish(sim)
    log = read_mcap(summary["log"])
    ev = [(r["t_s"], r["text"]) for _, r in log.topic("/sim/events") if r["sysid"] == 1]
    t_off = next(t for t, s in ev if s == "mode OFFBOARD")
    t_fs = next(t for t, s in ev if s.startswith("failsafe"))
    fs = summary["vehicles"][0]["failsafes"][0]
    assert fs["t_s"] == t_fs
    # engaged within COM_OF_LOSS_T (1.0 s) + 0.1 s of the last setpoint
    assert 1.0 < fs["t_s"] - fs["last_setpoint_t_s"] <= 1.1, fs
    counters = summary["vehicles"][0]["counters"]
    assert summary["vehicles"][0]["datagrams_queue_dropped"] == 0, summary["vehicles"][0]
    assert counters["setpoints"] > 100
    # the last setpoint arrived at least ~6 s after OFFBOARD; the failsafe within COM_OF_LOSS_T + 0.1 s of it
    truth = [r for _, r in log.topic("/sim/vehicle_truth") if r["sysid"] == 1]
    assert t_fs - t_off > 6.0
    assert truth[-1]["mode"] == "POSCTL" and truth[-1]["armed"]


def test_parameters_list_read_set(sim):
    c = Client(1)
    c.m.mav.param_request_list_send(2, 1)
    names = {}
    end = time.monotonic() + 3
    while time.monotonic() < end and ("COM_OF_LOSS_T" not in names or len(names) < 20):
        msg = c.m.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if msg:
            names[msg.param_id] = msg
    assert names["COM_OF_LOSS_T"].param_value == pytest.approx(1.0)
    sysid = names["MAV_SYS_ID"]
    assert sysid.param_type == mavutil.mavlink.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", sysid.param_value))[0] == 2   # PX4's bytewise int
    c.m.mav.param_set_send(2, 1, b"COM_OF_LOSS_T", 0.5, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    end = time.monotonic() + 3
    echoed = None
    while time.monotonic() < end and echoed is None:   # the list may still be arriving
        msg = c.m.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if msg and msg.param_id == "COM_OF_LOSS_T" and msg.param_value == pytest.approx(0.5):
            echoed = msg
    assert echoed is not None
    c.m.mav.param_request_read_send(2, 1, b"COM_OF_LOSS_T", -1)
    msg = c.m.recv_match(type="PARAM_VALUE", blocking=True, timeout=2)
    assert msg.param_id == "COM_OF_LOSS_T" and msg.param_value == pytest.approx(0.5)


def test_garbage_nan_and_foreign_targets_are_counted_not_fatal(sim):
    c = Client(0)
    sock = c.m.port
    for blob in (b"\xfd\x09garbage", b"\x00" * 40, os.urandom(200), b"\xfe" + os.urandom(30)):
        sock.sendto(blob, ("127.0.0.1", VPORT))
    c.m.mav.set_position_target_local_ned_send(0, 1, 1, 1, 0b110111111000, float("nan"), 0, -2, 0, 0, 0, 0, 0, 0, 0, 0)
    c.m.mav.command_long_send(7, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)   # for system 7: not us
    c.pump(0.5)
    assert c.command(176, 1, 6, 0) == mavutil.mavlink.MAV_RESULT_TEMPORARILY_REJECTED   # still alive, no stream
    summary = _finish(sim)
    n = summary["vehicles"][0]["counters"]
    assert n["garbage"] >= 1 and n["nan"] == 1 and n["foreign_target"] >= 1
    assert summary["vehicles"][0]["armed"] is False


@pytest.fixture(scope="module")
def aerial_hil(tmp_path_factory):
    """One 16 s HIL flight (NTSM + DCC, two vehicles, two processes on loopback UDP), shared by
    the comparison with lockstep and the replay and playback checks."""
    import copy
    from drivers import aerial_config
    from rig.aerial_experiment import hil_run
    tmp = tmp_path_factory.mktemp("aerial_hil")
    cfg_path = os.path.join(ROOT, "config", "aerial.yaml")
    cfg = aerial_config.load(cfg_path)
    ctl = copy.deepcopy(cfg["controller"])
    for g in ctl["ntsm"]:
        g["sigma1"] = [v * 0.5 for v in g["sigma1"]]
        g["sigma2"] = [v * 0.5 for v in g["sigma2"]]
    sets = (f"link.vehicle_base_port={VPORT + 10}", f"link.client_base_port={CPORT + 10}",
            f"logging.directory={tmp}", "controller.ntsm=" + json.dumps(ctl["ntsm"]))
    hil = hil_run(cfg_path, "NTSM", "ntsm", True, False, 16.0, sets)
    return {"hil": hil, "cfg": cfg, "ctl": ctl, "dir": tmp}


def test_hil_and_lockstep_are_comparable(aerial_hil):
    """Same controller (NTSM + DCC, the reaching-law gains halved from Table 2) and vehicles, once
    over real UDP as two processes and once in lockstep at every timer phase: a short 16 s flight
    lies within the lockstep runs' spread, widened by 40 %.  The issue's 10 % on Exp. 1 itself is
    checked in tests/experiments/test_aerial_experiments.py."""
    from rig.aerial import metrics, run
    hil, cfg, ctl = aerial_hil["hil"], aerial_hil["cfg"], aerial_hil["ctl"]
    assert hil["rc"] == 0 and hil["at_stop"] == [["FLYING", ""], ["FLYING", ""]], hil
    assert hil["rx_queue_dropped"] == [0, 0], hil["rx_queue_dropped"]     # read (-1: unknown), none lost
    # nothing missing from either side's frame numbers (drivers/mavlink_link.py)
    import glob
    sim_sum = read_mcap(glob.glob(os.path.join(str(aerial_hil["dir"]), "*_multicopter_*.mcap"))[0]).metadata["run_summary"]
    assert hil["rx_seq_lost"] == [0, 0] and [v["counters"]["seq_lost"] for v in sim_sum["vehicles"]] == [0, 0], hil
    locks = [metrics(run(cfg, ctl, "ntsm", True, duration_s=16.0, phase_ticks=ph)["rows"], 2, ctl["period_s"])
             for ph in range(5)]
    for k in ("Xe1", "Ye1", "Xe2", "Ye2"):
        lo, hi = min(x[k]["IAE"] for x in locks), max(x[k]["IAE"] for x in locks)
        assert 0.6 * lo <= hil["metrics"][k]["IAE"] <= 1.4 * hi, (k, hil["metrics"][k]["IAE"], lo, hi)


def test_the_log_records_each_samples_age_and_the_client_measured_it(aerial_hil):
    """Every trajectory cycle logs how old each vehicle's LOCAL_POSITION_NED was when the loop
    used it (from the vehicle's time stamp and the client's clock offset), never negative.

    Where in that range they fall is the loop's phase against the vehicles' ticks, a lottery
    fixed at start-up: a 100 Hz stream due every 10 ms goes out on the 4 ms ticks, 12 then 8 ms
    apart, and a 20 ms loop sees the same point of that pattern every cycle.  One run's ages sat
    at 11.5 ms nearly throughout (p10 11.46, p50 11.56 ms), another's spread over 0.2-14 ms.  The
    bounds: the longest gap (12 ms) plus the stamp's flooring to whole ms (1 ms) is the oldest a
    sample can be without scheduling delay, so the median stays within 14 ms (1 ms of delivery
    delay on top); 95 % within 16 ms leaves 3 ms for the VM's stalls of either process.  A clock
    offset taken wrong, or the loop reading anything but the newest sample, breaks them."""
    import glob
    import statistics
    log = glob.glob(os.path.join(str(aerial_hil["dir"]), "*_aerial_*.mcap"))[0]
    ages = [a for _, rec in read_mcap(log).topic("/aerial/tracking") for a in rec["sample_age_s"]]
    assert len(ages) > 1000
    assert min(ages) >= 0.0 and max(ages) <= aerial_hil["cfg"]["controller"]["telemetry_stale_s"]
    gap_s, stamp_s = 0.012, 0.001
    assert statistics.median(ages) <= gap_s + stamp_s + 0.001, statistics.median(ages)
    within = sum(a <= gap_s + stamp_s + 0.003 for a in ages) / len(ages)
    assert within >= 0.95, within


def test_replay_of_the_aerial_recording_is_bit_exact_and_a_gain_change_shows(aerial_hil):
    """firmware-py replay of the HIL controller log: every datagram the loop sent is rebuilt
    byte for byte from the datagrams it received; a changed DCC gain differs from the first
    trajectory cycle on, never before (take-off is position setpoints, which DCC does not touch)."""
    import glob
    log = glob.glob(os.path.join(str(aerial_hil["dir"]), "*_aerial_*.mcap"))
    assert len(log) == 1, log
    run = lambda *extra: json.loads(subprocess.run([os.path.join(BIN, "firmware-py"), "replay", log[0], "--json", *extra],
                                                   capture_output=True, text=True, timeout=120).stdout)
    same = run()
    assert same["kind"] == "aerial" and same["missing_records"] == 0 and same["recording_complete"]
    assert same["cycles"] > 700 and same["mismatched_cycles"] == 0 and same["max_abs_output_diff"] == 0.0
    assert same["first_mismatch"] is None
    changed = run("--set", "controller.dcc_phi=0.9")
    first_trajectory_cycle = min(_trajectory_cycles(log[0]))
    assert changed["mismatched_cycles"] > 0 and changed["max_abs_output_diff"] > 0.0
    assert changed["first_mismatch"]["cycle"] >= first_trajectory_cycle, (changed["first_mismatch"], first_trajectory_cycle)
    assert "SET_ATTITUDE_TARGET" in changed["first_mismatch"]["signal"]


def test_an_aerial_recording_with_a_part_gone_replays_up_to_the_gap(aerial_hil):
    """The budget deletes a long run's middle parts: replay ends where the first gone part began
    (what the controller heard then is lost) and counts the cycles after it, instead of reporting
    mismatches from there on.  The recording is the HIL flight's, its records from seq 4000 to
    6000 taken out as a deleted part would take them: whole cycles' batches (the received
    datagrams drained at a wake, its cycle, what it sent), as the writer cuts parts between
    batches only."""
    import glob
    from firmware_py.aerial.replay import replay_aerial
    path = glob.glob(os.path.join(str(aerial_hil["dir"]), "*_aerial_*.mcap"))[0]
    whole = replay_aerial(read_mcap(path), path, None)
    log = read_mcap(path)
    cycle_seqs = [r["seq"] for _, r in log.topic("/aerial/cycle")]
    opens = sorted(cycle_seqs + [r["seq"] for _, r in log.topic("/mavlink/rx")])

    def batch_start(near: int) -> int:
        """The first record of the batch after the last cycle before seq `near`."""
        last_cycle = max(c for c in cycle_seqs if c < near)
        return min(q for q in opens if q > last_cycle)
    lo, hi = batch_start(4000), batch_start(6000)
    for topic in ("/mavlink/rx", "/mavlink/tx", "/aerial/cycle"):
        log.messages[topic] = [(t, r) for t, r in log.messages[topic] if not lo <= r["seq"] < hi]
    log.missing_parts, log.complete = [path[:-5] + ".part2.mcap"], False
    cut = replay_aerial(log, path, None)
    before = sum(1 for _, r in log.topic("/aerial/cycle") if r["seq"] < lo)
    after = sum(1 for _, r in log.topic("/aerial/cycle") if r["seq"] >= hi)
    assert whole["mismatched_cycles"] == 0 and whole["cycles_after_a_gap_not_replayed"] == 0
    assert cut["mismatched_cycles"] == 0 and cut["cycles"] == before and cut["cycles_after_a_gap_not_replayed"] == after
    assert 0 < before < whole["cycles"] and after > 0 and cut["missing_parts"] == log.missing_parts


def _trajectory_cycles(path):
    """Cycle numbers whose datagrams include an attitude setpoint: the law's output, after take-off."""
    import bisect
    from pymavlink.dialects.v20 import common as mav
    log = read_mcap(path)
    cycle_at = {r["seq"]: r["cycle"] for _, r in log.topic("/aerial/cycle")}
    starts = sorted(cycle_at)
    out = []
    for _, r in log.topic("/mavlink/tx"):
        m = (mav.MAVLink(None).parse_buffer(bytes.fromhex(r["data"])) or [None])[0]
        if m is not None and m.get_type() == "SET_ATTITUDE_TARGET":
            out.append(cycle_at[starts[bisect.bisect_right(starts, r["seq"]) - 1]])
    return out


def test_playback_sends_the_recorded_setpoints_with_their_timing(aerial_hil):
    """sim-hil play of the aerial log at 8x: every datagram the controller sent reaches the
    vehicles' ports, in order, as MAVLink from system 245, at 1/8 of the recorded span."""
    import glob
    import socket as so
    log = glob.glob(os.path.join(str(aerial_hil["dir"]), "*_aerial_*.mcap"))[0]
    recorded = [r for _, r in sorted(read_mcap(log).topic("/mavlink/tx"), key=lambda x: x[1]["seq"])]
    base = VPORT + 30
    socks = []
    for i in range(2):
        s = so.socket(so.AF_INET, so.SOCK_DGRAM)
        s.bind(("127.0.0.1", base + i))
        s.settimeout(0.2)
        socks.append(s)
    p = popen_child([os.path.join(BIN, "sim-hil"), "play", log, "--rate", "8",
                          "--set", f"link.vehicle_base_port={base}", "--set", f"link.client_base_port={base + 10}"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    got = [[], []]
    t_first = t_last = None
    deadline = time.monotonic() + 60
    import select
    while time.monotonic() < deadline and (p.poll() is None or any(select.select(socks, [], [], 0)[0])):
        for i, s in enumerate(socks):
            try:
                data = s.recv(4096)
            except so.timeout:
                continue
            now = time.monotonic()
            t_first = t_first or now
            t_last = now
            got[i].append(data)
    out, err = p.communicate(timeout=10)
    for s in socks:
        s.close()
    assert p.returncode == 0, err
    for i in range(2):
        want = [bytes.fromhex(r["data"]) for r in recorded if r["vehicle"] == i]
        assert got[i] == want, (i, len(got[i]), len(want))
    from pymavlink.dialects.v20 import common as mav
    parser = mav.MAVLink(None)
    msgs = [m for d in got[0] for m in (parser.parse_buffer(d) or [])]
    assert msgs and all(m.get_srcSystem() == 245 for m in msgs)
    span = recorded[-1]["t_s"] - recorded[0]["t_s"]
    assert span / 8 * 0.8 < t_last - t_first < span / 8 + 5.0, (t_last - t_first, span)


def test_report_of_the_aerial_recording(aerial_hil, tmp_path):
    """firmware-py report on the aerial log: the four plots and a table whose IAE of vehicle 1's
    X error is the one summed here straight from the recorded positions."""
    import glob
    log = glob.glob(os.path.join(str(aerial_hil["dir"]), "*_aerial_*.mcap"))[0]
    out = tmp_path / "rep"
    r = subprocess.run([os.path.join(BIN, "firmware-py"), "report", log, "--out", str(out)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    for png in ("xy_paths.png", "axis_errors.png", "sync_errors.png", "client_states.png"):
        assert (out / png).stat().st_size > 10_000, png
    rows = [rec for _, rec in read_mcap(log).topic("/aerial/tracking")]
    dt = (rows[-1]["t_s"] - rows[0]["t_s"]) / (len(rows) - 1)
    iae = sum(abs(rec["p_ref_ned_m"][0][0] - rec["p_ned_m"][0][0]) for rec in rows) * 100 * dt
    line = next(ln for ln in (out / "report.md").read_text().splitlines() if ln.startswith("| Xe1 |"))
    assert float(line.split("|")[2]) == pytest.approx(iae, abs=0.01)


def test_a_signed_hil_flight_keeps_its_key_out_of_the_logs_and_replays_with_it(tmp_path):
    """Both processes signing (link.signing_key_hex): the flight comes up, no genuine frame is
    refused, both logs hold '<redacted>' for the key, and replay asks for it, then matches."""
    import glob
    from rig.aerial_experiment import hil_run
    key = "a7" * 32
    sets = (f"link.vehicle_base_port={VPORT + 40}", f"link.client_base_port={CPORT + 40}",
            f"logging.directory={tmp_path}", f"link.signing_key_hex={key}")
    hil = hil_run(os.path.join(ROOT, "config", "aerial.yaml"), "NTSM", "ntsm", True, False, 3.0, sets)
    assert hil["rc"] == 0 and hil["at_stop"] == [["FLYING", ""], ["FLYING", ""]], hil
    fw_log = glob.glob(str(tmp_path / "*_aerial_*.mcap"))[0]
    sim_log = glob.glob(str(tmp_path / "*_multicopter_*.mcap"))[0]
    for p in (fw_log, sim_log):
        assert read_mcap(p).metadata["config"]["resolved"]["link"]["signing_key_hex"] == "<redacted>"
    vehicles = read_mcap(sim_log).metadata["run_summary"]["vehicles"]
    assert all(v["counters"]["bad_signature"] == 0 and v["counters"]["setpoints"] > 100 for v in vehicles)
    exe = os.path.join(BIN, "firmware-py")
    no_key = subprocess.run([exe, "replay", fw_log, "--json"], capture_output=True, text=True, timeout=120)
    assert no_key.returncode == 2 and "signing" in no_key.stderr
    with_key = subprocess.run([exe, "replay", fw_log, "--json", "--set", f"link.signing_key_hex={key}"],
                              capture_output=True, text=True, timeout=120)
    r = json.loads(with_key.stdout)
    assert r["mismatched_cycles"] == 0 and r["cycles"] > 500 and key not in with_key.stdout


def test_mavproxy_sees_the_vehicle_and_its_mode_changes(sim, tmp_path):
    """MAVProxy (PyPI) as the ground station in the middle, as on a field: it takes vehicle 1's
    link and forwards it to a pymavlink client, which arms and switches OFFBOARD, then Hold.
    MAVProxy must recognise a PX4 vehicle, download its parameters and show each mode change, and
    its `link` command must count (almost) no lost packets from the vehicle's frame numbers: with
    every frame numbered 0, as until 2026-12-16, it showed 99.6 % loss."""
    exe = os.path.join(BIN, "mavproxy.py")
    if not os.path.exists(exe):
        pytest.skip("MAVProxy is not installed (a test extra: pip install -e '.[test]')")
    out = open(tmp_path / "mavproxy.out", "w")
    gcs = popen_child([sys.executable, exe, f"--master=udpin:127.0.0.1:{CPORT}", f"--out=udpout:127.0.0.1:{CPORT + 60}",
                            "--source-system=255", f"--state-basedir={tmp_path}"],
                           cwd=tmp_path, stdin=subprocess.PIPE, stdout=out, stderr=subprocess.STDOUT, text=True)
    try:
        c = Client(60)                                     # behind MAVProxy's --out
        stream = lambda: c.position_sp(0.0, 0.0, -2.0)     # noqa: E731
        for _ in range(40):
            stream()
            c.pump(0.05)
        assert c.command(400, 1, stream=stream) == mavutil.mavlink.MAV_RESULT_ACCEPTED
        assert c.command(176, 1, 6, 0, stream=stream) == mavutil.mavlink.MAV_RESULT_ACCEPTED
        for _ in range(40):
            stream()
            c.pump(0.05)
        assert c.command(176, 1, 4, 3, stream=stream) == mavutil.mavlink.MAV_RESULT_ACCEPTED   # Hold (AUTO_LOITER)
        deadline = time.monotonic() + 15.0                  # MAVProxy fetches the parameters on its own
        while time.monotonic() < deadline and "parameters" not in (tmp_path / "mavproxy.out").read_text():
            c.pump(0.5)
        gcs.stdin.write("link\n")                          # MAVProxy's own link statistics
        gcs.stdin.flush()
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and "link 1 OK" not in (tmp_path / "mavproxy.out").read_text():
            c.pump(0.2)
    finally:
        try:
            gcs.stdin.close()
        except OSError:
            pass
        gcs.terminate()
        try:
            gcs.wait(timeout=10)
        except subprocess.TimeoutExpired:
            gcs.kill()
        out.close()
    text = (tmp_path / "mavproxy.out").read_text()
    assert "Detected vehicle 1:1" in text, text[-2000:]
    assert "ARMED" in text and "Mode OFFBOARD" in text and "Mode LOITER" in text, text[-2000:]
    assert text.index("Mode OFFBOARD") < text.index("Mode LOITER")
    assert re.search(r"Received (\d+) parameters", text), text[-2000:]
    link = re.search(r"link 1 OK \((\d+) packets, .*?(\d+) lost, ([\d.]+)% loss", text)
    assert link and int(link.group(1)) > 500 and float(link.group(3)) < 5.0, text[-2000:]


def test_after_an_unclean_stop_the_aerial_controller_does_not_arm(tmp_path):
    """A run marker left by a killed instance (drivers/run_marker.py): the next aerial controller
    sends the vehicles nothing — no arming, no OFFBOARD — says why, and exits 3 keeping the marker."""
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "running").write_text("pid 1 running since 2026-12-14T00:00:00Z\n")
    with vehicles(tmp_path, VPORT + 70, CPORT + 70, 20) as sim_p:
        fw = run_child([os.path.join(BIN, "firmware-py"), "run", "--config", os.path.join(ROOT, "config", "aerial.yaml"),
                             "--set", f"link.vehicle_base_port={VPORT + 70}", "--set", f"link.client_base_port={CPORT + 70}",
                             "--set", f"logging.directory={tmp_path}", "--duration", "5"],
                            capture_output=True, text=True, timeout=60, env=dict(os.environ, RUNTIME_DIRECTORY=str(run_dir)))
        time.sleep(1.0)
        summary = _finish(sim_p)
    assert fw.returncode == 3 and "not armed" in fw.stderr, fw.stderr[-1000:]
    assert (run_dir / "running").exists()
    for v in summary["vehicles"]:
        assert v["armed"] is False and v["counters"]["commands"] == 0 and v["counters"]["setpoints"] == 0, v


# How a flight ends: (the controller's --duration, the vehicles' scenario, the ending's name, the
# end state of each client, its exit code).  Telemetry of vehicle 2 cut 8 s in: its client is FAULT
# (stale) and asks it to Hold itself; the loop then ends and vehicle 1 is asked to Hold as well.
ENDINGS = {"sigterm": (40, (), "SIGTERM", [["HOLD", ""], ["HOLD", ""]], 0),
           "sighup": (40, (), "SIGHUP", [["HOLD", ""], ["HOLD", ""]], 0),     # a dropped ssh session
           "duration": (3, (), "duration", [["HOLD", ""], ["HOLD", ""]], 0),
           "fault": (40, ('faults=[{"kind": "telemetry_drop", "vehicle": 1, "at_s": 8.0, "duration_s": 30.0}]',),
                     "fault", [["HOLD", ""], ["FAULT", "vehicle telemetry stale"]], 3),
           # the link of vehicle 2 drops both ways; what the vehicle receives comes back after
           # 0.45 s: the first three Hold requests (telemetry stale at 8.2 s, 0.1 s apart) are lost,
           # the fourth lands before the failsafe would (no setpoint since 8.0 s + COM_OF_LOSS_T)
           "fault_lossy": (40, ('faults=[{"kind": "telemetry_drop", "vehicle": 1, "at_s": 8.0, "duration_s": 30.0},'
                                ' {"kind": "inbound_drop", "vehicle": 1, "at_s": 8.0, "duration_s": 0.45}]',),
                           "fault", [["HOLD", ""], ["FAULT", "vehicle telemetry stale"]], 3)}


@pytest.mark.parametrize("ending", list(ENDINGS))
def test_however_the_flight_ends_every_vehicle_is_asked_to_hold_before_the_failsafe_would(tmp_path, ending):
    """Reliability row 14 for the aerial controller (DESIGN: SIGTERM -> the vehicles asked to
    Hold), and the same at the end of --duration and after one vehicle's FAULT: the controller
    does not leave a vehicle on its last attitude setpoint for the offboard-loss failsafe's
    COM_OF_LOSS_T; it asks each to Hold, watches their heartbeats say so, logs it and exits.  The
    vehicles' own logs show Hold and no failsafe, 1.5 s later still."""
    import threading
    fw_duration, sim_sets, stopped_by, end_states, rc = ENDINGS[ending]
    with vehicles(tmp_path, VPORT + 80, CPORT + 80, 60, sim_sets) as sim_p:
        fw = popen_child([os.path.join(BIN, "firmware-py"), "run", "--config", os.path.join(ROOT, "config", "aerial.yaml"),
                          "--set", f"link.vehicle_base_port={VPORT + 80}", "--set", f"link.client_base_port={CPORT + 80}",
                          "--set", f"logging.directory={tmp_path}", "--duration", str(fw_duration)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        lines = []
        reader = threading.Thread(target=lambda: lines.extend(iter(fw.stderr.readline, "")), daemon=True)
        reader.start()
        deadline = time.monotonic() + 45
        while sum("FLYING" in ln for ln in lines) < 2 and time.monotonic() < deadline and fw.poll() is None:
            time.sleep(0.1)
        assert sum("FLYING" in ln for ln in lines) == 2, lines
        if stopped_by.startswith("SIG"):
            time.sleep(1.0)
            fw.send_signal(getattr(signal, stopped_by))
        out, err_rest = fw.communicate(timeout=60)
        reader.join(timeout=5)
        stderr_text = "".join(lines) + (err_rest or "")      # the reader and communicate share the pipe
        time.sleep(1.5)                      # past COM_OF_LOSS_T: a failsafe would have shown by now
        sim_p.send_signal(getattr(signal, stopped_by) if stopped_by.startswith("SIG") else signal.SIGTERM)
        sim_out, _ = sim_p.communicate(timeout=20)
    sim_summary = json.loads(sim_out.strip().splitlines()[-1])      # the simulator stops cleanly on it too
    assert sim_summary["stopped_by"] == (stopped_by if stopped_by.startswith("SIG") else "SIGTERM"), sim_summary
    assert fw.returncode == rc, lines[-10:]
    s = json.loads(out.strip().splitlines()[-1])
    assert s["clients"] == end_states and s["stopped_by"] == stopped_by, (s["clients"], s["stopped_by"])
    assert s["at_stop"][0] == ["FLYING", ""], s["at_stop"]
    import glob
    fw_log = read_mcap(glob.glob(str(tmp_path / "*_aerial_*.mcap"))[0])
    stops = [r for _, r in fw_log.topic("/aerial/stop")]
    held_at_stop = (0,) if ending.startswith("fault") else (0, 1)
    for i in held_at_stop:
        mine = [r for r in stops if r["vehicle"] == i]
        assert mine[0]["data"] and mine[0]["state"] == "STOPPING" and mine[-1]["state"] == "HOLD", mine
    if ending.startswith("fault"):
        # the faulted vehicle cannot answer (no telemetry): its Hold request went out five times,
        # the first in the faulting cycle, four more after the loop
        again = [r for r in stops if r["vehicle"] == 1 and r["data"]]
        assert len(again) == 4 and all(r["state"] == "FAULT" for r in again), again
        assert ("<4>firmware-py: vehicle 2: FAULT at stop vehicle telemetry stale (its Hold request "
                "unanswered after 5 tries)") in stderr_text, stderr_text[-1500:]
    sim_log = read_mcap(glob.glob(str(tmp_path / "*_multicopter_*.mcap"))[0])
    events = [(r["sysid"], r["text"]) for _, r in sim_log.topic("/sim/events")]
    for sysid in (1, 2):
        texts = [t for v, t in events if v == sysid]
        assert "mode HOLD" in texts and not any(t.startswith("failsafe") for t in texts), texts
    rep = subprocess.run([os.path.join(BIN, "firmware-py"), "replay", s["log"], "--json"], capture_output=True,
                         text=True, timeout=120)
    r = json.loads(rep.stdout)
    assert r["mismatched_cycles"] == 0 and r["cycles"] > 100, r        # the stop's requests lie outside the cycles


class FlyingController:
    """`firmware-py run` on the aerial config as its own process, its journal read as it comes;
    returns once both clients say FLYING."""

    def __init__(self, tmp_path, vport: int, cport: int, duration_s: float = 40, extra_sets=()):
        import threading
        self.p = popen_child([os.path.join(BIN, "firmware-py"), "run", "--config", os.path.join(ROOT, "config", "aerial.yaml"),
                              "--set", f"link.vehicle_base_port={vport}", "--set", f"link.client_base_port={cport}",
                              "--set", f"logging.directory={tmp_path}", "--duration", str(duration_s),
                              *[x for kv in extra_sets for x in ("--set", kv)]],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.lines: list = []
        self.reader = threading.Thread(target=lambda: self.lines.extend(iter(self.p.stderr.readline, "")), daemon=True)
        self.reader.start()
        deadline = time.monotonic() + 45
        while self.flying < 2 and time.monotonic() < deadline and self.p.poll() is None:
            time.sleep(0.1)
        assert self.flying == 2, self.lines

    def in_the_circle(self, after_s: float = 2.0) -> None:
        """Returns after_s after the controller said the trajectory started (or 15 s at most)."""
        deadline = time.monotonic() + 15
        while not any("trajectory started" in ln for ln in self.lines) and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(after_s)

    @property
    def flying(self) -> int:
        return sum("FLYING" in ln for ln in self.lines)

    def stop(self) -> dict:
        """SIGTERM if still running; its summary.  self.lines then holds the whole journal (the
        reader and communicate share the pipe)."""
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGTERM)
        out, err_rest = self.p.communicate(timeout=60)
        self.reader.join(timeout=5)
        self.lines += (err_rest or "").splitlines()
        return json.loads(out.strip().splitlines()[-1])


def _mavlink_seq(frame: bytes) -> int | None:
    """The sender's packet sequence byte of one MAVLink frame (v2: byte 4, v1: byte 2)."""
    if frame[:1] == b"\xfd" and len(frame) > 4:
        return frame[4]
    if frame[:1] == b"\xfe" and len(frame) > 2:
        return frame[2]
    return None


SMALLEST_QUEUE = "link.receive_buffer_bytes=65536"     # the smallest allowed: the kernel's 131072, ~157 datagrams
# the vehicles wait 3 s before their offboard-loss failsafe, so a 1.5 s stall of the controller is
# the controller's business alone
PATIENT_VEHICLES = "simulation.px4_params={MC_ROLL_P: 12.0, MC_PITCH_P: 12.0, COM_OF_LOSS_T: 3.0}"


def test_a_controller_stalled_for_1_5_s_loses_no_telemetry_and_flies_on(tmp_path):
    """The controller is stopped (SIGSTOP) for 1.5 s in flight: the ~450 datagrams each vehicle
    sends meanwhile would overflow the kernel's default receive queue (212992 bytes, ~256 of them),
    which then drops the newest, and the controller would wake to telemetry too old to fly on.
    The configured queue (link.receive_buffer_bytes, 524288: ~1260) holds them all: nothing is
    lost, the first cycle after the stall reads fresh samples and both vehicles fly on."""
    import glob
    with vehicles(tmp_path, VPORT + 140, CPORT + 140, 60, extra_sets=(PATIENT_VEHICLES,)) as sim_p:
        fw = FlyingController(tmp_path, VPORT + 140, CPORT + 140)
        fw.in_the_circle()
        fw.p.send_signal(signal.SIGSTOP)
        stopped = time.monotonic()
        time.sleep(1.5)
        fw.p.send_signal(signal.SIGCONT)
        stall_s = time.monotonic() - stopped
        time.sleep(2.0)
        s = fw.stop()
        sim_summary = _finish(sim_p)
    print("stall", round(stall_s, 3), "queue dropped", s["rx_queue_dropped"], "seq lost", s["rx_seq_lost"],
          "SO_RCVBUF", s["receive_buffer_bytes"], "gaps", s["loop_gaps"], "at stop", s["at_stop"])
    assert s["receive_buffer_bytes"] == 2 * 524288, s["receive_buffer_bytes"]        # the kernel doubles it
    assert s["rx_queue_dropped"] == [0, 0] and s["rx_seq_lost"] == [0, 0], (s["rx_queue_dropped"], s["rx_seq_lost"])
    assert s["at_stop"] == [["FLYING", ""], ["FLYING", ""]], s["at_stop"]
    assert [v["failsafes"] for v in sim_summary["vehicles"]] == [[], []], sim_summary["vehicles"]
    rows = [r for _, r in read_mcap(glob.glob(str(tmp_path / "*_aerial_*.mcap"))[0]).topic("/aerial/tracking")]
    gap = max(range(1, len(rows)), key=lambda j: rows[j]["t_s"] - rows[j - 1]["t_s"])
    assert rows[gap]["t_s"] - rows[gap - 1]["t_s"] > 1.4, (rows[gap - 1]["t_s"], rows[gap]["t_s"])   # the stall
    # what the first cycle after it read: the newest sample each vehicle sent, not one from the
    # stall's first second (its age is measured from the vehicle's own stamp)
    assert max(rows[gap]["sample_age_s"]) < 0.05, rows[gap]


def test_a_controller_stalled_past_the_offboard_loss_timeout_faults_and_never_takes_over_again(tmp_path):
    """The same 1.5 s stop in the circle, with the vehicles' default COM_OF_LOSS_T (1 s), which the
    controller read from each before arming: both vehicles' failsafe takes them out of OFFBOARD
    while the controller is stopped.  Running again, its first cycle sees that its own setpoint
    stream stopped for longer than that, FAULTs on both vehicles, asks both to Hold and exits 3;
    it never switches a vehicle back to OFFBOARD by itself: both end in Hold, not flown.  (Until
    2026-12-17 it waited for the vehicles' 1 Hz heartbeats to say so, and which vehicle's came
    first decided which one faulted; ci77 failed on that.)"""
    with vehicles(tmp_path, VPORT + 170, CPORT + 170, 60) as sim_p:
        fw = FlyingController(tmp_path, VPORT + 170, CPORT + 170)
        fw.in_the_circle()
        fw.p.send_signal(signal.SIGSTOP)
        time.sleep(1.5)
        fw.p.send_signal(signal.SIGCONT)
        rc = fw.p.wait(timeout=20)
        s = fw.stop()
        time.sleep(0.5)
        sim_summary = _finish(sim_p)
    print("rc", rc, "at stop", s["at_stop"], "clients", s["clients"],
          [(v["mode"], v["failsafes"]) for v in sim_summary["vehicles"]])
    assert rc == 3 and s["stopped_by"] == "fault", (rc, s["stopped_by"])
    stalled = re.compile(r"setpoint stream stopped for 1\.[5-9]\d s \(this controller stalled\), longer than the "
                         r"vehicle's COM_OF_LOSS_T 1 s: it has left OFFBOARD")
    assert all(st == "FAULT" and stalled.fullmatch(why) for st, why in s["at_stop"]), s["at_stop"]
    assert s["clients"] == s["at_stop"], s["clients"]         # still the fault after the Hold was answered
    for v in sim_summary["vehicles"]:
        (f,) = v["failsafes"]                               # once, COM_OF_LOSS_T after the last setpoint
        assert 1.0 <= f["t_s"] - f["last_setpoint_t_s"] <= 1.1, f
        assert f["action"] == 0 and v["mode"] == "HOLD", v        # Position (COM_OBL_RC_ACT 0), then our Hold
    assert s["rx_queue_dropped"] == [0, 0], s["rx_queue_dropped"]


def test_a_stalled_controller_says_how_many_datagrams_its_full_receive_queues_dropped(tmp_path):
    """The controller, its receive queues set to the smallest allowed (~157 datagrams), is stopped
    (SIGSTOP) for 1.5 s in flight: each vehicle's ~300 datagrams/s overflow them and the kernel
    drops the rest.  When
    it runs again the controller says so while it flies, in the journal and on /aerial/alarm, per
    vehicle; its summary's count agrees with the vehicles' own sequence numbers: the drops are
    the gaps in the sequence the controller recorded (mod 256, MAVLink's sequence is one byte),
    and no more than the vehicle sent less what the controller received."""
    import glob
    with vehicles(tmp_path, VPORT + 90, CPORT + 90, 60) as sim_p:
        fw = FlyingController(tmp_path, VPORT + 90, CPORT + 90, extra_sets=(SMALLEST_QUEUE,))
        lines = fw.lines
        time.sleep(1.0)
        fw.p.send_signal(signal.SIGSTOP)
        time.sleep(1.5)
        fw.p.send_signal(signal.SIGCONT)
        deadline = time.monotonic() + 5
        while not any("ALARM: vehicle 2" in ln for ln in lines) and time.monotonic() < deadline:
            time.sleep(0.05)
        alarmed_live = [ln for ln in lines if "ALARM: vehicle" in ln]
        s = fw.stop()
        sim_summary = _finish(sim_p)
    assert any("ALARM: vehicle 1: the kernel dropped" in ln for ln in alarmed_live), lines[-10:]
    assert any("ALARM: vehicle 2: the kernel dropped" in ln for ln in alarmed_live), lines[-10:]
    assert any("vehicle 1: " in ln and "frame(s) missing from its numbering" in ln for ln in lines), lines[-10:]
    log = read_mcap(glob.glob(str(tmp_path / "*_aerial_*.mcap"))[0])
    alarms = [r for _, r in log.topic("/aerial/alarm")]
    rx = log.topic("/mavlink/rx")
    for i in (0, 1):
        dropped = s["rx_queue_dropped"][i]
        assert dropped > 100, s["rx_queue_dropped"]          # far more than a scheduling hiccup
        mine = [r for r in alarms if r["vehicle"] == i]
        assert mine and mine[0]["kind"] == "rx_queue_dropped" and 0 < mine[0]["count"] <= dropped, alarms
        assert "full receive queue" in mine[0]["text"], alarms
        seqs = [q for q in (_mavlink_seq(bytes.fromhex(r["data"])) for _, r in rx if r["vehicle"] == i) if q is not None]
        gaps = sum((b - a - 1) % 256 for a, b in zip(seqs, seqs[1:]))
        assert gaps % 256 == dropped % 256 and s["rx_seq_lost"][i] == gaps, (gaps, dropped, s["rx_seq_lost"])
        assert dropped <= sim_summary["vehicles"][i]["datagrams_out"] - len(seqs), (dropped, sim_summary["vehicles"][i])
    assert sim_summary["vehicles"][0]["datagrams_queue_dropped"] == 0, sim_summary["vehicles"][0]


def test_a_stalled_vehicle_says_how_many_datagrams_its_full_receive_queue_dropped(tmp_path):
    """The simulator is stopped (SIGSTOP) while a ground station sends vehicle 1 2,000 heartbeats:
    the kernel keeps what fits in its receive queue and drops the rest.  Running again, the
    vehicle says so in the journal and its /sim/events; its summary's count is exactly what was
    sent less what it received, and its frame-number count sees the same loss (mod 256)."""
    from drivers.mavlink_link import pack_next
    from pymavlink.dialects.v20 import common as mavlink2
    sent = 2000
    with vehicles(tmp_path, VPORT + 100, CPORT + 100, 60, extra_sets=(SMALLEST_QUEUE,), stderr=subprocess.PIPE) as sim_p:
        gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sim_p.send_signal(signal.SIGSTOP)
        try:
            for _ in range(sent):
                out.sendto(pack_next(gcs.heartbeat_encode(6, 8, 0, 0, 4), gcs), ("127.0.0.1", VPORT + 100))
        finally:
            sim_p.send_signal(signal.SIGCONT)
        time.sleep(1.5)                         # the next once-a-second reading of the drop count
        out.sendto(pack_next(gcs.heartbeat_encode(6, 8, 0, 0, 4), gcs), ("127.0.0.1", VPORT + 100))
        sent += 1                               # one after the gap: its number shows the loss
        time.sleep(0.2)
        sim_p.send_signal(signal.SIGTERM)
        so, se = sim_p.communicate(timeout=20)
        out.close()
    v = json.loads(so.strip().splitlines()[-1])["vehicles"][0]
    dropped = v["datagrams_queue_dropped"]
    assert 0 < dropped == sent - v["datagrams_in"], v
    assert v["counters"]["seq_lost"] == dropped % 256, v["counters"]
    assert f"vehicle 1: ALARM: the kernel dropped {dropped} datagram(s)" in se, se[-1500:]
    import glob
    events = [r["text"] for _, r in read_mcap(glob.glob(str(tmp_path / "*_multicopter_*.mcap"))[0]).topic("/sim/events")
              if r["sysid"] == 1]
    assert any(t.startswith(f"ALARM: the kernel dropped {dropped} datagram(s)") for t in events), events


def test_datagrams_to_the_controller_from_anywhere_but_the_vehicle_are_dropped_unread(tmp_path):
    """Another program on this machine writes to the controller's port for vehicle 1 (signing off,
    as by default on loopback): heartbeats posing as vehicle 1 in POSCTL, every 20 ms for 3 s.  Read,
    they would make its client FAULT ("vehicle left OFFBOARD") and land the flight in Hold; the
    controller drops every one unread because it does not come from the vehicle's address, counts
    them, alarms at the 1st, 10th and 100th, and both vehicles fly on."""
    import glob
    from drivers.mavlink_link import pack_next
    from pymavlink.dialects.v20 import common as mavlink2
    with vehicles(tmp_path, VPORT + 110, CPORT + 110, 60):
        fw = FlyingController(tmp_path, VPORT + 110, CPORT + 110)
        lines = fw.lines
        time.sleep(2.5)                                      # past the client's 2 s grace after FLYING
        poser = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        rogue = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        posctl = 3 << 16                                     # PX4 custom mode POSCTL
        sent = 0
        for _ in range(150):
            hb = poser.heartbeat_encode(2, 12, 1 | 128, posctl, 4)    # MAV_TYPE_QUADROTOR, PX4, armed
            rogue.sendto(pack_next(hb, poser), ("127.0.0.1", CPORT + 110))
            sent += 1
            time.sleep(0.02)
        time.sleep(1.5)                                      # a real heartbeat or two after the last one
        rogue.close()
        s = fw.stop()
    assert s["at_stop"] == [["FLYING", ""], ["FLYING", ""]], (s["at_stop"], lines[-6:])
    assert s["rx_dropped"][0]["foreign_source"] == sent and s["rx_dropped"][1]["foreign_source"] == 0, s["rx_dropped"]
    said = [ln for ln in lines if "ALARM: vehicle 1:" in ln and "not the vehicle's" in ln]
    assert [int(re.search(r"vehicle 1: (\d+) datagram", ln).group(1)) for ln in said] == [1, 10, 100], said
    alarms = [r for _, r in read_mcap(glob.glob(str(tmp_path / "*_aerial_*.mcap"))[0]).topic("/aerial/alarm")]
    assert [(r["kind"], r["count"]) for r in alarms] == [("foreign_source", 1), ("foreign_source", 10),
                                                          ("foreign_source", 100)], alarms


def test_the_vehicle_answers_only_its_first_partner_as_px4_does(sim, tmp_path):
    """PX4's UDP link locks its partner on the first datagram (on loopback) and never re-learns
    it; datagrams from anyone are still read.  A second client writing from another port is
    obeyed, but the answer goes to the partner, and its telemetry stays there too."""
    c = Client(0)                                            # bound to the vehicle's remote port
    assert c.command(512, 148) == mavutil.mavlink.MAV_RESULT_ACCEPTED      # REQUEST_MESSAGE AUTOPILOT_VERSION
    other = mavutil.mavlink_connection("udpout:127.0.0.1:%d" % VPORT, source_system=246)
    other.mav.command_long_send(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)
    c.acks.clear()
    c.pump(1.0)
    assert [a.command for a in c.acks] == [512], c.acks          # the partner hears the answer
    assert other.recv_match(blocking=True, timeout=1.0) is None  # the other client hears nothing
    other.close()
    summary = _finish(sim)
    assert summary["vehicles"][0]["counters"]["commands"] == 2
    import glob
    events = [r["text"] for _, r in read_mcap(glob.glob(str(tmp_path / "*_multicopter_*.mcap"))[0]).topic("/sim/events")
              if r["sysid"] == 1]
    assert events.count(f"partner 127.0.0.1:{CPORT}") == 1, events


def test_a_half_second_stall_of_the_controller_does_not_tip_the_vehicles_over(tmp_path):
    """The controller's process stopped (SIGSTOP) for 0.5 s while both vehicles fly the circle,
    under their 1 s offboard-loss failsafe: running again it reads the telemetry that queued up
    and flies on.  Until 2026-12-16 its time-delay estimate then divided 0.5 s of motion by L^2
    and the vehicles tilted to 77 deg and strayed 2.7 m; the vehicles' own ground truth must now
    stay under 25 deg of tilt (an undisturbed flight: about 10)."""
    import glob
    import math as _m
    with vehicles(tmp_path, VPORT + 120, CPORT + 120, 60):
        fw = FlyingController(tmp_path, VPORT + 120, CPORT + 120)
        time.sleep(12.0)                                   # take-off, then into the circle
        fw.p.send_signal(signal.SIGSTOP)
        time.sleep(0.5)
        fw.p.send_signal(signal.SIGCONT)
        time.sleep(3.0)
        s = fw.stop()
    assert s["at_stop"] == [["FLYING", ""], ["FLYING", ""]], s["at_stop"]
    assert s["loop_gaps"]["count"] >= 1 and s["loop_gaps"]["max_s"] >= 0.45, s["loop_gaps"]

    def tilt_deg(q):
        return _m.degrees(_m.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2)))))
    truth = read_mcap(glob.glob(str(tmp_path / "*_multicopter_*.mcap"))[0]).topic("/sim/vehicle_truth")
    cycles = [t for t, _ in read_mcap(s["log"]).topic("/aerial/cycle")]
    resumed = max(range(1, len(cycles)), key=lambda k: cycles[k] - cycles[k - 1])
    after = [tilt_deg(r["q"]) for t, r in truth if cycles[resumed - 1] <= t <= cycles[resumed] + 3e9]
    assert after and max(after) < 25.0, max(after)
    # replay runs the recording as it ran, the stall included
    rep = subprocess.run([os.path.join(BIN, "firmware-py"), "replay", s["log"], "--json"], capture_output=True,
                         text=True, timeout=120)
    r = json.loads(rep.stdout)
    assert r["mismatched_cycles"] == 0 and r["cycles"] > 500, r


def test_a_loop_kept_late_faults_both_vehicles_into_hold_and_replays(tmp_path):
    """Reliability row 11 over the real processes: the controller's process is stopped for 50 ms
    and let run for 3 ms, over and over in the circle, so every cycle wakes past the end of its
    period (a wake late by less than a period is no overrun: 30 ms stops would not do).
    After controller.max_overruns_in_row of them in a row (3 here) it FAULTs both vehicles, asks each to
    Hold and exits 3 (under systemd its watchdog pets stop with the loop).  Patient vehicles
    (COM_OF_LOSS_T 3 s): they hold because they were asked to, not by their failsafe.  The log
    records each cycle's overrun flag, so the replay reaches the same FAULT bit for bit."""
    import glob
    from firmware_py.aerial.replay import replay_aerial
    # 3 in a row here, not the configured 10: when a release falls inside a 3 ms run window after
    # its cycle finished, the next cycle is on time and the count starts again (measured: 1 run in
    # 10 never saw 10 in a row in 20 stops); this test is about what the service does with them
    k_max = 3
    with vehicles(tmp_path, VPORT + 210, CPORT + 210, 60, extra_sets=(PATIENT_VEHICLES,)) as sim_p:
        fw = FlyingController(tmp_path, VPORT + 210, CPORT + 210, extra_sets=(f"controller.max_overruns_in_row={k_max}",))
        fw.in_the_circle(1.0)
        for _ in range(60):
            if fw.p.poll() is not None:
                break
            fw.p.send_signal(signal.SIGSTOP)
            time.sleep(0.05)
            fw.p.send_signal(signal.SIGCONT)
            time.sleep(0.003)
        try:
            rc = fw.p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            rc = None                                  # stopped below, and the flags said
        s = fw.stop()
        time.sleep(0.5)
        sim_summary = _finish(sim_p)
    path = glob.glob(str(tmp_path / "*_aerial_*.mcap"))[0]
    log = read_mcap(path)
    flags = [r["overrun"] for _, r in log.topic("/aerial/cycle")]
    reason = f"{k_max} loop overruns in a row"
    assert rc == 3 and s["at_stop"] == [["FAULT", reason], ["FAULT", reason]], (rc, s["at_stop"], flags[-40:])
    assert s["timing"]["overruns"] >= k_max, s["timing"]
    for v in sim_summary["vehicles"]:
        assert v["mode"] == "HOLD" and v["failsafes"] == [], (v["mode"], v["failsafes"])
    assert flags[-k_max:] == [True] * k_max, flags[-k_max - 2:]
    rep = replay_aerial(log, path, None)
    assert rep["mismatched_cycles"] == 0 and rep["cycles"] == len(flags), rep
