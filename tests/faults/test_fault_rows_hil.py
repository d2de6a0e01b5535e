"""The bus fault rows of ../shared/reference/reliability.md over the real processes: `sim-hil
excavator` and `firmware-py run` on udp_multicast, each fault injected mid-line through the
simulator's runtime control socket, and the reaction and its deadline read back from the two
MCAP files (the injection from the simulator's /sim/faults, the reaction from the controller's
/ctrl/command).  Both processes stamp with CLOCK_MONOTONIC, so the two logs share a time base.

The deadlines are the lockstep ones (tests/faults/test_fault_rows.py) plus one period, since
the controller's timer is not in phase with the simulator's sensor frames here, plus 5 ms for
scheduling on this shared VM."""
import json
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from drivers.mcap_read import read_mcap
from firmware_py.excavator import FAULT
from tests.conftest import CONFIG, wait_until_started
from tests.faults.test_fault_rows import ROWS, T
from tests.machine_stall import run_again_after_a_stall
from drivers.children import popen_child

pytestmark = pytest.mark.system
BIN = os.path.dirname(sys.executable)
BUS_PORT, CONTROL_PORT = 43141, 43142
LINE_UNDER_WAY_S = 3.0            # after the controller's "started": READY hold, then ~2.5 s of the line


def _request(spec: bytes) -> dict:
    c = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    c.settimeout(2.0)
    try:
        c.sendto(spec, ("127.0.0.1", CONTROL_PORT))
        return json.loads(c.recv(4096))
    finally:
        c.close()


