"""Gain search for the excavator controller in lockstep (python -m rig.tune --help).

A (1+lambda) evolution strategy with the 1/5 success rule, in log space for the positive gains,
minimising the worst case over a set of cells (inclines x timer phases x plant variants):
    J = max |vertical error| (cm) + 0.5 * mean RMS (cm) + chatter penalty
        [+ 20 * (nominal plant's worst - --nominal-bound), when above it].
Each candidate's cells run in a worker process (one per core).  The search is how the gains in
config/excavator.yaml were chosen; it is a tool, not part of the controller.
"""
from __future__ import annotations

import argparse
import json
import math
import random
import sys
import time
from concurrent.futures import ProcessPoolExecutor

from drivers import excavator_config
from drivers.config import override_arg
from firmware_py.excavator import DONE
from rig.cells import ROOT, run_cell, with_overrides

AXES = ("boom", "arm", "bucket")
LOG_KEYS = ("mbar_s2_m", "omega_rad_s", "kw", "phi")
LIN_KEYS = {"deadzone": (0.0, 0.45), "lag_comp": (0.0, 0.3), "pressure_damping": (0.0, 0.2), "ff_gain": (0.0, 2.5)}
EXTRA: dict = {}          # whole-path keys (--search path=lo:hi, the preview with --ff), linear within bounds
FF_KEY = "ff_gain"       # controller.load_ff.gain.<axis>, searched with --ff
LEAD = ("controller.load_ff.lead_s", (0.0, 0.3))   # the feed-forward's preview, searched with --ff


def _path(axis: str, key: str) -> str:
    if axis == "*":                       # an EXTRA key: the full path
        return key
    return f"controller.load_ff.gain.{axis}" if key == FF_KEY else f"controller.{axis}.{key}"


def decode(vec: list, names: list) -> dict:
    out = {}
    for v, (axis, key) in zip(vec, names):
        if key in LOG_KEYS:
            out[_path(axis, key)] = round(math.exp(v), 6)
        elif axis == "*":
            lo, hi = EXTRA[key]
            out[key] = round(min(max(v, lo), hi), 6)
        else:
            lo, hi = LIN_KEYS[key]
            out[_path(axis, key)] = round(min(max(v, lo), hi), 6)
    return out


def _step(axis: str, key: str) -> float:
    """Mutation scale per unit sigma: log keys in log space, the linear ones by their range."""
    if key in LOG_KEYS:
        return 1.0
    if axis == "*":
        lo, hi = EXTRA[key]
        return 0.3 * (hi - lo)
    return 0.1


def objective(args) -> tuple:
    base, gains, cells, chatter_limit, nominal_bound = args
    worst, rms, penalty, detail = 0.0, [], 0.0, []
    nominal_worst = 0.0
    for cell in cells:
        try:
            cfg = with_overrides(base, {**gains, **cell["overrides"]})
        except Exception as exc:  # a gain outside the schema range
            return 1e3, [str(exc)]
        r = run_cell(cfg, phase_s=cell["phase_s"])
        if not r["ran"] or r["final_state"] != DONE:
            return 1e3, [f"{cell['name']}: {r['reason']}"]
        worst = max(worst, r["max_abs_m"] * 100)
        if cell["name"].endswith("/nominal"):
            nominal_worst = max(nominal_worst, r["max_abs_m"] * 100)
        rms.append(r["rms_m"] * 100)
        penalty += sum(max(0.0, c - chatter_limit) for c in r["chatter"]) * 100
        detail.append(f"{cell['name']} {r['max_abs_m'] * 100:.2f}")
    if nominal_bound:        # the nominal plant held under a bound while the variants are minimised
        penalty += 20.0 * max(0.0, nominal_worst - nominal_bound)
    return worst + 0.5 * sum(rms) / len(rms) + penalty, detail


