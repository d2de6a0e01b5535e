"""The rig on real SocketCAN: simulator and controller as two processes on vcan0 through
python-can's socketcan interface, can-utils alongside (candump records, cansend injects).

Behaviour, not timing: in the emulated guest the rig runs in slow motion (realtime.time_scale),
so nothing here asserts a latency.
"""
import json
import os
import re
import signal
import subprocess
import sys
import time
from collections import defaultdict

import cantools
import pytest

from drivers import excavator_config
from drivers.can import codec as cc
from drivers.can.bus import open_bus
from drivers.can.records import ValveCmd1
from firmware_py.analysis import hil_summary
from tests.conftest import DBC
from tests.crc_reference import crc8_sae_j1850, crc16_ccitt_false, frame_crc_ok
from tests.injections import bad_frames, expected_counts
from drivers.children import popen_child

BIN = os.path.dirname(sys.executable)
IFACE = "vcan0"
# candump -L: "(sec.usec) iface ID#DATA", CAN FD frames "ID##<flags nibble>DATA"
CANDUMP_LINE = re.compile(r"^\((\d+\.\d+)\) (\S+) ([0-9A-F]{3}|[0-9A-F]{8})#(#[0-9A-F])?([0-9A-F]*)$")


def test_independent_crcs_match_the_catalogue():
    assert crc8_sae_j1850(b"123456789") == 0x4B and crc16_ccitt_false(b"123456789") == 0x29B1


