"""Run metrics from logs: how far the bucket tip was from the target line.

The tip error is measured on the simulator's ground truth (never seen by the controller),
as the vertical (plumb) distance from the line, as the paper plots it (on a slope that is
1/cos(incline) times the distance normal to the surface),
over the controller's RUN window from the start of the line to its end.
"""
from __future__ import annotations

import math

from drivers.geometry import FrontGeometry
from drivers.mcap_read import read_mcap
from firmware_py.trajectory.straight_line import StraightLine


def error_stats(errs: list) -> dict:
    n = len(errs)
    if n == 0:
        nan = float("nan")
        return {"samples": 0, "max_abs_m": nan, "mean_abs_m": nan, "mean_m": nan, "rms_m": nan}
    return {"samples": n, "max_abs_m": max(abs(e) for e in errs), "mean_abs_m": sum(abs(e) for e in errs) / n,
            "mean_m": sum(errs) / n, "rms_m": math.sqrt(sum(e * e for e in errs) / n),
            "min_m": min(errs), "max_m": max(errs)}


def line_error_stats(line: StraightLine, tips: list) -> dict:
    """Vertical (plumb) distance of the tips from the line, as the paper plots it."""
    return error_stats([line.vertical_error_m(x, y) for x, y in tips])


def run_window_ns(fw_states: list, duration_s: float) -> tuple[int, int] | None:
    """(start, end) log times of the straight line from the controller's /ctrl/state records."""
    start = next((t for t, s in fw_states if s["name"] == "RUN"), None)
    if start is None:
        return None
    return start, start + int(duration_s * 1e9)


def hil_summary(fw_path: str, sim_path: str) -> dict:
    fw, sim = read_mcap(fw_path), read_mcap(sim_path)
    cfg = fw.metadata["config"]["resolved"]   # the configuration the controller actually ran
    line = StraightLine(FrontGeometry.from_config(cfg["machine"]), cfg["trajectory"])
    out = {"firmware_log": fw_path, "sim_log": sim_path, "warnings": [w for w in (fw.warning, sim.warning) if w]}
    window = run_window_ns(fw.topic("/ctrl/state"), cfg["trajectory"]["duration_s"])
    if window is None:
        out["error"] = "the controller never reached RUN"
        return out
    t0, t1 = window
    truth = [(g["tip_x_m"], g["tip_y_m"]) for t, g in sim.topic("/sim/ground_truth") if t0 <= t <= t1]
    out["tip_error_truth"] = line_error_stats(line, truth)
    meas = [tuple(c["tip_meas_m"]) for t, c in fw.topic("/ctrl/control") if t0 <= t <= t1 and not c.get("neutral")]
    out["tip_error_measured"] = line_error_stats(line, meas)
    # valve-driver command timeouts while the controller was up (after it exits they are expected)
    cmd_t = [t for t, _ in fw.topic("/ctrl/command")]
    fw_end = max(cmd_t, default=t1)
    records = [(t, v["timed_out"]) for t, v in sim.topic("/sim/valve_driver") if t <= fw_end]
    gaps, per_driver, unexplained, unknown = attribute_timeouts(
        cmd_t, records, cfg["simulation"]["valve_driver_timeout_s"], cfg["controller"]["period_s"],
        unlogged_ns=fw.unlogged_ns + sim.unlogged_ns)
    out["driver_timeouts_while_controller_up"] = per_driver
    out["controller_command_gaps_near_timeout"] = gaps
    out["driver_timeouts_unexplained"] = unexplained
    out["driver_timeouts_in_unlogged_spans"] = unknown
    return out


def attribute_timeouts(cmd_ns: list, driver_records: list, timeout_s: float, period_s: float,
                       notice_s: float = 0.2, unlogged_ns: list = ()) -> tuple[int, int, int, int]:
    """A valve-driver timeout is the driver doing its job when the controller's commands really
    stopped for about that long (this VM stalls whole processes for tens of ms now and then); one
    without such a gap in the controller's own command log shortly before it is a fault of ours.
    cmd_ns: log times of the controller's commands; driver_records: (log time, timed_out per
    driver).  A gap counts when it is longer than the timeout less one period; a timeout's onset
    is explained by a gap that began before it and ended at most notice_s earlier.
    unlogged_ns: (before, after) spans where either log lost parts (McapContents.unlogged_ns).
    Silence there is the log's, not the controller's, so a command gap over one is no stall, and
    a timeout first seen in or just after one can be neither explained nor blamed.  Returns
    (gaps, timeouts counted per driver, unexplained onsets, onsets in unlogged spans)."""
    late = notice_s * 1e9
    spans = [(a, b) for a, b in unlogged_ns if a is not None and b is not None]

    def unlogged(a: int, b: int) -> bool:
        return any(a <= sb and sa <= b for sa, sb in spans)

    gaps = [(a, b) for a, b in zip(cmd_ns, cmd_ns[1:])
            if b - a > (timeout_s - period_s) * 1e9 and not unlogged(a, b)]
    was = [False] * (len(driver_records[0][1]) if driver_records else 0)
    onsets, per_driver = [], 0
    for t, now in driver_records:
        new = sum(1 for w, x in zip(was, now) if x and not w)
        if new:
            onsets.append(t)
            per_driver += new
        was = now
    unknown = [t for t in onsets if any(a <= t <= b + late for a, b in spans)]
    blamed = sum(1 for t in onsets if t not in unknown and not any(a <= t <= b + late for a, b in gaps))
    return len(gaps), per_driver, blamed, len(unknown)


def sample_delivery(inputs: list, message: str = "ANG_BOOM") -> dict | None:
    """How the sensor's samples reached the loop, cycle by cycle (/ctrl/inputs records): how many
    new samples each cycle found, by the message's sample number (its alive counters).  Over the
    bus the loop's phase drifts against the sensors', so a cycle can find none and the next two;
    in lockstep every cycle finds one.  None for logs without sample numbers."""
    idx = [r["sample_index"].get(message) for r in inputs if r.get("sample_index")]
    idx = [i for i in idx if i is not None]
    if len(idx) < 2:
        return None
    steps = [b - a for a, b in zip(idx, idx[1:])]
    n = len(steps)
    return {"message": message, "cycles": n, "none": sum(1 for d in steps if d == 0) / n,
            "one": sum(1 for d in steps if d == 1) / n, "more": sum(1 for d in steps if d > 1) / n,
            "max": max(steps), "samples": idx[-1] - idx[0]}
