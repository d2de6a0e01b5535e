"""Loop timing of the real controller process (`firmware-py run` against `sim-hil excavator`,
two processes on udp_multicast doing the whole straight-line task) at 100 Hz, 500 Hz and 1 kHz.

A run lasts one task (~10 s); a duration is covered by back-to-back runs, and the figures are the
median over runs of each run's percentile (max: the largest), misses and overruns summed.
"""
from __future__ import annotations

import math
import statistics
import tempfile

from firmware_py.demo import run_demo
from rig.cells import ROOT

PORT = 43141                     # the bench's own multicast port (make run uses 43113)
RATES = {  # name: (config, overrides)
    100: ("excavator.yaml", []),
    500: ("rig-fd-1khz.yaml", ["controller.period_s=0.002", "simulation.ecu_rate_hz=500",
                               "simulation.sensor_period_s=0.002", "controller.sensor_timeout_cycles=5"]),
    1000: ("rig-fd-1khz.yaml", []),
}
RT_OPTIONS = ["realtime.sched_fifo_priority=80", "realtime.cpu=0", "realtime.mlockall=true",
              "realtime.gc_freeze=true", "realtime.gc_scheduled=true", "realtime.cpu_dma_latency_zero=true"]
# the plant, when the rig runs real time: FIFO below the controller, unpinned
SIM_RT = ["simulation.sched_fifo_priority=70"]
NO_RT = ["realtime.sched_fifo_priority=0", "realtime.cpu=-1", "realtime.mlockall=false",
         "realtime.gc_freeze=false", "realtime.gc_scheduled=false", "realtime.cpu_dma_latency_zero=false"]


def loop_runs(rate_hz: int, duration_s: float, rt: bool, fw_only=(), sim_rt: bool = False) -> dict:
    config, over = RATES[rate_hz]
    runs = []
    with tempfile.TemporaryDirectory(prefix="bench-loop-") as logs:
        sets = over + (RT_OPTIONS if rt else NO_RT) + (SIM_RT if sim_rt else []) + \
            [f"logging.directory={logs}", f"bus.port={PORT}"]
        n = max(1, math.ceil(duration_s / 10.0))
        for _ in range(n):
            _, r = run_demo(str(ROOT / "config" / config), sets, timeout_s=120.0, quiet=True, fw_extra=fw_only,
                            summarise=False)
            fw = r["firmware"]
            runs.append({"state": fw["final_state"], "reason": fw.get("reason", ""), "timing": fw["timing"]})
    t = [x["timing"] for x in runs]
    med = lambda f: statistics.median(f(x) for x in t)
    cycles = sum(x["cycles"] for x in t)
    overruns = sum(x["overruns"] for x in t)
    return {"rate_hz": rate_hz, "rt": rt, "sim_rt": sim_rt, "runs": len(runs), "runs_done": sum(x["state"] == "DONE" for x in runs),
            "not_done": [f"{x['state']}: {x['reason']}" for x in runs if x["state"] != "DONE"],
            "cycles": cycles, "loop_s": cycles / rate_hz,
            "wake_p50_us": med(lambda x: x["wake_latency_us"]["p50"]),
            "wake_p99_us": med(lambda x: x["wake_latency_us"]["p99"]),
            "wake_p999_us": med(lambda x: x["wake_latency_us"]["p999"]),
            "wake_max_us": max(x["wake_latency_us"]["max"] for x in t),
            "compute_p50_us": med(lambda x: x["compute_us"]["p50"]),
            "compute_p99_us": med(lambda x: x["compute_us"]["p99"]),
            "compute_max_us": max(x["compute_us"]["max"] for x in t),
            "compute_parts_us": {k: {q: med(lambda x: x["compute_parts_us"][k][q]) for q in ("p50", "p99")}
                                 for k in t[0].get("compute_parts_us", {})},
            "prewarms": sum(x.get("prewarms", 0) for x in t),
            "overruns": overruns, "missed_releases": sum(x["missed_releases"] for x in t),
            "miss_fraction": overruns / cycles if cycles else float("nan")}
