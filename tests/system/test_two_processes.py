"""Two real processes (sim-hil excavator, firmware-py run) on udp_multicast, as `make run` does.

Checks the MCAP files with the mcap library's own reader, the frame accounting on both
sides, that the HIL run agrees with the lockstep run, and what happens when frames go bad
or stop coming while the loop runs.
"""
import copy
import json
import os
import re
import signal
import subprocess
import sys
import time

import can
import pytest
from mcap.reader import make_reader

from drivers.can import codec as cc
from drivers.can.bus import UdpMulticastBus
from drivers.can.e2e import frame_crc
from drivers.can.records import ValveCmd1
from firmware_py.demo import run_demo
from tests.conftest import CONFIG, DBC, lockstep_line
from tests.injections import bad_frames, expected_counts
from tests.machine_stall import run_again_after_a_stall
from drivers.children import popen_child

pytestmark = pytest.mark.system
BIN = os.path.dirname(sys.executable)
# a multicast port of the tests' own, so a rig running `make run` on this machine meanwhile
# (default port 43113) and the tests never hear each other
PORT = 43121


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """`make run`'s two processes; once more, into a fresh folder, only when the controller's
    FAULT is what a stall of this VM does and both logs show that stall (tests/machine_stall.py):
    the loop's timing has its own tests and benchmarks."""
    def run():
        logs = tmp_path_factory.mktemp("logs")
        rc, result = run_demo(str(CONFIG), [f"logging.directory={logs}", f"bus.port={PORT}"], quiet=True)
        return rc, result, logs
    return run_again_after_a_stall(run, lambda r: (r[1]["firmware"], r[1]["sim"]))


