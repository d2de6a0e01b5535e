"""`firmware-py demo`: the excavator HIL demo that `make run` starts.

Two real processes on the configured bus: `sim-hil excavator` (the plant and its ECUs) and
`firmware-py run` (the controller).  The demo waits for the simulator to be live, runs the
controller through the straight-line task, stops the simulator with SIGTERM, reads both
MCAP files back and prints a summary.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

from firmware_py.analysis import hil_summary
from drivers.children import popen_child, run_child


def _last_json(text: str) -> dict:
    for line in reversed(text.strip().splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    raise ValueError("no JSON summary in the output")


def _bin(name: str) -> str:
    here = os.path.dirname(sys.executable)
    path = os.path.join(here, name)
    return path if os.path.exists(path) else name


def run_demo(config: str, extra: list[str], timeout_s: float = 90.0, quiet: bool = False, fw_extra=(),
             summarise: bool = True, sim_extra=()) -> tuple[int, dict]:
    """extra: overrides for both processes; fw_extra: for the controller only (benchmarks);
    sim_extra: for the simulator only (a plant variant the controller is not told of);
    summarise=False skips reading the logs back (a controller run without logging has none)."""
    sets = []
    for kv in extra:
        sets += ["--set", kv]
    fw_sets = [a for kv in fw_extra for a in ("--set", kv)]
    sim_sets = [a for kv in sim_extra for a in ("--set", kv)]
    sim = popen_child([_bin("sim-hil"), "excavator", "--config", config, *sets, *sim_sets],
                           stdout=subprocess.PIPE, stderr=None if not quiet else subprocess.DEVNULL, text=True)
    line = sim.stdout.readline()
    if line.strip() != "READY":
        sim.kill()
        raise RuntimeError(f"simulator did not start (said {line!r})")
    try:
        fw = run_child([_bin("firmware-py"), "run", "--config", config, *sets, *fw_sets], capture_output=True,
                            text=True, timeout=timeout_s)
    finally:
        sim.send_signal(signal.SIGTERM)
    sim_out, _ = sim.communicate(timeout=30)
    if not quiet:
        sys.stderr.write(fw.stderr)
    fw_summary, sim_summary = _last_json(fw.stdout), _last_json(sim_out)
    result = {"firmware": fw_summary, "sim": sim_summary, "firmware_rc": fw.returncode, "sim_rc": sim.returncode}
    result["metrics"] = hil_summary(fw_summary["log"], sim_summary["log"]) if summarise else {}
    ok = fw.returncode == 0 and sim.returncode == 0 and fw_summary["final_state"] == "DONE"
    return (0 if ok else 1), result


def format_summary(r: dict) -> str:
    fw, sim, m = r["firmware"], r["sim"], r["metrics"]
    t = fw["timing"]
    lines = ["", "=== excavator HIL run: straight line, TDCSA-ISS over CAN ===",
             f"controller final state : {fw['final_state']} ({fw['reason']})"]
    if "tip_error_truth" in m:
        e, em = m["tip_error_truth"], m["tip_error_measured"]

        def tip(name: str, st: dict, extra: str = "") -> str:
            if not st["samples"]:           # the log parts that held the RUN window are gone (budget)
                return f"{name}: no samples in the RUN window (see the log warnings below)"
            return f"{name}: max {st['max_abs_m'] * 100:.2f} cm, mean {st['mean_abs_m'] * 100:.2f} cm{extra}"
        lines += [tip("bucket-tip error (truth)", e, f" (vertical, {e['samples']} samples)"),
                  tip("bucket-tip error (as the controller measured)", em)]
    else:
        lines.append(f"bucket-tip error: {m.get('error')}")
    lines += [f"loop timing            : {t['cycles']} cycles, wake latency p50 {t['wake_latency_us']['p50']:.0f} us, "
              f"p99 {t['wake_latency_us']['p99']:.0f} us, max {t['wake_latency_us']['max']:.0f} us; "
              f"compute p50 {t['compute_us']['p50']:.0f} us; overruns {t['overruns']}",
              f"frames, controller    : sent {fw['frames']['bus']['tx']}, received {fw['frames']['rx_accepted']}, "
              f"rejected {fw['frames']['rx_rejected']}, lost in its full receive queue "
              f"{fw['frames']['bus'].get('rx_queue_dropped', -1)}, queued before its first cycle and not used "
              f"{fw['frames'].get('rx_stale_at_start', 0)}",
              f"frames, simulator     : sent {sim['frames']['bus']['tx']}, received {sim['frames']['rx_accepted']}, "
              f"rejected {sim['frames']['rx_rejected']}, lost in its full receive queue "
              f"{sim['frames']['bus'].get('rx_queue_dropped', -1)}, valve-driver timeouts while the controller ran "
              f"{m.get('driver_timeouts_while_controller_up', '?')} (after a stall of the controller's commands: "
              f"{m.get('controller_command_gaps_near_timeout', '?')} stalls, "
              f"{m.get('driver_timeouts_unexplained', '?')} unexplained"
              + (f", {m['driver_timeouts_in_unlogged_spans']} where a log lost parts"
                 if m.get("driver_timeouts_in_unlogged_spans") else "") + ")",
              f"MCAP logs             : {fw['log']}", f"                        {sim['log']}"]
    for w in m.get("warnings", []):
        lines.append(f"warning: {w}")
    return "\n".join(lines)


def main_demo(config: str, extra: list[str], as_json: bool) -> int:
    # refused here, once, with the key, rather than by both children and then a traceback
    from drivers.config import parse_overrides
    from drivers.config_check import check_file, is_aerial
    from drivers.errors import ConfigError
    if is_aerial(config):
        print(f"error: {config} is an aerial configuration; the demo runs the excavator (the aerial flight over "
              "MAVLink: sim-hil multicopter --config FILE, then firmware-py run --config FILE)", file=sys.stderr)
        return 2
    try:
        check_file(config, parse_overrides(extra))
    except ConfigError as exc:
        print(f"error: {config}: {exc}", file=sys.stderr)
        return 2
    t0 = time.monotonic()
    try:
        rc, result = run_demo(config, extra)
    except (RuntimeError, ValueError, subprocess.TimeoutExpired) as exc:
        print(f"error: the demo did not run: {exc}", file=sys.stderr)
        return 1
    result["wall_s"] = time.monotonic() - t0
    print(json.dumps(result) if as_json else format_summary(result))
    return rc
