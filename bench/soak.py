"""`make soak` (python -m bench.soak [--duration-s 3600]): the HIL rig for an hour.

The simulator and the controller as two real processes on udp_multicast with the production
real-time options (controller SCHED_FIFO 80 on CPU 0, simulator FIFO 70): the straight line,
then the controller holds the end pose under closed-loop control for the rest of the hour (the
law runs every cycle, the plant answers, both log everything).  Sampled every 10 s: the
resident memory of each process and of its MCAP writer.  Reported: deadline misses (overruns,
missed releases) against zero, and memory growth from the end of the first minute to the end
against 5 MB per process.  A benchmark, never part of `make test`; writes logs/bench/soak-<time>.json.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench.loop import RT_OPTIONS, SIM_RT
from firmware_py.demo import _bin, _last_json
from rig.cells import ROOT
from drivers.children import popen_child
from drivers.config import cli_number

PORT = 43151


def rss_kib(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def children(pid: int) -> list:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def growth_mb(samples: list, t_warm_s: float) -> float:
    """Median RSS of the last six samples minus that of the six after warm-up, in MB."""
    base = [kib for t, kib in samples if t >= t_warm_s][:6]
    end = [kib for _, kib in samples][-6:]
    return (statistics.median(end) - statistics.median(base)) / 1024 if base and end else float("nan")


def soak(duration_s: float, sample_s: float = 10.0, warm_s: float = 60.0, timeout_cycles: int = 0) -> dict:
    config = str(ROOT / "config" / "excavator.yaml")
    with tempfile.TemporaryDirectory(prefix="soak-") as logs:
        common = [f"logging.directory={logs}", f"bus.port={PORT}"]
        sets = lambda extra: [a for kv in common + extra for a in ("--set", kv)]   # noqa: E731
        sim = popen_child([_bin("sim-hil"), "excavator", "--config", config, *sets(SIM_RT)],
                               stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        assert sim.stdout.readline().strip() == "READY"
        hold = max(0.0, duration_s - 8.0)
        fw = popen_child([_bin("firmware-py"), "run", "--config", config,
                               *sets(RT_OPTIONS + [f"trajectory.hold_after_s={hold}"]
                                     + ([f"controller.sensor_timeout_cycles={timeout_cycles}"] if timeout_cycles else []))],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs = {"controller": fw.pid, "simulator": sim.pid}
        samples = {}
        t0 = time.monotonic()
        while fw.poll() is None and time.monotonic() - t0 < duration_s + 120:
            t = time.monotonic() - t0
            for name, pid in procs.items():
                samples.setdefault(name, []).append((t, rss_kib(pid)))
                for i, c in enumerate(children(pid)):
                    samples.setdefault(f"{name} child {i}", []).append((t, rss_kib(c)))
            time.sleep(sample_s)
        out, err = fw.communicate(timeout=120)
        sim.send_signal(signal.SIGTERM)
        sim_out, _ = sim.communicate(timeout=60)
        fw_sum, sim_sum = _last_json(out), _last_json(sim_out)
        sizes = {p.name.split("_")[1]: p.stat().st_size for p in Path(logs).glob("*.mcap")}
    t = fw_sum["timing"]
    return {"duration_s": duration_s, "controller_final_state": fw_sum["final_state"], "reason": fw_sum["reason"],
            "cycles": t["cycles"], "overruns": t["overruns"], "missed_releases": t["missed_releases"],
            "wake_latency_us": t["wake_latency_us"], "compute_us": t["compute_us"],
            "simulator_timing": sim_sum["timing"], "frames_rejected": fw_sum["frames"]["rx_rejected"],
            "log_records_dropped": fw_sum["log_records"]["records_dropped"], "log_bytes": sizes,
            "memory_growth_mb": {k: growth_mb(v, warm_s) for k, v in samples.items()},
            "memory_end_mb": {k: v[-1][1] / 1024 for k, v in samples.items() if v},
            "simulator_period_max_us": sim_sum["timing"]["period_us"]["max"], "stderr_tail": err[-600:]}


def _timeout_cycles(text: str) -> int:
    """0 (the configured timeout) or what controller.sensor_timeout_cycles allows, 1..1000."""
    if not text.strip().isdigit() or int(text) > 1000:
        raise argparse.ArgumentTypeError(f"{text!r}: expected 0 (the configured) or 1..1000 cycles")
    return int(text)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.soak")
    ap.add_argument("--duration-s", type=cli_number("seconds", 0.0), default=3600.0)
    ap.add_argument("--sample-s", type=cli_number("seconds", 0.0), default=10.0)
    ap.add_argument("--sensor-timeout-cycles", type=_timeout_cycles, default=0,
                    help="raise the controller's resolver timeout (0: the configured 3) so that one stall of the "
                         "simulator does not end the hour; misses are counted either way")
    a = ap.parse_args(argv)
    if os.geteuid() != 0:
        print("soak: the production real-time options need root (SCHED_FIFO, mlockall)", file=sys.stderr)
    r = soak(a.duration_s, a.sample_s, warm_s=min(60.0, a.duration_s / 4), timeout_cycles=a.sensor_timeout_cycles)
    r["sensor_timeout_cycles"] = a.sensor_timeout_cycles or 3
    misses = r["overruns"] + r["missed_releases"]
    worst = max(r["memory_growth_mb"].values())
    r["verdict"] = {"zero_deadline_misses": misses == 0, "memory_growth_under_5_mb": worst < 5.0}
    out = ROOT / "logs" / "bench" / f"soak-{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(r, indent=1))
    print(f"soak {a.duration_s:.0f} s: controller {r['controller_final_state']}, {r['cycles']} cycles, "
          f"overruns {r['overruns']}, missed releases {r['missed_releases']} (target 0: "
          f"{'met' if misses == 0 else 'MISSED'}); wake p50/p99/max {r['wake_latency_us']['p50']:.0f}/"
          f"{r['wake_latency_us']['p99']:.0f}/{r['wake_latency_us']['max']:.0f} us; simulator: overruns "
          f"{r['simulator_timing']['overruns']}, longest gap between its ticks {r['simulator_period_max_us'] / 1e3:.1f} ms")
    for k, v in r["memory_growth_mb"].items():
        print(f"  memory growth {k}: {v:+.2f} MB (end {r['memory_end_mb'].get(k, 0):.1f} MB)")
    print(f"  worst growth {worst:+.2f} MB (target < 5 MB: {'met' if worst < 5.0 else 'MISSED'}); written {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
