"""`firmware-py experiment excavator-straight-line`: the paper's experiment grid in lockstep.

Grid: {TDC, TDCSA-PDSS, TDCSA-ISS} x {-30, 0, +30 deg} x {free space, ground contact}, every
cell with the same gains (the paper's protocol: same desired error dynamics, same switching
gain), optionally on a named plant variant and under a named protocol (`protocols:` in the
YAML: another set of controller settings for all three laws, e.g. the paper's compensators
alone).  Cells run in worker processes (one per core); the report folder gets results.json,
report.md and the paper-style figures.
"""
from __future__ import annotations

import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed

from drivers import excavator_config
from drivers.config import name_list, named_set, number_list, output_path, set_path
from rig.cells import ROOT, run_cell, with_overrides

LAWS = ("tdc", "tdcsa_pdss", "tdcsa_iss")
LAW_LABEL = {"tdc": "TDC", "tdcsa_pdss": "TDCSA-PDSS", "tdcsa_iss": "TDCSA-ISS"}
INCLINES = (-30.0, 0.0, 30.0)

# Lee & Chang (2002), section 4.3: what the paper reports for each controller (max |vertical error|)
PAPER = {
    ("tdc", -30.0, False): "within ±3 cm", ("tdc", 0.0, False): "(Fig. 12)", ("tdc", 30.0, False): "up to ±6 cm",
    ("tdcsa_pdss", -30.0, False): "over ±4 cm", ("tdcsa_pdss", 0.0, False): "over ±4 cm",
    ("tdcsa_pdss", 30.0, False): "over ±4 cm",
    ("tdcsa_iss", -30.0, False): "within ±4 cm", ("tdcsa_iss", 0.0, False): "within ±4 cm",
    ("tdcsa_iss", 30.0, False): "within ±4 cm",
    ("tdcsa_iss", -30.0, True): "mostly within ±4 cm", ("tdcsa_iss", 0.0, True): "mostly within ±4 cm",
    ("tdcsa_iss", 30.0, True): "mostly within ±4 cm",
}


def cell_overrides(law: str, incline_deg: float, contact: bool, variant: dict) -> dict:
    return {"controller.law": law, "trajectory.incline_deg": incline_deg, "ground.contact": contact, **variant}


def _run(args) -> dict:
    base, law, inc, contact, variant_name, phase_s, protocol = args
    cfg = with_overrides(base, cell_overrides(law, inc, contact, base["plant_variants"].get(variant_name, {})))
    t0 = time.perf_counter()
    r = run_cell(cfg, phase_s=phase_s, keep_series=True)
    return {"controller": law, "incline_deg": inc, "contact": contact, "plant_variant": variant_name or "nominal",
            "protocol": protocol or "configured",
            "max_abs_vertical_error_m": r["max_abs_m"], "mean_vertical_error_m": r["mean_m"],
            "rms_vertical_error_m": r["rms_m"], "mean_abs_vertical_error_m": r["mean_abs_m"],
            "final_state": r["final_state"], "reason": r["reason"], "chatter": r.get("chatter"),
            "wall_s": time.perf_counter() - t0, "t_s": r.get("t_s", []), "vertical_error_m": r.get("vertical_error_m", [])}


def _bar(done: int, total: int, t0: float, stream) -> None:
    if not stream.isatty() and done not in (total,) and done % 3:
        return
    n = 30
    k = n * done // total
    stream.write(f"\r[{'#' * k}{'.' * (n - k)}] {done}/{total} cells  {time.monotonic() - t0:5.1f} s")
    if done == total:
        stream.write("\n")
    stream.flush()


def with_protocol(base: dict, protocol: str) -> dict:
    """The configuration under a named protocol (its controller overrides applied); "" leaves
    the configured controller as it is."""
    if not protocol:
        return base
    return with_overrides(base, named_set("--protocol", protocol, base["protocols"], "protocols"))


def run_grid(base: dict, laws=LAWS, inclines=INCLINES, contacts=(False, True), variant: str = "",
             phase_s: float = 0.005, workers: int | None = None, progress=sys.stderr, protocol: str = "") -> list:
    base = with_protocol(base, protocol)
    jobs = [(base, law, inc, c, variant, phase_s, protocol) for law in laws for c in contacts for inc in inclines]
    workers = workers or min(len(jobs), os.cpu_count() or 1)
    results = []
    t0 = time.monotonic()
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futs = [pool.submit(_run, j) for j in jobs]
        for i, f in enumerate(as_completed(futs), 1):
            results.append(f.result())
            if progress is not None:
                _bar(i, len(jobs), t0, progress)
    order = {(law, c, inc): i for i, (_, law, inc, c, *_) in enumerate(jobs)}
    results.sort(key=lambda r: order[(r["controller"], r["contact"], r["incline_deg"])])
    return results


