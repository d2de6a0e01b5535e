"""Commission the compensation experiment's conventional baseline on a machine (python -m
rig.commission_pid --machine open_centre).

The PID of paper 003's before/after comparison is tuned the way a commissioning engineer would
tune it before any compensation exists: over a grid of gains (the same on all three axes), the
one whose digging pass without the load feed-forward has the smallest tooth-tip maximum error.
The selection never looks at the compensated run, so the reductions it then shows are not fitted.
The compensated run is made for every grid point all the same and printed beside it, so the
spread of the reductions over baselines is on record.  A tool, not part of the controller; the
chosen gains go into the machine's entry in config/excavator.yaml (`machines`).
"""
from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor

from drivers import excavator_config
from firmware_py.ident.gravity import true_parameters
from rig.cells import ROOT, with_overrides
from rig.compensation import BASELINE as BASE, PAPER, dig_run, machine_config, metrics

AXES = ("boom", "arm", "bucket")
KP, KI, KD = (4.0, 6.0, 9.0), (2.0, 4.0, 8.0), (0.0, 0.15, 0.3, 0.6)


def _point(args) -> dict:
    cfg, groups, kp, ki, kd = args
    g = {f"controller.pid.{a}": {"kp": kp, "ki": ki, "kd": kd} for a in AXES}
    before = metrics(dig_run(with_overrides(cfg, {**BASE, **g})))
    after = metrics(dig_run(with_overrides(cfg, {**BASE, **g, "controller.load_ff.mode": "model",
                                                 "controller.load_ff.gravity_groups": groups})))
    return {"kp": kp, "ki": ki, "kd": kd, "before": before, "after": after,
            "reduction": {k: (before[k] - after[k]) / before[k] for k in PAPER}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m rig.commission_pid", description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=str(ROOT / "config" / "excavator.yaml"))
    ap.add_argument("--machine", default="", help="a name under machines in the config")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    from drivers.errors import ConfigError
    try:
        cfg = machine_config(excavator_config.load(a.config), a.machine)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    # the load the feed-forward is given: the plant's true gravity groups (the experiment itself
    # identifies them; the grid only has to rank baselines)
    groups = true_parameters(cfg["machine"])
    jobs = [(cfg, groups, kp, ki, kd) for kp, ki, kd in itertools.product(KP, KI, KD)]
    with ProcessPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        rows = list(pool.map(_point, jobs))
    rows.sort(key=lambda r: r["before"]["tip_max_error"])
    best = rows[0]
    if a.json:
        print(json.dumps({"machine": a.machine or "configured", "chosen": {k: best[k] for k in ("kp", "ki", "kd")}, "grid": rows}))
        return 0
    print("| kp | ki | kd | tip max before (mm) | after (mm) | boom mean | arm max | bucket max | tip max |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        red = r["reduction"]
        print(f"| {r['kp']:g} | {r['ki']:g} | {r['kd']:g} | {r['before']['tip_max_error'] * 1000:.0f} | "
              f"{r['after']['tip_max_error'] * 1000:.0f} | " + " | ".join(f"{red[k] * 100:+.1f} %" for k in PAPER) + " |")
    n = len(rows)
    print()
    for k in PAPER:
        reached = sum(r["reduction"][k] >= PAPER[k] for r in rows)
        vals = sorted(r["reduction"][k] for r in rows)
        print(f"{k}: paper's {PAPER[k] * 100:.2f} % reached with {reached} of {n} baselines; "
              f"median {vals[n // 2] * 100:+.1f} %, range {vals[0] * 100:+.1f} .. {vals[-1] * 100:+.1f} %")
    print(f"\nchosen (smallest tip max error before compensation): kp {best['kp']:g}, ki {best['ki']:g}, kd {best['kd']:g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
