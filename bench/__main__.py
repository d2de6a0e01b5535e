"""`make bench` (python -m bench [--quick] [names...]): how close the loop, the plant, the bus and
the log get to what this machine allows, each figure beside its target, measured side by side in
one invocation.  Prints a Markdown table and writes logs/bench/<date>.json and .md.

Never part of `make test`: figures, not assertions.  A target missed is reported as MISSED.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time

from drivers.config import cli_number, name_list
from drivers.errors import ConfigError
from rig.cells import ROOT

ROWS: list = []
RUN_OVERHEAD_S = 2.5      # one controller run's start and stop beyond its ~10 s of loop (measured 2026-12-17: 229 s for the --quick loop cells)


def row(bench, figure, value, unit, target="", met=None):
    verdict = "" if met is None else ("met" if met else "MISSED")
    ROWS.append({"bench": bench, "figure": figure, "value": value, "unit": unit, "target": target, "verdict": verdict})
    print(f"  {figure}: {value:.4g} {unit} {target} {verdict}", file=sys.stderr, flush=True)


def bench_loop(a):
    """cyclictest and the controller process, at 100 Hz / 500 Hz / 1 kHz, idle and with a hog."""
    from bench.loop import loop_runs
    from bench.machine import cpu_hog, cyclictest
    rates = [int(x) for x in a.loop_rates.split(",")]
    plan = [(100, True, True, a.duration_s, False)] if 100 in rates else []     # the 10-minute target row
    for rate in rates:
        for hog in (False, True):
            for rt in (True, False):
                if (rate, hog, rt) != (100, True, True):
                    plan.append((rate, hog, rt, a.matrix_s, False))
        if rate >= 500:       # the rig's plant real time too (FIFO 70): does the loop then finish?
            plan.append((rate, True, True, a.matrix_s, True))
    ct_cache = {}
    # what the cells will take, said before the first (the 10-minute row alone runs 20 minutes
    # before it prints a figure): cyclictest once per (rate, hog, duration), then the controller
    # runs of about 10 s of loop each, ~RUN_OVERHEAD_S more for their start and stop
    ct_keys = {(rate, hog, dur) for rate, hog, _, dur, _ in plan}
    est_s = sum(k[2] for k in ct_keys) + sum(math.ceil(dur / 10.0) * (10.0 + RUN_OVERHEAD_S) for *_, dur, _ in plan)
    print(f"  {len(plan)} cells, about {est_s / 60:.0f} min (each: cyclictest, then the two processes)",
          file=sys.stderr, flush=True)
    for i, (rate, hog, rt, dur, sim_rt) in enumerate(plan, 1):
        tag = (f"{rate} Hz, {'hog on the other core' if hog else 'idle'}, {'rt options' if rt else 'no rt options'}"
               + (", simulator FIFO 70" if sim_rt else ""))
        ct_due = (rate, hog, dur) not in ct_cache
        print(f"  [{i}/{len(plan)}] {tag}: " + (f"cyclictest {dur:.0f} s, then " if ct_due else "")
              + f"{math.ceil(dur / 10.0)} controller run(s) of ~10 s ({time.strftime('%H:%M:%S')})",
              file=sys.stderr, flush=True)
        with cpu_hog(1, hog):
            key = (rate, hog, dur)
            if key not in ct_cache:
                ct_cache[key] = cyclictest(1.0 / rate, dur, 80, cpu=0)
            ct = ct_cache[key]
            r = loop_runs(rate, dur, rt, sim_rt=sim_rt)
        b = f"loop {tag}"
        row(b, f"cyclictest wake p50 / p99 / p99.9 / max ({dur:.0f} s, FIFO 80, cpu 0)", ct["p99_us"], "us p99",
            f"p50 {ct['p50_us']:.0f}, p99.9 {ct['p999_us']:.0f}, max {ct['max_us']:.0f}; late {ct['late_fraction'] * 100:.3f} %")
        row(b, f"loop wake p99 ({r['cycles']} cycles in {r['runs']} runs, {r['runs_done']} DONE)", r["wake_p99_us"], "us",
            f"p50 {r['wake_p50_us']:.0f}, p99.9 {r['wake_p999_us']:.0f}, max {r['wake_max_us']:.0f}; "
            f"{r['wake_p99_us'] / ct['p99_us']:.2f}x cyclictest p99"
            + ("; target <= 1.5x" if (rate == 100 and hog and rt) else "")
            + "".join(f"; not DONE: {x}" for x in r["not_done"]),
            (r["wake_p99_us"] <= 1.5 * ct["p99_us"]) if (rate == 100 and hog and rt) else None)
        cp = r["compute_parts_us"]
        row(b, "loop compute p50 / p99 / max", r["compute_p99_us"], "us p99",
            f"p50 {r['compute_p50_us']:.0f}, max {r['compute_max_us']:.0f}; read / step / write p50 "
            + "/".join(f"{cp[k]['p50']:.0f}" for k in ("read", "step", "write") if k in cp))
        target_misses = ""
        met = None
        if rate == 100 and hog and rt:
            target_misses, met = "target 0 in 10 min", r["overruns"] == 0
        elif rate == 1000 and rt:
            limit = 1.5 * ct["late_fraction"]
            target_misses, met = f"target <= 1.5 x cyclictest's late {ct['late_fraction'] * 100:.3f} %", r["miss_fraction"] <= limit
        row(b, "deadline misses (overruns), fraction of cycles", r["miss_fraction"] * 100, "%",
            f"{r['overruns']} overruns, {r['missed_releases']} missed releases; {target_misses}", met)


def bench_costs(a):
    """Per-cycle cost breakdown (lockstep, real objects); aerial controller with 2 and 8 vehicles."""
    from bench.costs import aerial_costs, excavator_cycle_costs, floor_iterations, payload_tracker_cost
    for cfg_name, label in (("excavator.yaml", "100 Hz classic"), ("rig-fd-1khz.yaml", "1 kHz FD")):
        parts = excavator_cycle_costs(cfg_name)
        for k, v in parts.items():
            target = k == "compute"
            row(f"cost excavator {label}", f"{k} (p50 / p99 / max over {v['n']} RUN cycles)", v["p99_us"], "us p99",
                f"p50 {v['p50_us']:.1f}, max {v['max_us']:.0f}" + ("; target p99 <= 100 us" if target else ""),
                (v["p99_us"] <= 100.0) if target else None)
    tc = payload_tracker_cost()
    row("cost excavator 100 Hz classic", f"payload tracker update, online (p50 / p99 / max over {tc['n']} RUN cycles of "
        "the slow motion)", tc["p99_us"], "us p99", f"p50 {tc['p50_us']:.0f}, max {tc['max_us']:.0f}; after the command "
        "is sent, outside the compute")
    # the compiled RUN step against the same step in the interpreter, alternating, side by side
    ab = {True: [], False: []}
    for _ in range(1 if a.quick else 3):
        for compiled in (False, True):
            ab[compiled].append(excavator_cycle_costs(overrides={"controller.compiled_step": compiled}))
    for k in ("receive", "control law", "encode + send", "compute"):
        med = {c: (statistics.median(r[k]["p50_us"] for r in ab[c]), statistics.median(r[k]["p99_us"] for r in ab[c]))
               for c in ab}
        row("cost excavator 100 Hz classic", f"{k}, interpreted -> compiled (step, receiver, encoder; p50 / p99, "
            f"medians of {len(ab[True])} alternating runs)", med[True][1], "us p99",
            f"p50 {med[False][0]:.1f} -> {med[True][0]:.1f}, p99 {med[False][1]:.1f} -> {med[True][1]:.1f} "
            f"({med[False][1] / med[True][1]:.2f}x)")
    # the machine's floor for a cycle of this length: fixed work with the compute's median, timed
    # in turn with the cycle in one run (no variation in the work: its spread is the machine's)
    n = floor_iterations(statistics.median(r["compute"]["p50_us"] for r in ab[True]))
    side = excavator_cycle_costs(floor=(n,))
    cp, fl = side["compute"], side[f"floor {n}"]
    row("cost excavator 100 Hz classic", "compute beside fixed work of the same median, alternate cycles of one run (p99)",
        cp["p99_us"], "us p99", f"compute p50 {cp['p50_us']:.0f} p99 {cp['p99_us']:.0f}; fixed work ({n} iterations) "
        f"p50 {fl['p50_us']:.0f} p99 {fl['p99_us']:.0f}: the p99 / p50 of work that never varies is "
        f"{fl['p99_us'] / fl['p50_us']:.2f} here, the compute's {cp['p99_us'] / cp['p50_us']:.2f}")
    # the same cycle around almost no control law: READY cycles (a few checks instead of the RUN
    # step) against RUN cycles, alternating runs: what the receive, inputs and send alone cost
    from firmware_py.excavator import READY
    pair = {READY: [], "run": []}
    for _ in range(1 if a.quick else 3):
        pair[READY].append(excavator_cycle_costs(overrides={"controller.ready_hold_s": 5.0}, state=READY))
        pair["run"].append(excavator_cycle_costs())
    med = {s: {k: (statistics.median(r[k]["p50_us"] for r in v), statistics.median(r[k]["p99_us"] for r in v))
               for k in ("receive", "inputs", "control law", "encode + send", "compute")} for s, v in pair.items()}
    row("cost excavator 100 Hz classic", f"compute of a READY cycle (no RUN step) -> a RUN cycle (p50 / p99, medians of "
        f"{len(pair['run'])} alternating runs)", med[READY]["compute"][1], "us p99",
        f"READY p50 {med[READY]['compute'][0]:.1f} p99 {med[READY]['compute'][1]:.1f} -> RUN p50 "
        f"{med['run']['compute'][0]:.1f} p99 {med['run']['compute'][1]:.1f}; control law p50 "
        f"{med[READY]['control law'][0]:.1f} -> {med['run']['control law'][0]:.1f}; receive + inputs + encode + send "
        f"p50 {sum(med[READY][k][0] for k in ('receive', 'inputs', 'encode + send')):.1f} -> "
        f"{sum(med['run'][k][0] for k in ('receive', 'inputs', 'encode + send')):.1f}")
    # live: the loop's rehearsal before each release (realtime.prewarm_us) off and on, alternating
    from bench.loop import loop_runs
    live = {0: [], 300: []}
    for _ in range(1 if a.quick else 2):
        for pw in live:
            live[pw].append(loop_runs(100, 20.0, True, fw_only=(f"realtime.prewarm_us={pw}",)))
    for key in ("compute", "wake"):
        m = {pw: (statistics.median(r[f"{key}_p50_us"] for r in v), statistics.median(r[f"{key}_p99_us"] for r in v))
             for pw, v in live.items()}
        parts = ""
        if key == "compute":
            parts = "; read / step / write p50 " + ", ".join(
                "/".join(f"{statistics.median(r['compute_parts_us'][k]['p50'] for r in live[pw]):.0f}"
                         for k in ("read", "step", "write")) for pw in live)
        row("loop 100 Hz, idle, rt options", f"live {key}, rehearsal off -> on (prewarm_us 0 -> 300; p50 / p99, "
            f"medians of {len(live[0])} alternating pairs of 20 s)", m[300][1], "us p99",
            f"p50 {m[0][0]:.0f} -> {m[300][0]:.0f}, p99 {m[0][1]:.0f} -> {m[300][1]:.0f}{parts}")
    for n in (2, 8):
        r = aerial_costs(n, duration_s=10.0 if a.quick else 20.0)
        for k, v in r["parts"].items():
            row("cost aerial", f"{k}, {n} vehicles (p50 / p99)", v["p99_us"], "us p99", f"p50 {v['p50_us']:.1f}"
                + ("; all telemetry since the last cycle, parsed as it arrives (outside the cycle)"
                   if k.startswith("decode") else ""))
        row("cost aerial", f"controller cycle (law + setpoints + encode), {n} vehicles (p50 / p99 / max over {r['cycles']} cycles)",
            r["cycle_p99_us"], "us p99", f"p50 {r['cycle_p50_us']:.0f}, max {r['cycle_max_us']:.0f}"
            + ("; target p99 <= 500 us" if n == 8 else ""), (r["cycle_p99_us"] <= 500.0) if n == 8 else None)
        if n == 2:
            row("plant multicopter", "2 vehicles, real-time factor (physics 1 kHz, PX4-like loops 250 Hz)",
                r["sim_rt_factor"], "x", "target >= 50x", r["sim_rt_factor"] >= 50.0)
    from bench.costs import aerial_drain_cost
    for d in aerial_drain_cost(repeats=1 if a.quick else 3):
        row("cost aerial", f"first drain after a {d['stall_s']:g} s stall of the controller, 2 vehicles "
            f"({d['datagrams']} queued datagrams, median)", d["drain_ms"], "ms",
            f"{d['us_per_datagram']:.1f} us per datagram; lost {d['lost']} (SO_RCVBUF {d['receive_buffer_bytes']}); "
            f"the cycle after the stall runs this much later")


def bench_plant(a):
    """Excavator plant: real-time factor at the production step, tip error against a finer step."""
    from bench.costs import excavator_plant_speed, tip_integration_error
    runs = [excavator_plant_speed(5.0 if a.quick else 10.0) for _ in range(3)]
    rt = statistics.median(r["rt_factor"] for r in runs)
    row("plant excavator", f"real-time factor, RK4 {runs[0]['step_s'] * 1e3:.2f} ms step (median of 3)", rt, "x",
        "target >= 20x", rt >= 20.0)
    e = tip_integration_error()
    row("plant excavator", f"tip integration error vs {e['reference_step_s'] * 1e3:.3f} ms steps (open loop, 6 s)",
        e["max_tip_difference_m"] * 100, "cm", "target <= 0.5 cm", e["max_tip_difference_m"] <= 0.005)


def bench_bus(a):
    """udp_multicast latency and loss from a HIL run, sustainable frame rate, DBC bus load."""
    from bench.bus import hil_latency, sustainable_rate
    from rig.busload import compute, sample_lockstep
    from drivers import excavator_config
    r = hil_latency()
    row("bus udp_multicast", "sim -> controller one-way, p50 / p99", r["sim_to_ctrl_p99_us"], "us p99",
        f"p50 {r['sim_to_ctrl_p50_us']:.0f}; {r['frames_matched']} frames matched")
    row("bus udp_multicast", "controller -> sim one-way, p50 / p99", r["ctrl_to_sim_p99_us"], "us p99",
        f"p50 {r['ctrl_to_sim_p50_us']:.0f}")
    row("bus udp_multicast", "sensor-to-command (flight + work + flight, no wait for the cycle), p50 / p99",
        r["sensor_to_command_p99_us"], "us p99", f"p50 {r['sensor_to_command_p50_us']:.0f}; target p99 <= 1000 us",
        r["sensor_to_command_p99_us"] <= 1000.0)
    row("bus udp_multicast", f"loss at 100 Hz ({r['sim_frames_sent']} sensor frames)", r["loss"] * 100, "%", "")
    s = sustainable_rate()
    for rate, v in s["per_rate"].items():
        row("bus udp_multicast", f"paced {rate} frames/s for 1 s to another process: loss", v["loss"] * 100, "%",
            f"{v['received']} of {v['sent']}")
    row("bus udp_multicast", "sustainable frames/s (highest paced rate without loss)", s["sustainable_frames_s"], "1/s", "")
    cfg = excavator_config.load(ROOT / "config" / "excavator.yaml")
    bl = compute(sample_lockstep(cfg), rates_hz=(100,), classic_bps=(250_000, 500_000))
    for x in bl["classic"]:
        row("bus load (DBC)", f"classic, 100 Hz at {x['bitrate_bps'] // 1000} kbit/s", x["load"] * 100, "%",
            f"worst-case stuffing {x['load_worst'] * 100:.1f} %")


def bench_log(a):
    """MCAP writer throughput, and what logging costs the loop's wake latency."""
    from bench.loop import loop_runs
    from bench.logbench import writer_throughput
    runs = [writer_throughput(10_000 if a.quick else 20_000) for _ in range(3)]
    rps = statistics.median(r["records_per_s"] for r in runs)
    row("log MCAP", f"writer throughput, production channels ({runs[0]['records']} records, median of 3)", rps,
        "records/s", f"read back {runs[0]['read_back']}; target >= 100,000", rps >= 100_000)
    on = loop_runs(100, a.matrix_s, True)
    off = loop_runs(100, a.matrix_s, True, fw_only=["logging.enabled=false"])
    ratio = on["wake_p99_us"] / off["wake_p99_us"]
    row("log MCAP", "loop wake p99 at 100 Hz with logging / without", ratio, "x",
        f"{on['wake_p99_us']:.0f} vs {off['wake_p99_us']:.0f} us; target < 1.10x", ratio < 1.10)