def hil_fault_run(tmp_path, spec: dict | None, extra_requests=(), inject=None):
    """Both processes, one fault mid-line (spec through the control socket, or inject(sim, fw)
    called with the two processes, returning a reply like the socket's);
    returns (controller summary, simulator summary, controller log, simulator log, the replies to
    extra_requests followed by the controller's stderr)."""
    sets = ["--set", f"logging.directory={tmp_path}", "--set", f"bus.port={BUS_PORT}"]
    sim = popen_child([os.path.join(BIN, "sim-hil"), "excavator", "--config", str(CONFIG), *sets,
                            "--set", f"simulation.fault_control_port={CONTROL_PORT}"],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    fw = None
    try:
        assert sim.stdout.readline().strip() == "READY"
        fw = popen_child([os.path.join(BIN, "firmware-py"), "run", "--config", str(CONFIG), *sets],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_until_started(fw)
        time.sleep(LINE_UNDER_WAY_S)
        reply = _request(json.dumps(spec).encode()) if spec is not None else inject(sim, fw)
        extra = [_request(r) for r in extra_requests]
        out, fw_err = fw.communicate(timeout=40)
    finally:
        if fw is not None and fw.poll() is None:
            fw.kill()
        sim.send_signal(signal.SIGTERM)
        sim_out, _ = sim.communicate(timeout=30)
    assert reply.get("ok"), reply
    fw_sum, sim_sum = json.loads(out.strip().splitlines()[-1]), json.loads(sim_out.strip().splitlines()[-1])
    return fw_sum, sim_sum, read_mcap(fw_sum["log"]), read_mcap(sim_sum["log"]), extra + [fw_err]


@pytest.mark.parametrize("row, kind, message, bit, deadline", ROWS, ids=[r[0] for r in ROWS])
def test_fault_row_over_the_bus_reaches_safe_within_its_deadline(tmp_path, row, kind, message, bit, deadline):
    spec = {"kind": kind} if message is None else {"kind": kind, "message": message}
    fw_sum, sim_sum, fw_log, sim_log, _ = hil_fault_run(tmp_path, spec)
    assert fw_sum["final_state"] == "FAULT" and fw_sum["fault_bits"] & bit, (fw_sum["reason"], fw_sum["fault_bits"])
    assert sim_sum["faults_applied"][kind] > 0
    assert fw_log.complete and sim_log.complete
    t_inj = next(t for t, r in sim_log.topic("/sim/faults") if r["kind"] == kind)
    cmds = fw_log.topic("/ctrl/command")
    t_safe = next((t for t, r in cmds if t >= t_inj and r["state"] == FAULT and all(x == 0.0 for x in r["currents_ma"])),
                  None)
    assert t_safe is not None, "no safe command after the injection"
    limit_s = deadline + T + 0.005
    print(f"{row}: safe {(t_safe - t_inj) / 1e6:.1f} ms after the injection (limit {limit_s * 1e3:.0f} ms)")
    assert (t_safe - t_inj) / 1e9 <= limit_s, f"{row}: safe {(t_safe - t_inj) / 1e9 * 1e3:.1f} ms after the fault"
    # it was really running before (valves open), and nothing commanded afterwards energises a coil
    before = [r for t, r in cmds if t < t_inj]
    assert len(before) > 250 and any(any(x > 0 for x in r["currents_ma"]) for r in before)
    # nothing logged before the fault is lost: one command record per cycle, no gap
    cycles = [r["cycle"] for r in before]
    assert cycles == list(range(cycles[0], cycles[0] + len(cycles)))
    assert all(all(x == 0.0 for x in r["currents_ma"]) for t, r in cmds if t >= t_safe)
    # the fault is in the controller's own log with the bit that names it
    states = [r for _, r in fw_log.topic("/ctrl/state") if r["state"] == FAULT]
    assert states and states[0]["fault_bits"] & bit


def test_unknown_ids_over_the_bus_are_counted_and_the_run_goes_on(tmp_path):
    """Row 6's other half, and the control channel's answer to a request it cannot read."""
    fw_sum, sim_sum, fw_log, _, (bad, _) = run_again_after_a_stall(
        lambda: hil_fault_run(tmp_path, {"kind": "unknown_id", "duration_s": 1.0}, extra_requests=[b"{not json"]))
    assert "error" in bad
    assert fw_sum["final_state"] == "DONE" and fw_sum["fault_bits"] == 0
    n = sim_sum["faults_applied"]["unknown_id"]
    assert n > 0 and fw_sum["frames"]["rejects"]["unknown_id"] == n
    rejected = [r for _, r in fw_log.topic("/can/rx") if r["result"] == "unknown_id"]
    assert len(rejected) == n


@pytest.mark.skipif(os.geteuid() != 0, reason="forging a source address takes a raw socket (root)")
def test_frames_from_another_machine_are_dropped_alarmed_and_the_run_goes_on(tmp_path):
    """Row 6 for a bus that is a network: 12 well-formed frames with the controller's own valve
    command id (taken as frames, they would FAULT the controller within 2T), multicast to the rig's group from a foreign source address (a raw socket, TTL
    0: as a LAN neighbour's replay would arrive, and it never leaves this host).  Neither process
    takes any of them as a frame, both count all 12, and each says so in its journal and its log
    at the 1st and the 10th; the line finishes DONE."""
    from can.interfaces.udp_multicast.utils import pack_message
    import can
    import yaml
    from tests.unit.test_bus import _raw_udp
    group = yaml.safe_load(open(CONFIG))["bus"]["channel"]
    valve_cmd_1 = 0x0CFF3080
    frame = pack_message(can.Message(arbitration_id=valve_cmd_1, data=bytes(8), is_extended_id=True))

    def inject(*_):
        with socket.socket(socket.AF_INET, socket.SOCK_RAW, socket.IPPROTO_RAW) as raw:
            raw.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            for _ in range(12):
                raw.sendto(_raw_udp("192.0.2.77", group, 40000, BUS_PORT, frame), (group, 0))
                time.sleep(0.01)
        return {"ok": True}

    fw_sum, sim_sum, fw_log, sim_log, (fw_err,) = run_again_after_a_stall(lambda: hil_fault_run(tmp_path, None, inject=inject))
    assert fw_sum["final_state"] == "DONE" and fw_sum["fault_bits"] == 0, fw_sum["reason"]
    for summary, log in ((fw_sum, fw_log), (sim_sum, sim_log)):
        bus = summary["frames"]["bus"]
        assert bus["rx_foreign_dropped"] == 12 and bus["last_foreign_source"] == "192.0.2.77:40000", bus
        alarms = [r for _, r in log.topic("/bus/alarm")]
        assert [a["rx_foreign_dropped"] for a in alarms] == [1, 10], alarms
        assert all(a["last_source"] == "192.0.2.77:40000" for a in alarms)
    # none reached the frame layer: the controller received no frame with its own id, and the
    # simulator exactly the valve commands the controller sent
    assert not [r for _, r in fw_log.topic("/can/rx") if r["id"] == valve_cmd_1]
    sent = sum(1 for _, r in fw_log.topic("/can/tx") if r["id"] == valve_cmd_1 and r["ok"])
    received = sum(1 for _, r in sim_log.topic("/can/rx") if r["id"] == valve_cmd_1)
    assert sent > 250 and received == sent, (sent, received)
    alarm_lines = [ln for ln in fw_err.splitlines() if "ALARM" in ln]
    assert len(alarm_lines) == 2 and alarm_lines[0].startswith("<4>") and "192.0.2.77:40000" in alarm_lines[0], alarm_lines
