"""tests/machine_stall.py, the judge that lets a HIL test run once more after a stall of this VM,
on real runs of the two processes: it must say yes to a FAULT a real stall caused (a process
stopped with SIGSTOP mid-line, as the VM stops one) and no to the same FAULTs from a real fault
with no stall (a resolver that stops sending, a valve driver that stops hearing)."""
import signal
import time

import pytest

from tests.faults.test_fault_rows_hil import hil_fault_run
from tests.machine_stall import (fault_was_a_machine_stall, longest_stall_before_fault, run_again_after_a_stall,
                                 stall_and_limit)

pytestmark = pytest.mark.system


def _stop(seconds: float, which: str):
    def act(sim, fw):
        proc = sim if which == "simulator" else fw
        proc.send_signal(signal.SIGSTOP)
        time.sleep(seconds)
        proc.send_signal(signal.SIGCONT)
        return {"ok": True}
    return act


CASES = [
    # (id, a fault through the simulator's control socket or what is done to a process mid-line,
    #  words of the FAULT, a stall?)
    ("simulator stopped 0.3 s", None, _stop(0.3, "simulator"), "missing for", True),
    ("controller stopped 0.25 s", None, _stop(0.25, "controller"), "reports a command timeout", True),
    ("resolver dropped", {"kind": "drop", "message": "ANG_BOOM"}, None, "missing for", False),
    ("driver deaf", {"kind": "deaf_driver"}, None, "reports a command timeout", False),
]


@pytest.mark.parametrize("spec, act, words, stall", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_a_stall_is_told_from_a_fault(tmp_path, spec, act, words, stall):
    fw, sim = hil_fault_run(tmp_path, spec, inject=act)[:2]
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