def bench_experiments(a):
    """Wall time of the straight-line grid (18 cells) and the aerial experiments, in lockstep."""
    from drivers import aerial_config, excavator_config
    from rig.aerial import run_experiments
    from rig.experiment import run_grid
    cfg = excavator_config.load(ROOT / "config" / "excavator.yaml")
    grids = []
    for _ in range(1 if a.quick else 2):
        t0 = time.perf_counter()
        run_grid(cfg, progress=None)
        grids.append(time.perf_counter() - t0)
    g = statistics.median(grids)
    row("experiments", f"straight-line grid, 18 cells, lockstep (median of {len(grids)})", g, "s", "target <= 60 s",
        g <= 60.0)
    acfg = aerial_config.load(ROOT / "config" / "aerial.yaml")
    t0 = time.perf_counter()
    run_experiments(acfg, duration_s=40.0, seeds=5)
    row("experiments", "aerial experiments 1-3 (6 configurations x 5 seeds, flights of 40 s + take-off), lockstep, 2 workers",
        time.perf_counter() - t0, "s", "")


BENCHES = {"loop": bench_loop, "costs": bench_costs, "plant": bench_plant, "bus": bench_bus, "log": bench_log,
           "experiments": bench_experiments}


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("names", nargs="*", help=f"benchmarks to run (default all): {', '.join(BENCHES)}")
    ap.add_argument("--quick", action="store_true", help="short runs (10 s) to try the suite; not for the record")
    ap.add_argument("--duration-s", type=cli_number("seconds", 0.0), default=600.0,
                    help="the 100 Hz + hog target run (default 600)")
    ap.add_argument("--matrix-s", type=cli_number("seconds", 0.0), default=30.0,
                    help="every other loop-timing cell (default 30)")
    ap.add_argument("--loop-rates", default="100,500,1000", help="loop-timing rates, Hz (the 10-minute row needs 100)")
    a = ap.parse_args(argv)
    from bench.loop import RATES
    try:        # refused before anything runs: a bad rate used to surface after the 10-minute row
        name_list("--loop-rates", a.loop_rates, [str(r) for r in RATES])
    except ConfigError as exc:
        ap.error(str(exc))
    if a.quick:
        a.duration_s, a.matrix_s = 10.0, 10.0
    names = a.names or list(BENCHES)
    unknown = [n for n in names if n not in BENCHES]
    if unknown:
        print(f"unknown benchmark {unknown[0]!r}; available: {', '.join(BENCHES)}", file=sys.stderr)
        return 2
    t0 = time.monotonic()
    for n in names:
        t_n = time.monotonic()
        print(f"running {n} ... ({time.strftime('%H:%M:%S')})", file=sys.stderr, flush=True)
        BENCHES[n](a)
        print(f"{n}: {time.monotonic() - t_n:.0f} s", file=sys.stderr, flush=True)
    lines = ["| benchmark | figure | value | unit | detail / target | verdict |", "|---|---|---:|---|---|---|"]
    lines += [f"| {r['bench']} | {r['figure']} | {r['value']:.4g} | {r['unit']} | {r['target']} | {r['verdict']} |"
              for r in ROWS]
    stamp = time.strftime("%Y%m%d-%H%M%S")
    head = (f"bench {stamp}: {platform.node()}, {os.cpu_count()} CPUs, kernel {platform.release()}, "
            f"Python {platform.python_version()}; {time.monotonic() - t0:.0f} s" + (" (--quick)" if a.quick else ""))
    table = head + "\n\n" + "\n".join(lines)
    print(table)
    out_dir = ROOT / "logs" / "bench"
    os.makedirs(out_dir, exist_ok=True)
    with open(out_dir / f"{stamp}.json", "w") as fh:
        json.dump({"time": stamp, "host": platform.node(), "cpus": os.cpu_count(), "kernel": platform.release(),
                   "python": platform.python_version(), "quick": a.quick, "rows": ROWS}, fh, indent=1)
    with open(out_dir / f"{stamp}.md", "w") as fh:
        fh.write(table + "\n")
    print(f"written: logs/bench/{stamp}.json and .md", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
