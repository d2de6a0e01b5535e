"""tests/machine_stall.py, the judge that lets a HIL test run once more after a stall of this VM,
on real runs of the two processes: it must say yes to a FAULT a real stall caused (a process
stopped with SIGSTOP mid-line, as the VM stops one) and no to the same FAULTs from a real fault
with no stall (a resolver that stops sending, a valve driver that stops hearing)."""
import json
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from drivers.children import popen_child
from tests.conftest import CONFIG, wait_until_started
from tests.machine_stall import (fault_was_a_machine_stall, longest_stall_before_fault, run_again_after_a_stall,
                                 stall_and_limit)

pytestmark = pytest.mark.system
BIN = os.path.dirname(sys.executable)
BUS_PORT, CONTROL_PORT = 43151, 43152
LINE_UNDER_WAY_S = 2.0


def _inject(spec: dict) -> None:
    c = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    c.settimeout(2.0)
    try:
        c.sendto(json.dumps(spec).encode(), ("127.0.0.1", CONTROL_PORT))
        assert json.loads(c.recv(4096)).get("ok")
    finally:
        c.close()


def _stop(proc, seconds: float) -> None:
    proc.send_signal(signal.SIGSTOP)
    time.sleep(seconds)
    proc.send_signal(signal.SIGCONT)


def _run(tmp_path, act) -> tuple[dict, dict]:
    """Both processes; act(sim, fw) once the line is under way; both summaries."""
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
        act(sim, fw)
        out, _ = fw.communicate(timeout=40)
    finally:
        if fw is not None and fw.poll() is None:
            fw.kill()
        sim.send_signal(signal.SIGTERM)
        sim_out, _ = sim.communicate(timeout=30)
    return json.loads(out.strip().splitlines()[-1]), json.loads(sim_out.strip().splitlines()[-1])


CASES = [
    # (id, what happens mid-line, words of the FAULT, a stall?)
    ("simulator stopped 0.3 s", lambda sim, fw: _stop(sim, 0.3), "missing for", True),
    ("controller stopped 0.25 s", lambda sim, fw: _stop(fw, 0.25), "reports a command timeout", True),
    ("resolver dropped", lambda sim, fw: _inject({"kind": "drop", "message": "ANG_BOOM"}), "missing for", False),
    ("driver deaf", lambda sim, fw: _inject({"kind": "deaf_driver"}), "reports a command timeout", False),
]


@pytest.mark.parametrize("act, words, stall", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_a_stall_is_told_from_a_fault(tmp_path, act, words, stall):
    fw, sim = _run(tmp_path, act)
    assert fw["final_state"] == "FAULT" and words in fw["reason"], fw["reason"]
    # the stopped process's first wake after SIGCONT lost the whole stop; without one, the
    # 0.2 s before the FAULT hold only the few ms this VM's scheduling loses
    lost_s = longest_stall_before_fault(fw["log"], sim["log"], window_s=0.2 if not stall else 1.0)
    assert lost_s >= 0.2 if stall else lost_s < 0.03, lost_s
    assert fault_was_a_machine_stall(fw["reason"], fw["log"], sim["log"]) is stall
    # the spans and the least losses, from the controller's 10 ms period and the FAULT's counts
    span, least, side = stall_and_limit("ANG_BOOM missing for 4 cycles (limit 3)", fw["log"])
    assert (span, least, side) == (pytest.approx(0.05), pytest.approx(0.03), "simulator")
    span, least, side = stall_and_limit("5 loop overruns in a row", fw["log"])
    assert (span, least, side) == (pytest.approx(0.06), pytest.approx(0.01), "controller")
    # a FAULT a stall cannot cause is never one, whatever the logs show
    assert not fault_was_a_machine_stall("frame with our own id from another sender", fw["log"], sim["log"])
    # what the HIL tests call: one more run after a stall, none after a fault (nor after DONE)
    calls = []
    run_again_after_a_stall(lambda: calls.append(1) or (fw, sim))
    assert len(calls) == (2 if stall else 1)
    calls.clear()
    run_again_after_a_stall(lambda: calls.append(1) or ({**fw, "final_state": "DONE"}, sim))
    assert len(calls) == 1