class Rig:
    """sim-hil and firmware-py on vcan0, candump -L recording alongside."""

    def __init__(self, config, out, name, extra=()):
        self.cfg = excavator_config.load(config)
        self.scale = self.cfg["realtime"]["time_scale"]
        self.dir = out / name
        self.dir.mkdir(parents=True, exist_ok=True)
        sets = ["--set", f"logging.directory={self.dir}"]
        for kv in extra:
            sets += ["--set", kv]
        self.dump_path = self.dir / "candump.log"
        self.dump = popen_child(["candump", "-L", f"{IFACE},0:0,#FFFFFFFF"], stdout=open(self.dump_path, "w"),
                                     stderr=subprocess.DEVNULL)
        time.sleep(0.5)
        self.sim = popen_child([os.path.join(BIN, "sim-hil"), "excavator", "--config", str(config), *sets],
                                    stdout=subprocess.PIPE, stderr=open(self.dir / "sim.stderr", "w"), text=True)
        ready = self.sim.stdout.readline().strip()
        assert ready == "READY", f"sim-hil did not start; its stderr:\n{(self.dir / 'sim.stderr').read_text()[-3000:]}"
        self.fw = popen_child([os.path.join(BIN, "firmware-py"), "run", "--config", str(config), *sets],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.events = []

    def wait_for(self, text, timeout_s):
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s * self.scale:
            line = self.fw.stderr.readline()
            if not line:
                break
            self.events.append(line.strip())
            if text in line:
                return
        raise AssertionError(f"never saw {text!r}: {self.events}")

    def finish(self, run_timeout_s=60.0):
        try:
            self.fw.wait(timeout=run_timeout_s * self.scale)
        except subprocess.TimeoutExpired:
            self.fw.send_signal(signal.SIGTERM)
        fw_out, fw_err = self.fw.communicate(timeout=60 * self.scale)
        self.events += fw_err.splitlines()
        self.sim.send_signal(signal.SIGTERM)
        sim_out = self.sim.communicate(timeout=60 * self.scale)[0]
        time.sleep(0.5)
        self.dump.send_signal(signal.SIGINT)
        self.dump.wait(timeout=10)
        last = lambda s: json.loads([x for x in s.splitlines() if x.startswith("{")][-1])
        return last(fw_out), self.fw.returncode, last(sim_out), self.sim.returncode


def cansend(frame: str) -> None:
    subprocess.run(["cansend", IFACE, frame], check=True, timeout=20)


@pytest.fixture(scope="module")
def clean_run(vcan_config, vcan_out):
    rig = Rig(vcan_config, vcan_out, "clean")
    fw, fw_rc, sim, sim_rc = rig.finish()
    return rig, fw, fw_rc, sim, sim_rc


def test_controller_reaches_run_and_closes_the_loop_on_vcan0(clean_run):
    rig, fw, fw_rc, sim, sim_rc = clean_run
    assert fw_rc == 0 and sim_rc == 0, rig.events
    names = [t[1] for t in fw["transitions"]]
    assert names[-2:] == ["RUN", "DONE"], names
    assert fw["frames"]["rx_rejected"] == 0 and sim["frames"]["rx_rejected"] == 0
    # the CAN_RAW sockets' kernel drop counts were read (-1: unknown) and nothing was lost
    assert fw["frames"]["bus"]["rx_queue_dropped"] == 0 and sim["frames"]["bus"]["rx_queue_dropped"] == 0
    # closing the loop means the tip followed the 4 m line, measured on the simulator's ground
    # truth: an open loop or a dead link leaves it metres off, a working one within centimetres
    m = hil_summary(fw["log"], sim["log"])
    assert m["tip_error_truth"]["max_abs_m"] < 0.10, m
    assert m["driver_timeouts_unexplained"] == 0, m       # analysis.attribute_timeouts


def check_candump(rig, fw, sim, fd: bool) -> dict:
    """Every line candump wrote: decoded by cantools' own command line against our DBC, its CRC
    and alive counter checked independently.  Returns frames seen per message name."""
    lines = rig.dump_path.read_text().splitlines()
    # candump saw every frame both processes sent, and nothing else
    assert len(lines) == fw["frames"]["bus"]["tx"] + sim["frames"]["bus"]["tx"]
    out = subprocess.run([os.path.join(BIN, "cantools"), "decode", "--single-line", str(DBC)],
                         input="\n".join(lines) + "\n", capture_output=True, text=True, timeout=600 * rig.scale,
                         check=True).stdout.splitlines()
    assert len(out) == len(lines)
    db = cantools.database.load_file(str(DBC))
    names = {m.name for m in db.messages}
    decoded = [re.search(r" :: ([A-Z][A-Z0-9_]*)\(", x) for x in out]   # "... :: ANG_BOOM(angle_deg: ..."
    undecoded = [x for x, m in zip(out, decoded) if m is None or m.group(1) not in names]
    assert not undecoded, undecoded[:5]
    last, gaps, seen = {}, defaultdict(int), defaultdict(int)
    for line in lines:
        _, iface, fid_hex, fd_flags, data_hex = CANDUMP_LINE.match(line).groups()
        fid, data = int(fid_hex, 16), bytes.fromhex(data_hex)
        msg = db.get_message_by_frame_id(fid)
        assert iface == IFACE and len(fid_hex) == 8 and len(data) == msg.length
        assert (fd_flags is not None) == msg.is_fd, line       # 64-byte frames went out as CAN FD
        assert frame_crc_ok(fid, data), line
        counter = db.decode_message(fid, data)["counter"]
        assert 0 <= counter <= 14
        if fid in last:
            gaps[fid] += (counter - last[fid]) % 15 != 1
        last[fid] = counter
        seen[msg.name] += 1
    assert not any(gaps.values()), dict(gaps)
    return seen


def test_every_candump_line_decodes_with_our_dbc_and_valid_counters_and_crcs(clean_run):
    rig, fw, _, sim, _ = clean_run
    seen = check_candump(rig, fw, sim, fd=False)
    assert sum(seen.values()) > 9000
    assert set(seen) == {m.name for m in cantools.database.load_file(str(DBC)).messages if not m.is_fd}


def test_can_fd_message_set_closes_the_loop_on_vcan0(vcan_config, vcan_out):
    """bus.fd: one 64-byte SENSORS_FD and one VALVE_CMD_FD frame per cycle over SocketCAN with
    CAN FD enabled (vcan0 at CANFD_MTU), same closed loop."""
    rig = Rig(vcan_config, vcan_out, "fd", extra=("bus.fd=true",))
    fw, fw_rc, sim, sim_rc = rig.finish()
    assert fw_rc == 0 and sim_rc == 0 and fw["final_state"] == "DONE", rig.events
    assert fw["frames"]["rx_rejected"] == 0 and sim["frames"]["rx_rejected"] == 0
    m = hil_summary(fw["log"], sim["log"])
    assert m["tip_error_truth"]["max_abs_m"] < 0.10, m
    seen = check_candump(rig, fw, sim, fd=True)
    assert set(seen) == {"SENSORS_FD", "VALVE_CMD_FD", "VALVE_FB_1", "VALVE_FB_2", "CTRL_HB", "SIM_HB"}
    assert seen["SENSORS_FD"] > 900 and seen["VALVE_CMD_FD"] > 900


def test_frames_from_cansend_are_rejected_and_counted_exactly_as_on_udp_multicast(vcan_config, vcan_out):
    injections = bad_frames(cc.Codec(DBC))
    rig = Rig(vcan_config, vcan_out, "injected")
    try:
        rig.wait_for("state RUN", 60)
        for inj in injections:
            for _ in range(inj.repeat):
                cansend(inj.cansend())
    finally:
        fw, fw_rc, sim, sim_rc = rig.finish()
    assert fw["final_state"] == "DONE" and fw_rc == 0 and sim_rc == 0, rig.events
    for side, summary in (("controller", fw), ("simulator", sim)):
        rej = {k: v for k, v in summary["frames"]["rejects"].items() if v}
        assert rej == dict(expected_counts(injections, side)), (side, rej)
    # the kernel delivered the error frame as one: its class is in the controller's log
    from drivers.mcap_read import read_mcap
    results = [f["result"] for _, f in read_mcap(fw["log"]).topic("/can/rx")]
    assert results.count("error_frame") == 1


def test_our_own_command_id_from_a_foreign_sender_faults_the_controller(vcan_config, vcan_out):
    codec = cc.Codec(DBC)
    fid, data, _ = codec.encode("VALVE_CMD_1", ValveCmd1(600.0, 0.0, 0.0, 0xA), 9)
    rig = Rig(vcan_config, vcan_out, "masquerade")
    try:
        rig.wait_for("state RUN", 60)
        cansend(f"{fid:08X}#{data.hex().upper()}")
        rig.wait_for("state FAULT", 30)
    finally:
        fw, fw_rc, sim, sim_rc = rig.finish()
    assert fw["final_state"] == "FAULT" and fw["fault_bits"] & 2 and fw_rc == 3
    assert fw["frames"]["rejects"]["masquerade"] == 1
    assert sim_rc == 0


def _set_wall_clock(epoch_s: float) -> None:
    subprocess.run(["date", "-s", f"@{epoch_s:.3f}"], check=True, capture_output=True, timeout=20)


def test_a_wall_clock_jump_changes_nothing(vcan_config, vcan_out):
    """reliability.md row 22, `date -s` in mid-run, a day ahead and then a day behind (the guest's
    own clock: the host's is never touched).  Timers, deadlines, freshness and log stamps run on
    CLOCK_MONOTONIC (tests/unit/test_architecture.py lists every read of the wall clock), so the
    run ends as a clean one does.  A loop paced on the wall clock would have faulted on a day of
    missed periods or hung for a day; log stamps on it would span two days."""
    from mcap.reader import make_reader
    wall0, mono0 = time.time(), time.monotonic()

    def true_wall():
        return wall0 + time.monotonic() - mono0
    rig = Rig(vcan_config, vcan_out, "clock_jump")
    try:
        rig.wait_for("state RUN", 60)
        time.sleep(1.0 * rig.scale)
        _set_wall_clock(true_wall() + 86400.0)
        time.sleep(1.0 * rig.scale)
        _set_wall_clock(true_wall() - 86400.0)
        time.sleep(1.0 * rig.scale)
    finally:
        _set_wall_clock(true_wall())
        fw, fw_rc, sim, sim_rc = rig.finish()
    assert abs(time.time() - true_wall()) < 5.0            # the guest's clock is back
    assert fw["final_state"] == "DONE" and fw["fault_bits"] == 0 and fw_rc == 0 and sim_rc == 0, rig.events
    assert [t[1] for t in fw["transitions"]][-2:] == ["RUN", "DONE"]
    assert fw["frames"]["rx_rejected"] == 0 and sim["frames"]["rx_rejected"] == 0
    m = hil_summary(fw["log"], sim["log"])
    assert m["tip_error_truth"]["max_abs_m"] < 0.10, m
    assert m["driver_timeouts_unexplained"] == 0, m
    # the whole run, read back by the mcap library: every stamp within the run's own few minutes
    span_s = time.monotonic() - mono0
    for path in (fw["log"], sim["log"]):
        with open(path, "rb") as f:
            st = make_reader(f).get_summary().statistics
        assert 0 < (st.message_end_time - st.message_start_time) / 1e9 < span_s, (path, st)
    with open(fw["log"], "rb") as f:
        timing = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/ctrl/timing"])]
    assert timing and max(r["expirations"] for r in timing) < 100     # not a day of periods at once


def test_kernel_filters_keep_foreign_ids_out_of_user_space_but_not_error_frames(base_cfg):
    codec = cc.Codec(DBC)
    press1, cmd1 = codec.frame_id("PRESS_1"), codec.frame_id("VALVE_CMD_1")
    cfg = dict(base_cfg["bus"], interface="socketcan", channel=IFACE, kernel_filters=True)
    filtered = open_bus(cfg, {press1, cmd1})
    unfiltered = open_bus(dict(cfg, kernel_filters=False), {press1, cmd1})
    assert filtered.kernel_filtered and not unfiltered.kernel_filtered
    try:
        for frame in ("0CFF9999#0000000000000000", "123#11", f"{press1:08X}#0102030405060708",
                      f"{cmd1:08X}#0000000000000000", "20000004#0000080000000000"):
            cansend(frame)
        time.sleep(1.0)

        def drain(bus):
            got = []
            while (f := bus.recv()) is not None:
                got.append((f.frame_id, f.is_error, f.is_extended))
            return got
        assert [(fid, err) for fid, err, _ in drain(filtered)] == [(press1, False), (cmd1, False), (0x004, True)]
        assert len(drain(unfiltered)) == 5
    finally:
        filtered.close()
        unfiltered.close()


def test_frames_the_kernel_dropped_from_a_full_can_raw_queue_are_counted_exactly(base_cfg):
    """A CAN_RAW socket nobody reads (a stalled node) while a peer sends more than its queue
    holds: rx_queue_dropped, from the socket's sk_drops, is exactly what never arrived."""
    codec = cc.Codec(DBC)
    press1 = codec.frame_id("PRESS_1")
    # a small queue (the kernel doubles it), so 3000 frames overflow it
    cfg = dict(base_cfg["bus"], interface="socketcan", channel=IFACE, kernel_filters=False, receive_buffer_bytes=65536)
    stalled, sender = open_bus(cfg), open_bus(cfg)
    try:
        sent = 0
        for i in range(3000):
            sent += sender.send(press1, bytes([i & 0xFF] * 8))
            if i % 50 == 49:
                time.sleep(0.005)          # vcan's tx queue, not the receiver's, would drop otherwise
        time.sleep(1.0)
        got = 0
        while stalled.recv() is not None:
            got += 1
        stalled.update_queue_drops()
        sender.update_queue_drops()
        assert sent > 2000 and 0 < got < sent, (sent, got)
        assert stalled.stats.rx_queue_dropped == sent - got, (sent, got, stalled.stats.as_dict())
        assert sender.stats.rx_queue_dropped == 0            # its own frames never reach it
    finally:
        stalled.close()
        sender.close()
