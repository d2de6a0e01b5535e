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


def hil_fault_run(tmp_path, spec: dict, extra_requests=()):
    """Both processes, one fault mid-line; returns (controller summary, simulator summary,
    controller log, simulator log, replies to extra_requests)."""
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
        reply = _request(json.dumps(spec).encode())
        extra = [_request(r) for r in extra_requests]
        out, _ = fw.communicate(timeout=40)
    finally:
        if fw is not None and fw.poll() is None:
            fw.kill()
        sim.send_signal(signal.SIGTERM)
        sim_out, _ = sim.communicate(timeout=30)
    assert reply.get("ok"), reply
    fw_sum, sim_sum = json.loads(out.strip().splitlines()[-1]), json.loads(sim_out.strip().splitlines()[-1])
    return fw_sum, sim_sum, read_mcap(fw_sum["log"]), read_mcap(sim_sum["log"]), extra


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
    fw_sum, sim_sum, fw_log, _, (bad,) = hil_fault_run(tmp_path, {"kind": "unknown_id", "duration_s": 1.0},
                                                       extra_requests=[b"{not json"])
    assert "error" in bad
    assert fw_sum["final_state"] == "DONE" and fw_sum["fault_bits"] == 0
    n = sim_sum["faults_applied"]["unknown_id"]
    assert n > 0 and fw_sum["frames"]["rejects"]["unknown_id"] == n
    rejected = [r for _, r in fw_log.topic("/can/rx") if r["result"] == "unknown_id"]
    assert len(rejected) == n