def summary_rows(results: list) -> list:
    """The JSON rows the issue names (no time series)."""
    keys = ("controller", "incline_deg", "contact", "plant_variant", "protocol", "max_abs_vertical_error_m",
            "mean_vertical_error_m", "rms_vertical_error_m", "final_state", "reason")
    return [{k: r[k] for k in keys} for r in results]


def main(argv: list[str]) -> int:
    import argparse
    ap = argparse.ArgumentParser(prog="firmware-py experiment excavator-straight-line",
                                 description="the paper's straight-line grid in lockstep (or one cell over the bus)")
    ap.add_argument("--config", default=str(ROOT / "config" / "excavator.yaml"))
    ap.add_argument("--out", default=None, help="report folder (default logs/experiments/straight-line-<time>)")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument("--plant-variant", default="", help="a name under plant_variants in the config")
    ap.add_argument("--protocol", default="", help="a name under protocols in the config: other controller "
                    "settings for all three laws (default: the configured ones)")
    ap.add_argument("--controllers", default=",".join(LAWS))
    ap.add_argument("--inclines", default=",".join(str(i) for i in INCLINES))
    ap.add_argument("--contact", choices=("both", "free", "contact"), default="both")
    ap.add_argument("--phase-s", type=float, default=0.005, help="controller timer phase after the sensor frames")
    ap.add_argument("--hil", action="store_true", help="run one cell in real time over the bus (two processes)")
    ap.add_argument("--no-plots", action="store_true")
    a = ap.parse_args(argv)
    from drivers.errors import ConfigError
    try:
        base = excavator_config.load(a.config)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = a.out or str(ROOT / "logs" / "experiments" / time.strftime("straight-line-%Y%m%d-%H%M%S"))
    try:
        named_set("--plant-variant", a.plant_variant, base["plant_variants"], "plant_variants")
        named_set("--protocol", a.protocol, base["protocols"], "protocols")
        laws = name_list("--controllers", a.controllers, LAWS)
        inclines = number_list("--inclines", a.inclines, "degrees")
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    contacts = {"both": (False, True), "free": (False,), "contact": (True,)}[a.contact]
    period_s = base["controller"]["period_s"]
    if not 0.0 <= a.phase_s < period_s:     # a phase is within one period; 5 s would start the loop late
        print(f"error: --phase-s {a.phase_s:g}: expected seconds in [0, {period_s:g}) (controller.period_s)",
              file=sys.stderr)
        return 2
    try:
        for inc in inclines:    # refused here with the key and range, before any cell starts
            excavator_config.check(set_path(base, "trajectory.incline_deg", inc))
    except ConfigError as exc:
        print(f"error: --inclines: {exc}", file=sys.stderr)
        return 2
    if a.hil:
        return _hil_cell(a, base, laws, inclines, contacts)
    try:
        output_path("--out", out, folder=True)      # last: a refused option leaves no empty folder
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    t0 = time.monotonic()
    results = run_grid(base, laws, inclines, contacts, a.plant_variant, a.phase_s,
                       progress=None if a.json else sys.stderr, protocol=a.protocol)
    wall = time.monotonic() - t0
    from rig.report import write_report
    write_report(out, results, base, a.plant_variant, wall, plots=not a.no_plots, protocol=a.protocol)
    if a.json:
        print(json.dumps(summary_rows(results), indent=1))
    else:
        print(open(os.path.join(out, "report.md")).read())
        print(f"report: {out}")
    return 0


def _hil_cell(a, base, laws, inclines, contacts) -> int:
    if len(laws) * len(inclines) * len(contacts) != 1:
        print("error: --hil runs one cell: give one --controllers, one --inclines and --contact free|contact",
              file=sys.stderr)
        return 2
    from firmware_py.demo import run_demo
    ov = {**(base["protocols"][a.protocol] if a.protocol else {}),
          **cell_overrides(laws[0], inclines[0], contacts[0], base["plant_variants"].get(a.plant_variant, {}))}
    sets = [f"{k}={json.dumps(v)}" for k, v in ov.items()]
    rc, r = run_demo(a.config, sets, quiet=a.json)
    m = r["metrics"].get("tip_error_truth", {})
    row = {"controller": laws[0], "incline_deg": inclines[0], "contact": contacts[0],
           "plant_variant": a.plant_variant or "nominal", "protocol": a.protocol or "configured", "mode": "hil",
           "max_abs_vertical_error_m": m.get("max_abs_m"), "mean_vertical_error_m": m.get("mean_m"),
           "rms_vertical_error_m": m.get("rms_m"), "final_state": r["firmware"]["final_state"],
           "firmware_log": r["firmware"]["log"], "sim_log": r["sim"]["log"]}
    print(json.dumps([row], indent=1))
    return rc