def test_demo_runs_to_done_and_leaves_two_readable_mcap_files(demo):
    rc, r, logs = demo
    assert rc == 0, r
    assert r["firmware"]["final_state"] == "DONE"
    # nothing lost in either node's receive queue (and the sender's own filtered frames not counted)
    assert r["firmware"]["frames"]["bus"]["rx_queue_dropped"] == 0, r["firmware"]["frames"]
    assert r["sim"]["frames"]["bus"]["rx_queue_dropped"] == 0, r["sim"]["frames"]
    files = sorted(p.name for p in logs.glob("*.mcap"))
    assert len(files) == 2 and any("_firmware_" in f for f in files) and any("_sim_" in f for f in files)
    for path, topics in ((r["firmware"]["log"], {"/can/rx", "/can/tx", "/ctrl/inputs", "/ctrl/command",
                                                 "/ctrl/control", "/ctrl/timing", "/ctrl/state"}),
                         (r["sim"]["log"], {"/can/rx", "/can/tx", "/sim/ground_truth", "/sim/timing", "/tf", "/scene"})):
        with open(path, "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            counts = {summary.channels[cid].topic: n for cid, n in summary.statistics.channel_message_counts.items()}
            meta = {m.name for m in reader.iter_metadata()}
        assert topics <= set(counts), counts
        assert all(counts[t] > 0 for t in topics)
        assert {"config", "software", "run_summary"} <= meta
        assert summary.schemas and all(s.encoding == "jsonschema" for s in summary.schemas.values())
        if path == r["sim"]["log"]:     # Foxglove's 3D panel knows these channels by schema name
            names = {summary.channels[c].topic: summary.schemas[summary.channels[c].schema_id].name for c in summary.channels}
            assert names["/tf"] == "foxglove.FrameTransforms" and names["/scene"] == "foxglove.SceneUpdate"
            assert counts["/tf"] == counts["/sim/ground_truth"]


def test_frames_accounted_and_nothing_rejected(demo):
    _, r, _ = demo
    fw, sim = r["firmware"], r["sim"]
    assert fw["frames"]["rx_rejected"] == 0 and sim["frames"]["rx_rejected"] == 0
    assert fw["frames"]["rx_accepted"] > 6000 and sim["frames"]["rx_accepted"] > 1800
    # every frame the controller sent came back over multicast and the kernel's socket filter
    # dropped it by source port before the socket: none reached the loop, none was taken in
    assert fw["frames"]["bus"]["own_filter"] and sim["frames"]["bus"]["own_filter"]
    assert fw["frames"]["bus"]["tx"] > 1800 and fw["frames"]["bus"]["rx_own_dropped"] == 0
    assert fw["log_records"]["records_dropped"] == 0
    # every frame either process put on the bus is in its log, the last safe commands and the
    # simulator's goodbye heartbeats included, and every frame it took in
    for side in (fw, sim):
        with open(side["log"], "rb") as f:
            s = make_reader(f).get_summary()
        counts = {s.channels[c].topic: n for c, n in s.statistics.channel_message_counts.items()}
        assert counts["/can/tx"] == side["frames"]["bus"]["tx"], (side["log"], counts, side["frames"]["bus"])
        taken = side["frames"]["rx_accepted"] + side["frames"]["rx_rejected"] + side["frames"].get("rx_stale_at_start", 0)
        assert counts["/can/rx"] == taken, (counts, side["frames"])
    # the valve driver never timed out while the controller was talking to it (it does, by
    # design, once the controller has exited and the simulator is still up), unless the
    # controller's own command log shows it stalled for about the timeout just before (this VM
    # stops whole processes for tens of ms now and then; the driver is then right to time out)
    m = r["metrics"]
    assert m["driver_timeouts_unexplained"] == 0, m
    assert m["driver_timeouts_while_controller_up"] <= 2 * m["controller_command_gaps_near_timeout"], m


def test_hil_and_lockstep_agree_within_a_centimetre(demo, base_cfg):
    """Same controller, same plant: the HIL run lands within 1 cm of the lockstep runs.  The HIL
    controller's timer phase against the sensor frames is arbitrary, so lockstep is run at
    several phases and the HIL figures must fall within 1 cm of that spread."""
    _, r, _ = demo
    hil = r["metrics"]["tip_error_truth"]
    locks = [lockstep_line(copy.deepcopy(base_cfg), phase_s) for phase_s in (0.001, 0.005, 0.009)]
    for key in ("max_abs_m", "mean_abs_m"):
        lo, hi = min(x[key] for x in locks), max(x[key] for x in locks)
        assert lo - 0.01 < hil[key] < hi + 0.01, (key, hil[key], lo, hi)


# ---- faults while the loop runs -------------------------------------------------------------
def _start(tmp_path, extra=()):
    sets = ["--set", f"logging.directory={tmp_path}", "--set", f"bus.port={PORT}"]
    for kv in extra:
        sets += ["--set", kv]
    sim = popen_child([os.path.join(BIN, "sim-hil"), "excavator", "--config", str(CONFIG), *sets],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    assert sim.stdout.readline().strip() == "READY"
    fw = popen_child([os.path.join(BIN, "firmware-py"), "run", "--config", str(CONFIG), *sets],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return sim, fw


def _wait_for(fw, text, timeout_s=20.0):
    t0 = time.monotonic()
    seen = []
    while time.monotonic() - t0 < timeout_s:
        line = fw.stderr.readline()
        seen.append(line)
        if text in line:
            return seen
    raise AssertionError(f"never saw {text!r}: {seen}")


def _finish(sim, fw):
    try:
        fw.wait(timeout=3.0)      # a controller that reached DONE or FAULT exits by itself
    except subprocess.TimeoutExpired:
        pass
    for p in (fw, sim):
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    fw_out = fw.communicate(timeout=30)[0]
    sim_out = sim.communicate(timeout=30)[0]
    last = lambda s: json.loads([l for l in s.splitlines() if l.startswith("{")][-1])
    return last(fw_out), last(sim_out), fw.returncode


def _inject_during_run(tmp_path, base_cfg, send, until: str):
    """Start both processes; once the controller is in RUN, a third node on the same multicast
    group sends what `send(bus, codec)` sends; wait for the controller to log `until`."""
    sim, fw = _start(tmp_path)
    try:
        _wait_for(fw, "state RUN")
        bus = UdpMulticastBus(base_cfg["bus"]["channel"], PORT, 1 << 20)
        send(bus, cc.Codec(DBC))
        bus.close()
        _wait_for(fw, until)
    finally:
        result = _finish(sim, fw)
    return result


def test_injected_bad_frames_are_counted_by_kind_and_never_crash(tmp_path, base_cfg):
    """The same table of bad frames as the vcan test (tests/injections.py), as python-can messages."""
    injections = bad_frames(cc.Codec(DBC))

    def send(bus, codec):
        for inj in injections:
            for _ in range(inj.repeat):
                bus.send_raw(inj.message())

    fw_sum, sim_sum, rc = _inject_during_run(tmp_path, base_cfg, send, "state DONE")
    assert fw_sum["final_state"] == "DONE" and rc == 0
    # every kind counted exactly: nothing else rejected, nothing lost, on either side
    for side, summary in (("controller", fw_sum), ("simulator", sim_sum)):
        rej = {k: v for k, v in summary["frames"]["rejects"].items() if v}
        assert rej == dict(expected_counts(injections, side)), (side, rej)


def test_foreign_valve_command_faults_the_controller(tmp_path, base_cfg):
    def send(bus, codec):
        fid, data, _ = codec.encode("VALVE_CMD_1", ValveCmd1(600.0, 0.0, 0.0, 0xA), 9)
        bus.send(fid, data)

    fw_sum, _, rc = _inject_during_run(tmp_path, base_cfg, send, "state FAULT")
    assert fw_sum["final_state"] == "FAULT" and fw_sum["fault_bits"] & 2 and rc == 3
    assert fw_sum["frames"]["rejects"]["masquerade"] == 1


def test_simulator_frozen_mid_run_faults_the_controller_within_four_periods(tmp_path):
    sim, fw = _start(tmp_path)
    try:
        _wait_for(fw, "state RUN")
        time.sleep(0.5)
        sim.send_signal(signal.SIGSTOP)          # every sensor frame stops at once
        _wait_for(fw, "state FAULT", timeout_s=5.0)
        sim.send_signal(signal.SIGCONT)
    finally:
        fw_sum, sim_sum, rc = _finish(sim, fw)
    assert fw_sum["final_state"] == "FAULT" and fw_sum["fault_bits"] & 1 and rc == 3
    assert "missing for 4 cycles" in fw_sum["reason"]
    # the controller's last commands were all 0 mA: read them back from its log
    from drivers.mcap_read import read_mcap
    cmds = read_mcap(fw_sum["log"]).topic("/ctrl/command")
    fault_at = next(i for i, (_, c) in enumerate(cmds) if c["state"] == 15)
    assert all(c["currents_ma"] == [0.0] * 6 and not c["energise"] for _, c in cmds[fault_at:])


@pytest.mark.parametrize("stall_s", [0.06, 0.15])
def test_a_stall_of_the_controller_shorter_than_the_valve_drivers_timeout_is_ridden_out(tmp_path, stall_s):
    """The controller stopped (SIGSTOP) 3 s into the line.  60 ms -- the VM's own stalls reach
    40-70 ms -- is short of the valve driver's 100 ms command timeout: the valves hold the last
    command, the controller reads what queued up and finishes the line inside the +-4 cm band
    (undisturbed: 3.3 cm; measured 3.4 cm after 30-90 ms stalls, 2026-12-17).  150 ms is past
    it: the driver zeroes its coils and disarms, says so, and the controller FAULTs on that and
    commands 0 mA from then on -- it never restarts the motion by itself."""
    from drivers.mcap_read import read_mcap
    from firmware_py.analysis import hil_summary
    sim, fw = _start(tmp_path)
    try:
        _wait_for(fw, "state RUN")
        time.sleep(3.0)
        fw.send_signal(signal.SIGSTOP)
        time.sleep(stall_s)
        fw.send_signal(signal.SIGCONT)
        fw.wait(timeout=30)
    finally:
        fw_sum, sim_sum, rc = _finish(sim, fw)
    tip = hil_summary(fw_sum["log"], sim_sum["log"])["tip_error_truth"]
    print("stall", stall_s, fw_sum["final_state"], fw_sum["reason"], "overruns", fw_sum["timing"]["overruns"],
          "tip max", tip["max_abs_m"], "mean", tip["mean_abs_m"])
    assert fw_sum["timing"]["overruns"] >= 1, fw_sum["timing"]          # the stall was seen as a late cycle
    if stall_s < 0.1:
        assert fw_sum["final_state"] == "DONE" and rc == 0, fw_sum["reason"]
        assert tip["max_abs_m"] < 0.04, tip
        return
    assert fw_sum["final_state"] == "FAULT" and rc == 3, fw_sum["reason"]
    assert "reports a command timeout" in fw_sum["reason"], fw_sum["reason"]
    cmds = read_mcap(fw_sum["log"]).topic("/ctrl/command")
    fault_at = next(i for i, (_, c) in enumerate(cmds) if c["state"] == 15)
    assert all(c["currents_ma"] == [0.0] * 6 and not c["energise"] for _, c in cmds[fault_at:])


def test_a_stalled_controller_is_told_the_kernel_dropped_its_frames(tmp_path):
    """A controller that stops reading (SIGSTOP, 0.6 s) with a receive buffer of ~160 frames:
    the simulator's frames overflow its queue and the kernel drops them.  The controller says
    so (journal, /bus/alarm, summary) once it runs again, so lost sensor frames read as its own
    doing; the simulator, which read all along and sent over a thousand frames its own socket
    filter dropped (and the kernel counted), reports none."""
    from drivers.mcap_read import read_mcap
    sim, fw = _start(tmp_path, ["bus.receive_buffer_bytes=65536"])
    try:
        _wait_for(fw, "state RUN")
        fw.send_signal(signal.SIGSTOP)
        time.sleep(0.6)
        fw.send_signal(signal.SIGCONT)
        seen = _wait_for(fw, "ALARM: the kernel dropped", timeout_s=10.0)
    finally:
        fw_sum, sim_sum, rc = _finish(sim, fw)
    n = fw_sum["frames"]["bus"]["rx_queue_dropped"]
    print("rx_queue_dropped", n, "sim tx", sim_sum["frames"]["bus"]["tx"])
    assert n > 0, fw_sum["frames"]
    assert "from this node's full receive queue (SO_RCVBUF" in seen[-1], seen[-1]
    alarms = [a for _, a in read_mcap(fw_sum["log"]).topic("/bus/alarm")]
    assert alarms and 0 < alarms[0]["rx_queue_dropped"] <= n, alarms
    assert sim_sum["frames"]["bus"]["rx_queue_dropped"] == 0 and sim_sum["frames"]["bus"]["tx"] > 1000, sim_sum["frames"]


def test_a_run_logged_in_parts_replays_whole_and_up_to_a_missing_part(tmp_path):
    """A HIL run whose logs are cut into parts of 0.3 MB: replay reads the controller's parts
    as one recording and matches every cycle; with a middle part gone (as the budget deletes
    them) it matches every cycle before the gap and says how many after it were not replayed,
    instead of reporting the controller changed."""
    rc, r = run_demo(str(CONFIG), [f"logging.directory={tmp_path}", f"bus.port={PORT}", "logging.max_file_mb=0.3"],
                     quiet=True)
    assert rc == 0, r
    parts = r["firmware"]["log_records"]["parts"]
    assert len(parts) >= 3, parts
    exe = os.path.join(BIN, "firmware-py")

    def replay():
        out = subprocess.run([exe, "replay", parts[0], "--json"], capture_output=True, text=True, timeout=120)
        return out.returncode, json.loads(out.stdout)
    code, whole = replay()
    assert code == 0 and whole["mismatched_cycles"] == 0 and whole["cycles"] == r["firmware"]["timing"]["cycles"], whole
    assert whole["cycles_after_a_gap_not_replayed"] == 0 and whole["missing_parts"] == []
    os.unlink(parts[1])
    code, cut = replay()
    assert code == 0 and cut["mismatched_cycles"] == 0 and cut["missing_parts"] == [parts[1]], cut
    assert 0 < cut["cycles"] < whole["cycles"] and cut["cycles_after_a_gap_not_replayed"] > 0, cut
    assert cut["cycles"] + cut["cycles_after_a_gap_not_replayed"] < whole["cycles"]     # part 2's are gone
    # the seconds of the lost part are the log's silence, not a stall of the controller's commands
    from firmware_py.analysis import hil_summary
    m = hil_summary(parts[0], r["sim"]["log"])
    assert m["controller_command_gaps_near_timeout"] == 0 and m["driver_timeouts_unexplained"] == 0, m
    assert m["driver_timeouts_while_controller_up"] == m["driver_timeouts_in_unlogged_spans"] == 0, m


def test_python_can_and_cantools_read_the_simulator_frames(tmp_path, base_cfg):
    """An independent client — python-can's own udp_multicast bus and cantools' decoder, as a
    user's `cantools monitor -i udp_multicast` would — reads and decodes our traffic."""
    import cantools

    db = cantools.database.load_file(str(DBC))
    sim = popen_child([os.path.join(BIN, "sim-hil"), "excavator", "--config", str(CONFIG),
                            "--set", f"logging.directory={tmp_path}", "--set", f"bus.port={PORT}"],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert sim.stdout.readline().strip() == "READY"
        bus = can.Bus(interface="udp_multicast", channel=base_cfg["bus"]["channel"], port=PORT)
        names = set()
        try:
            for _ in range(300):
                m = bus.recv(timeout=2.0)
                assert m is not None
                decoded = db.decode_message(m.arbitration_id, m.data, decode_choices=False)
                assert decoded["crc"] == frame_crc(m.arbitration_id, bytes(m.data[:7]))
                names.add(db.get_message_by_frame_id(m.arbitration_id).name)
        finally:
            bus.shutdown()
    finally:
        sim.send_signal(signal.SIGTERM)
        sim.communicate(timeout=30)
    assert {"ANG_BOOM", "ANG_ARM", "ANG_BUCKET", "ANG_SWING", "PRESS_1", "PRESS_2", "PRESS_3"} <= names


def test_replay_of_the_recording_is_bit_exact_and_a_gain_change_shows(demo):
    """firmware-py replay: the controller rebuilt from the recorded configuration, fed the
    recorded inputs, reproduces every recorded command exactly; a changed gain does not."""
    _, r, _ = demo
    exe = os.path.join(BIN, "firmware-py")
    same = subprocess.run([exe, "replay", r["firmware"]["log"], "--json"], capture_output=True, text=True, timeout=120)
    assert same.returncode == 0, same.stderr
    s = json.loads(same.stdout)
    assert s["cycles"] > 900 and s["mismatched_cycles"] == 0 and s["max_abs_output_diff"] == 0.0 and s["first_mismatch"] is None
    tuned = subprocess.run([exe, "replay", r["firmware"]["log"], "--set", "controller.boom.kw=0.003", "--json"],
                           capture_output=True, text=True, timeout=120)
    t = json.loads(tuned.stdout)
    assert t["mismatched_cycles"] > 100 and t["max_abs_output_diff"] > 1.0
    m = t["first_mismatch"]
    assert m["signal"] in ("boom_up_ma", "boom_down_ma", "state") and m["recorded"] != m["replayed"]
    # the switching gain acts from RUN on, once the integral surface has left zero: the
    # difference must begin within the first cycles of RUN, never before
    from drivers.mcap_read import read_mcap
    k_run = next(rec["cycle"] for _, rec in read_mcap(r["firmware"]["log"]).topic("/ctrl/state") if rec["name"] == "RUN")
    assert k_run <= m["cycle"] <= k_run + 5, (m, k_run)


def test_export_to_candump_and_blf_read_back_by_python_can_and_cantools(demo, tmp_path):
    """The recorded frames in the formats other tools read: python-can's own readers get every
    frame back, and cantools decodes the candump lines against our DBC."""
    _, r, _ = demo
    exe = os.path.join(BIN, "firmware-py")
    log = r["firmware"]["log"]
    from drivers.mcap_read import read_mcap
    rec = read_mcap(log)
    n = len(rec.topic("/can/rx")) + len(rec.topic("/can/tx"))
    for fmt, name in (("candump", "run.log"), ("blf", "run.blf")):
        out = subprocess.run([exe, "export", log, "--format", fmt, "--out", str(tmp_path / name)],
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
    assert sum(1 for _ in can.LogReader(str(tmp_path / "run.log"))) == n
    assert sum(1 for _ in can.BLFReader(str(tmp_path / "run.blf"))) == n
    lines = (tmp_path / "run.log").read_text().splitlines()
    dec = subprocess.run([sys.executable, "-m", "cantools", "decode", "--single-line", str(DBC)],
                         input="\n".join(lines) + "\n", capture_output=True, text=True, timeout=300)
    out_lines = dec.stdout.splitlines()
    # every line decoded: one output line per input line, each naming a message of our DBC
    assert dec.returncode == 0 and len(out_lines) == len(lines) == n
    assert all(re.search(r" :: [A-Z_0-9]+\(", ln) for ln in out_lines), [ln for ln in out_lines if " :: " not in ln][:3]
    # python-can's own player takes the BLF and puts every frame onto udp_multicast, where our bus hears it
    listener = UdpMulticastBus("239.74.163.2", PORT + 5, 8 << 20)
    got = 0
    try:
        p = popen_child([sys.executable, "-m", "can.player", "-i", "udp_multicast", "-c", "239.74.163.2",
                              "--bus-kwargs", f"port={PORT + 5}", "-g", "0.0001", str(tmp_path / "run.blf")],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline:
            f = listener.recv()
            if f is not None:
                got += 1
            elif p.poll() is not None:
                time.sleep(0.2)
                while listener.recv() is not None:
                    got += 1
                break
            else:
                time.sleep(0.001)
        err = p.communicate(timeout=30)[1]
    finally:
        listener.close()
    assert p.returncode == 0, err
    assert got == n, (got, n)


def test_playback_puts_the_recorded_frames_back_on_the_bus_with_their_timing(demo):
    """sim-hil play: the controller's recorded commands onto udp_multicast at 4x speed; a listener
    gets them all, in order, and the playback takes a quarter of the recording's span."""
    _, r, _ = demo
    from drivers.mcap_read import read_mcap
    all_tx = read_mcap(r["firmware"]["log"]).topic("/can/tx")
    tx = all_tx[:400]
    listener = UdpMulticastBus("239.74.163.2", PORT + 3, 4 << 20)
    try:
        t0 = time.monotonic()
        p = subprocess.run([os.path.join(BIN, "sim-hil"), "play", r["firmware"]["log"], "--config", str(CONFIG),
                            "--set", f"bus.port={PORT + 3}", "--rate", "4"], capture_output=True, text=True, timeout=120)
        dt = time.monotonic() - t0
        assert p.returncode == 0, p.stderr
        got = []
        while True:
            f = listener.recv()
            if f is None:
                break
            got.append((f.frame_id, f.data))
    finally:
        listener.close()
    assert int(p.stdout.split()[0]) == len(all_tx)
    assert got[:400] == [(rr["id"], bytes.fromhex(rr["data"])) for _, rr in tx]
    span_s = (all_tx[-1][0] - all_tx[0][0]) / 1e9
    assert span_s / 4 * 0.9 < dt < span_s / 4 + 5.0, (dt, span_s)


def test_report_writes_the_plots_and_a_summary_with_the_runs_figures(demo, tmp_path):
    _, r, _ = demo
    out = subprocess.run([os.path.join(BIN, "firmware-py"), "report", r["firmware"]["log"], "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr
    for name in ("joints_reference_vs_actual.png", "tip_path.png", "vertical_error.png", "eppr_currents.png",
                 "pressures.png", "wake_latency_histogram.png", "state_timeline.png"):
        png = tmp_path / name
        assert png.stat().st_size > 5000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    md = (tmp_path / "report.md").read_text()
    m = r["metrics"]["tip_error_truth"]
    assert f"max {m['max_abs_m'] * 100:.2f} cm" in md and "final state: DONE" in md
    # how the samples reached the loop, from the alive counters: every cycle is accounted for
    line = next(ln for ln in md.splitlines() if ln.startswith("- sensor samples (ANG_BOOM"))
    shares = [float(x) for x in re.findall(r"([0-9.]+) %", line)]
    assert len(shares) == 3 and sum(shares) == pytest.approx(100.0, abs=0.2), line


def test_report_refuses_a_file_that_is_no_log_and_an_out_it_cannot_make_and_leaves_nothing(demo, tmp_path):
    _, r, _ = demo
    exe = os.path.join(BIN, "firmware-py")
    (tmp_path / "notes.txt").write_text("not an MCAP file\n")
    (tmp_path / "plain").write_text("")
    cases = [([str(tmp_path / "missing.mcap")], "no such file"),
             ([str(CONFIG)], "is this a controller log"),
             ([r["firmware"]["log"], "--out", str(tmp_path / "plain" / "rep")], "'--out'")]
    for args, said in cases:
        out = subprocess.run([exe, "report", *args], capture_output=True, text=True, timeout=120)
        assert out.returncode == 2 and said in out.stderr and "Traceback" not in out.stderr, (args, out.stderr[-500:])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt", "plain"]
    assert not CONFIG.with_name("excavator_report").exists()      # no report folder beside the non-log