def _prepare(a):
    """The base configuration, the fixed overrides, the cells, the searched names and the start
    point; ConfigError / ValueError on a bad option, before any evaluation."""
    import yaml
    from drivers.config import named_set, number_list, output_path
    from drivers.errors import ConfigError
    output_path("--out", a.out)
    base = excavator_config.load(a.config)
    fixed = {k: yaml.safe_load(v) for k, v in (s.split("=", 1) for s in a.set)}
    base = with_overrides(base, fixed)
    if a.start:
        with open(a.start) as fh:
            base = with_overrides(base, json.load(fh)["gains"])
    cells = []
    variants = [""] + [v for v in a.variants.split(",") if v]
    phases = number_list("--phases", a.phases, "seconds")
    for inc in number_list("--inclines", a.inclines, "degrees"):
        for contact in (c == "contact" for c in a.contact.split(",")):
            for ph in phases:
                for var in variants:
                    ov = {"trajectory.incline_deg": inc, "ground.contact": contact}
                    ov.update(named_set("--variants", var, base["plant_variants"], "plant_variants"))
                    cells.append({"name": f"{inc:+.0f}{'c' if contact else ''}/{ph}/{var or 'nominal'}",
                                  "phase_s": ph, "overrides": ov})
    names = [(ax, k) for ax in AXES for k in LOG_KEYS + tuple(LIN_KEYS)
             if not (ax == "bucket" and k == "lag_comp") and (a.ff or k != FF_KEY)
             and k not in a.exclude.split(",")]
    if a.ff:
        EXTRA[LEAD[0]] = LEAD[1]
    for spec in a.search:
        path, _, rng_ = spec.partition("=")
        try:
            bounds = number_list("--search", rng_.replace(":", ","), "bounds")
        except ConfigError:
            bounds = ()
        if not path or len(bounds) != 2 or bounds[0] >= bounds[1]:
            raise ConfigError("--search", spec, "PATH=LO:HI with LO < HI (e.g. controller.boom.lam=1:20)")
        EXTRA[path] = bounds
    names += [("*", path) for path in EXTRA]
    c = base["controller"]

    def start_value(ax: str, k: str) -> float:
        if ax == "*":
            node = base
            for part in k.split("."):
                if not isinstance(node, dict) or part not in node:
                    raise ConfigError("--search", k, "an existing numeric configuration key")
                node = node[part]
            return float(node)
        if k in LOG_KEYS:
            return math.log(c[ax][k])
        return c["load_ff"]["gain"][ax] if k == FF_KEY else c[ax][k]
    x = [start_value(ax, k) for ax, k in names]
    return base, fixed, cells, names, x


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m rig.tune")
    ap.add_argument("--config", default=str(ROOT / "config" / "excavator.yaml"))
    ap.add_argument("--inclines", default="-30,0,30")
    ap.add_argument("--phases", default="0.002,0.007")
    ap.add_argument("--contact", default="free", help="free, contact or free,contact (the leveling task)")
    ap.add_argument("--variants", default="", help="comma-separated plant variant names to include")
    ap.add_argument("--set", type=override_arg, action="append", default=[], help="fixed override key=value (YAML value)")
    ap.add_argument("--evals", type=int, default=100)
    ap.add_argument("--sigma", type=float, default=0.15)
    ap.add_argument("--sigma-min", type=float, default=0.03, help="floor of the step size (keeps exploring)")
    ap.add_argument("--ff", action="store_true", help="also search the flow feed-forward share per axis "
                    "(controller.load_ff.gain) and its preview (controller.load_ff.lead_s); needs "
                    "controller.load_ff.mode=velocity")
    ap.add_argument("--search", action="append", default=[], metavar="PATH=LO:HI",
                    help="also search this configuration key linearly within [LO, HI]")
    ap.add_argument("--exclude", default="", help="comma-separated per-axis keys not to search (e.g. "
                    "pressure_damping, for the paper's laws without the terms beyond it)")
    ap.add_argument("--chatter-limit", type=float, default=0.02)
    ap.add_argument("--nominal-bound", type=float, default=0.0,
                    help="cm: penalise the nominal plant's worst cell above this (20 per cm), 0 = off")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--start", help="a previous --out file to start from")
    ap.add_argument("--out", default="logs/tune.json")
    a = ap.parse_args(argv)
    from drivers.errors import ConfigError
    try:
        base, fixed, cells, names, x = _prepare(a)
    except (ConfigError, ValueError, KeyError, OSError, TypeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    rng = random.Random(a.seed)
    sigma = a.sigma
    t0 = time.monotonic()
    with ProcessPoolExecutor(max_workers=2) as pool:
        best, detail = pool.submit(objective, (base, decode(x, names), cells, a.chatter_limit, a.nominal_bound)).result()
        print(f"start J={best:.3f} {detail}", flush=True)
        n = 1
        while n < a.evals:
            cands = []
            for _ in range(2):
                y = [xi + sigma * rng.gauss(0.0, 1.0) * _step(ax, k) for xi, (ax, k) in zip(x, names)]
                cands.append(y)
            results = list(pool.map(objective, [(base, decode(y, names), cells, a.chatter_limit, a.nominal_bound) for y in cands]))
            n += len(cands)
            j_best = min(range(len(cands)), key=lambda i: results[i][0])
            if results[j_best][0] < best:
                best, detail, x = results[j_best][0], results[j_best][1], cands[j_best]
                sigma *= 1.5
                print(f"[{n:4d} {time.monotonic() - t0:6.0f}s] J={best:.3f} sigma={sigma:.3f} {detail}", flush=True)
                with open(a.out, "w") as fh:
                    json.dump({"J": best, "detail": detail, "gains": decode(x, names), "fixed": fixed}, fh, indent=1)
            else:
                sigma *= 0.85
            sigma = min(max(sigma, a.sigma_min), 0.6)
    print(json.dumps({"J": best, "gains": decode(x, names)}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
