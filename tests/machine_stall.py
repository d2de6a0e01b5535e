"""Was a HIL run's FAULT this VM stalling a process, or a fault of ours?

This machine now and then stops a whole process, or both, for 50-110 ms
(../shared/reference/realtime.md; ci67 on 2026-12-17: the simulator woke to 53 expirations of
its 2 ms tick and the controller to 9 of its 10 ms cycle, at the same moment).  The controller is
right to fault on what such a stall does (sensors missing for more than 3 cycles, overruns in a
row, the valve driver's command timeout), so a test about something else may run once more, but
only when the stalled process's own log shows the stall just before the FAULT.  Anything else
fails.
"""
import re

from drivers.mcap_read import read_mcap
from firmware_py.analysis import hil_summary


def longest_stall_before_fault(fw_log: str, sim_log: str, window_s: float,
                               sides=("controller", "simulator")) -> float | None:
    """The most time one of `sides` lost in one wake (the periods it slept through, expirations
    beyond the first, plus how far its wake latency and compute ran past one period), among the
    wakes whose lost time overlaps the window_s before the controller's FAULT, in seconds; None
    when the run has no FAULT.  A wake is logged when the process runs again, which after a
    stall of both can be just after the controller, back first, faulted."""
    fw, sim = read_mcap(fw_log), read_mcap(sim_log)
    faults = [t for t, s in fw.topic("/ctrl/state") if s["name"] == "FAULT"]
    if not faults:
        return None
    t_fault = faults[0]
    t_from = t_fault - int(window_s * 1e9)
    cfg = fw.metadata["config"]["resolved"]
    periods = {"controller": (fw, "/ctrl/timing", cfg["controller"]["period_s"]),
               "simulator": (sim, "/sim/timing", 1.0 / cfg["simulation"]["ecu_rate_hz"])}

    def lost_s(r: dict, period_s: float) -> float:
        late_s = (r["wake_latency_us"] + r["compute_us"]) * 1e-6 - period_s
        return max(0, r["expirations"] - 1) * period_s + max(0.0, late_s)
    longest = 0.0
    for log, topic, period_s in (periods[side] for side in sides):
        for t, r in log.topic(topic):
            lost = lost_s(r, period_s)
            if t >= t_from and t - lost * 1e9 <= t_fault:
                longest = max(longest, lost)
    return longest


def stall_and_limit(reason: str, fw_log: str) -> tuple[float, float, str] | None:
    """For a FAULT that counts cycles: (the span before it the stall must overlap, the least time
    the process must have lost in one wake, which process), in seconds; None for the others.
    - a sensor's or the driver's status frames missing for n cycles (limit m): the simulator,
      which sends them, lost at least m periods in one wake within the n + 1 periods before;
    - n loop overruns in a row: the controller lost at least one whole period in one wake (it
      computes in about 0.2 ms of its 10) within the n + 1 periods before."""
    period_s = read_mcap(fw_log).metadata["config"]["resolved"]["controller"]["period_s"]
    missing = re.search(r"missing for (\d+) cycles \(limit (\d+)\)", reason)
    if missing:
        return (int(missing[1]) + 1) * period_s, int(missing[2]) * period_s, "simulator"
    overruns = re.search(r"(\d+) loop overruns in a row", reason)
    if overruns:
        return (int(overruns[1]) + 1) * period_s, period_s, "controller"
    return None


def fault_was_a_machine_stall(reason: str, fw_log: str, sim_log: str) -> bool:
    """True when the FAULT is one a stall causes and the logs show a stall that explains it: for
    the valve driver's command timeout, every onset after a gap of about the timeout in the
    controller's own commands (firmware_py.analysis, as the demo reports it); for the FAULTs that
    count cycles, as stall_and_limit says."""
    if "reports a command timeout" in reason:
        m = hil_summary(fw_log, sim_log)
        return m["controller_command_gaps_near_timeout"] > 0 and m["driver_timeouts_unexplained"] == 0
    rule = stall_and_limit(reason, fw_log)
    if rule is None:
        return False
    window_s, least_s, side = rule
    lost_s = longest_stall_before_fault(fw_log, sim_log, window_s, sides=(side,))
    return lost_s is not None and lost_s >= least_s


def run_again_after_a_stall(run, summaries=lambda result: result[:2]):
    """run() once, and once more when its controller ended in a FAULT that a stall of this VM
    explains (summaries(result) gives the controller's and the simulator's summaries)."""
    result = run()
    fw, sim = summaries(result)
    if fw["final_state"] == "FAULT" and fault_was_a_machine_stall(fw["reason"], fw["log"], sim["log"]):
        return run()
    return result
