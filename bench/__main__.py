"""python -m bench [names...]: run benchmarks, print a Markdown table, write logs/bench/<date>.json.

Each benchmark returns rows of (figure, value, unit, target-or-note).  Figures are medians of
repeated runs where a run is short; everything is measured side by side in one invocation.
"""
from __future__ import annotations

import json
import os
import platform
import statistics
import sys
import time

from rig.cells import ROOT


def bench_experiment_grid() -> list:
    """Wall time of the paper's 18-cell straight-line grid in lockstep, and one cell alone."""
    from drivers import excavator_config
    from rig.cells import run_cell
    from rig.experiment import run_grid
    cfg = excavator_config.load(ROOT / "config" / "excavator.yaml")
    singles = []
    for _ in range(3):
        t0 = time.perf_counter()
        sim_s = run_cell(cfg)["simulated_s"]
        singles.append(time.perf_counter() - t0)
    one = statistics.median(singles)
    grids = []
    for _ in range(2):
        t0 = time.perf_counter()
        run_grid(cfg, progress=None)
        grids.append(time.perf_counter() - t0)
    return [("straight-line grid, 18 cells, lockstep (median of 2)", statistics.median(grids), "s", "target < 60 s"),
            (f"one cell ({sim_s:.1f} s simulated: ready hold, 8 s line, 1 s hold), median of 3", one, "s", ""),
            ("lockstep real-time factor (simulated / wall, one core)", sim_s / one, "x", "")]


BENCHES = {"experiment_grid": bench_experiment_grid}


def main(argv: list[str]) -> int:
    names = argv or list(BENCHES)
    unknown = [n for n in names if n not in BENCHES]
    if unknown:
        print(f"unknown benchmark {unknown[0]!r}; available: {', '.join(BENCHES)}", file=sys.stderr)
        return 2
    rows = []
    for n in names:
        print(f"running {n} ...", file=sys.stderr, flush=True)
        rows += [(n, *r) for r in BENCHES[n]()]
    lines = ["| benchmark | figure | value | unit | target / note |", "|---|---|---:|---|---|"]
    lines += [f"| {b} | {f} | {v:.3g} | {u} | {t} |" for b, f, v, u, t in rows]
    table = "\n".join(lines)
    print(table)
    out_dir = ROOT / "logs" / "bench"
    os.makedirs(out_dir, exist_ok=True)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    with open(out_dir / f"{stamp}.json", "w") as fh:
        json.dump({"time": stamp, "host": platform.node(), "cpus": os.cpu_count(), "python": platform.python_version(),
                   "rows": [dict(zip(("bench", "figure", "value", "unit", "target"), r)) for r in rows]}, fh, indent=1)
    with open(out_dir / f"{stamp}.md", "w") as fh:
        fh.write(table + "\n")
    print(f"written: logs/bench/{stamp}.json and .md", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
