"""`firmware-py experiment excavator-compensation`: paper 003's experiment on our rig, in lockstep.

1. Identify the gravity groups from static no-load poses (firmware-py identify's procedure),
   the controller seeing only the bus.
2. Fly the digging pass (Fig. 5) twice with the same baseline controller — per-axis PID on the
   piston errors with the dead-zone step and the pump-map velocity feed-forward (paper 003 names
   no controller; this is the conventional one) — once as it is ("before") and once with the
   load feed-forward from the identified gravity, inertia and centripetal terms ("after",
   firmware_py/control/load_ff.py).
3. Joint-angle errors against the plan and the teeth's spatial error, from the simulator's
   ground truth; the reductions beside the paper's (boom mean -69.72 %, arm max -58.44 %,
   bucket max -51.05 %, tooth-tip max -57.42 %).
4. The straight line of paper 000 with TDCSA-ISS, alone and with the identified feed-forward, on
   the three inclines: does it tighten the band?
The swing is not actuated on this rig (its brake holds it), so the swing plan is not tracked.
"""
from __future__ import annotations

import json
import math
import os
import sys
import time

from drivers import excavator_config
from drivers.geometry import FrontGeometry
from firmware_py.core import ControllerCore
from firmware_py.excavator import RUN
from firmware_py.ident.gravity import NAMES, IdentificationError
from firmware_py.trajectory.digging import DiggingPass
from rig.cells import DBC, ROOT, run_cell, with_overrides
from rig.identify import collect_lockstep, estimate, pose_sequence, report
from sim_hil.lockstep import run_lockstep

PAPER = {"boom_mean_error": 0.6972, "arm_max_error": 0.5844, "bucket_max_error": 0.5105, "tip_max_error": 0.5742}
JOINTS = ("boom", "arm", "bucket")
# the digging baseline: PID with the plain valve map (share 1 on every axis), whatever share the
# straight line's gains use; "after" adds mode model and the identified groups
BASELINE = {"controller.law": "pid", "controller.load_ff.mode": "velocity",
            "controller.load_ff.gain": {"boom": 1.0, "arm": 1.0, "bucket": 1.0}}


def identify_groups(cfg: dict) -> dict:
    rows = collect_lockstep(cfg, pose_sequence(cfg))
    est = estimate(cfg, rows)
    return report(cfg, est, cfg)


def dig_run(cfg: dict, phase_s: float = 0.005) -> dict:
    """One digging pass in lockstep: per-sample plan and truth over the RUN window."""
    geo = FrontGeometry.from_config(cfg["machine"])
    dig = DiggingPass(geo, cfg["digging"]["waypoints"])
    res = run_lockstep(cfg, str(DBC), lambda bus, codec: ControllerCore(cfg, bus, codec, reference=dig),
                       max_s=dig.duration_s + cfg["trajectory"]["hold_after_s"] + 5.0, phase_s=phase_s)
    app = res["node"].app
    k_run = next((k for k, s, _ in app.transitions if s == RUN), None)
    if k_run is None:
        raise RuntimeError(f"the digging pass never started: {app.reason}")
    t0 = phase_s + (k_run - 1) * app.period_s
    t, err_deg, tip_err, q_true, q_plan = [], [], [], [], []
    for g in res["truth"]:
        tr = g["t_s"] - t0
        if 0.0 <= tr <= dig.duration_s:
            plan = dig.joints(tr)
            q = g["joint_angle_rad"]
            t.append(tr)
            q_true.append([math.degrees(v) for v in q])
            q_plan.append([math.degrees(v) for v in plan])
            err_deg.append([math.degrees(q[j] - plan[j]) for j in range(3)])
            tip_err.append(dig.tracking_error_m(tr, g["tip_x_m"], g["tip_y_m"]))
    return {"final_state": app.state, "reason": app.reason, "t_s": t, "error_deg": err_deg, "tip_error_m": tip_err,
            "q_true_deg": q_true, "q_plan_deg": q_plan}


def metrics(r: dict) -> dict:
    e = r["error_deg"]
    return {"boom_mean_error": sum(abs(x[0]) for x in e) / len(e), "arm_max_error": max(abs(x[1]) for x in e),
            "bucket_max_error": max(abs(x[2]) for x in e), "tip_max_error": max(r["tip_error_m"]),
            "boom_max_error": max(abs(x[0]) for x in e), "arm_mean_error": sum(abs(x[1]) for x in e) / len(e),
            "bucket_mean_error": sum(abs(x[2]) for x in e) / len(e),
            "tip_mean_error": sum(r["tip_error_m"]) / len(r["tip_error_m"])}


def machine_config(cfg: dict, machine: str) -> dict:
    """cfg as the named machine (the config's `machines`: the plant and the controller's valve
    datasheet changed together); "" is the configured machine."""
    if not machine:
        return cfg
    from drivers.config import named_set
    return with_overrides(cfg, named_set("--machine", machine, cfg["machines"], "machines"))


def run_experiment(cfg: dict, inclines=(-30.0, 0.0, 30.0), machine: str = "") -> dict:
    cfg = machine_config(cfg, machine)
    ident = identify_groups(cfg)
    groups = {n: ident["identified"][n]["value"] for n in NAMES}
    base = BASELINE
    before = dig_run(with_overrides(cfg, base))
    after = dig_run(with_overrides(cfg, {**base, "controller.load_ff.mode": "model",
                                         "controller.load_ff.gravity_groups": groups}))
    mb, ma = metrics(before), metrics(after)
    reduction = {k: (mb[k] - ma[k]) / mb[k] if mb[k] else float("nan") for k in mb}
    extra = {}
    if cfg["controller"]["load_ff"]["open_centre"]["enabled"]:
        # the same machine with the conventional pump map, which knows neither the bypass nor the
        # load: how much of the change is the valve map's and how much the load's
        pm = metrics(dig_run(with_overrides(cfg, {**base, "controller.load_ff.open_centre.enabled": False})))
        extra = {"before_pump_map": pm,
                 "reduction_vs_pump_map": {k: (pm[k] - ma[k]) / pm[k] if pm[k] else float("nan") for k in PAPER}}
    line = []
    for inc in inclines:
        row = {"incline_deg": inc}
        model = {"controller.load_ff.mode": "model", "controller.load_ff.gravity_groups": groups}
        # the straight line's feed-forward shares were found with the pump map; the model's map is
        # also flown fed forward whole (share 1 on every axis), as the digging baseline is
        for tag, ov in (("tdcsa_iss", {}), ("tdcsa_iss_plus_ff", model),
                        ("tdcsa_iss_plus_ff_share1", {**model, "controller.load_ff.gain": {"boom": 1.0, "arm": 1.0, "bucket": 1.0}})):
            r = run_cell(with_overrides(cfg, {"trajectory.incline_deg": inc, **ov}))
            row[tag] = {"max_abs_cm": r["max_abs_m"] * 100, "mean_cm": r["mean_m"] * 100, "final_state": r["final_state"]}
        line.append(row)
    valve_map = "open-centre valve map at zero load" if cfg["controller"]["load_ff"]["open_centre"]["enabled"] else "pump-map"
    return {"machine": machine or "configured", "identified": ident["identified"], "condition_number": ident["condition_number"],
            "baseline": f"PID on piston errors + dead-zone step + {valve_map} velocity feed-forward", **extra,
            "before": mb, "after": ma, "reduction": {k: reduction[k] for k in PAPER},
            "reduction_all": reduction, "paper_reduction": PAPER, "series": {"before": before, "after": after},
            "straight_line": line}


def write_report(out: str, r: dict) -> list:
    from firmware_py.plotting import FigureSink
    sink = FigureSink(out)
    plt, save = sink.plt, sink.save
    b, a = r["series"]["before"], r["series"]["after"]
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for j, ax in enumerate(axes):
        ax.plot(b["t_s"], [q[j] for q in b["q_plan_deg"]], "k--", lw=1, label="target")
        ax.plot(b["t_s"], [q[j] for q in b["q_true_deg"]], "C3", lw=1, label="before compensation")
        ax.plot(a["t_s"], [q[j] for q in a["q_true_deg"]], "C0", lw=1, label="after compensation")
        ax.set_ylabel(f"{JOINTS[j]} angle (deg)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title("Fig. 7-style: joint tracking on the digging pass (swing not actuated here)")
    axes[-1].set_xlabel("time (s)")
    save(fig, "fig7_joint_tracking.png")
    fig, ax = plt.subplots(figsize=(8, 3.2))
    ax.plot(b["t_s"], [e * 1000 for e in b["tip_error_m"]], "C3", lw=1, label="before compensation")
    ax.plot(a["t_s"], [e * 1000 for e in a["tip_error_m"]], "C0", lw=1, label="after compensation")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("teeth spatial error (mm)")
    ax.set_title("Fig. 8-style: tooth-tip spatial error")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    save(fig, "fig8_tip_error.png")
    fig, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    for j, ax in enumerate(axes):
        ax.plot(b["t_s"], [e[j] for e in b["error_deg"]], "C3", lw=1, label="before")
        ax.plot(a["t_s"], [e[j] for e in a["error_deg"]], "C0", lw=1, label="after")
        ax.set_ylabel(f"{JOINTS[j]} error (deg)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time (s)")
    save(fig, "joint_errors.png")
    units = {"boom_mean_error": "deg", "arm_max_error": "deg", "bucket_max_error": "deg", "tip_max_error": "m"}
    lines = ["# Online identification and compensation (paper 003) on the HIL rig, lockstep", "",
             f"Machine: {r['machine']}.", "",
             f"Baseline (same before and after): {r['baseline']}.  After: plus the load feed-forward from the",
             "identified gravity groups with the inertia and centripetal terms (Eqs. 5, 7-9).", "",
             "## Identified gravity groups", "", "| group | identified | std err | true | error |", "|---|---:|---:|---:|---:|"]
    for n, v in r["identified"].items():
        lines.append(f"| {n} | {v['value']:.1f} | {v['std_error']:.1f} | {v['true_value']:.1f} | {v['rel_error'] * 100:.2f} % |")
    lines += ["", f"condition number {r['condition_number']:.0f}", "",
              "## Digging pass: before and after", "", "| figure | before | after | reduction | paper |", "|---|---:|---:|---:|---:|"]
    for k, unit in units.items():
        scale = 1000 if unit == "m" else 1
        u = "mm" if unit == "m" else unit
        lines.append(f"| {k.replace('_', ' ')} | {r['before'][k] * scale:.3f} {u} | {r['after'][k] * scale:.3f} {u} | "
                     f"{r['reduction'][k] * 100:+.2f} % | {PAPER[k] * 100:.2f} % |")
    met = [k for k in units if r["reduction"][k] >= PAPER[k]]
    why = ("  With the bypass shut past the overlap, the speed of a resisting load is set by the positive-flow "
           "pumps whatever the load; only an overrunning load changes the opening the speed needs, and the "
           "baseline's largest errors are not of that kind (docs/excavator-experiments.md, Compensation).") if "before_pump_map" not in r else ""
    lines += ["", f"**Paper's reductions reached: {len(met)} of 4** ({', '.join(met) or 'none'})." + ("" if len(met) == 4 else why)]
    if "before_pump_map" in r:
        lines += ["", "Against the conventional pump map (which knows neither the bypass nor the load) as the before:", "",
                  "| figure | pump map | after | reduction | paper |", "|---|---:|---:|---:|---:|"]
        for k, unit in units.items():
            scale, u = (1000, "mm") if unit == "m" else (1, unit)
            lines.append(f"| {k.replace('_', ' ')} | {r['before_pump_map'][k] * scale:.3f} {u} | {r['after'][k] * scale:.3f} {u} | "
                         f"{r['reduction_vs_pump_map'][k] * 100:+.2f} % | {PAPER[k] * 100:.2f} % |")
    lines += ["", "## Straight line (paper 000), TDCSA-ISS with and without the identified feed-forward", "",
              "Maximum vertical error (cm). The straight line's feed-forward shares were found with the pump map;",
              "the identified model's map is flown with them and fed forward whole (share 1).", "",
              "| incline | TDCSA-ISS | + feed-forward, the line's shares | + feed-forward, share 1 |", "|---:|---:|---:|---:|"]
    for row in r["straight_line"]:
        lines.append(f"| {row['incline_deg']:+.0f}° | {row['tdcsa_iss']['max_abs_cm']:.2f} | "
                     f"{row['tdcsa_iss_plus_ff']['max_abs_cm']:.2f} | {row['tdcsa_iss_plus_ff_share1']['max_abs_cm']:.2f} |")
    lines += ["", *[f"![{f}]({f})" for f in sink.written]]
    with open(os.path.join(out, "report.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    return sink.written


def main(argv: list[str]) -> int:
    import argparse
    ap = argparse.ArgumentParser(prog="firmware-py experiment excavator-compensation",
                                 description="paper 003: identify gravity, then the digging pass before/after compensation")
    ap.add_argument("--config", default=str(ROOT / "config" / "excavator.yaml"))
    ap.add_argument("--out", default=None, help="report folder (default logs/experiments/compensation-<time>)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--machine", default="", help="a name under machines in the config (default: the configured machine)")
    a = ap.parse_args(argv)
    from drivers.errors import ConfigError
    out = a.out or str(ROOT / "logs" / "experiments" / time.strftime("compensation-%Y%m%d-%H%M%S"))
    try:
        from drivers.config import output_path
        cfg = excavator_config.load(a.config)
        machine_config(cfg, a.machine)          # an unknown machine refused before the folder is made
        output_path("--out", out, folder=True)
        t0 = time.monotonic()
        r = run_experiment(cfg, machine=a.machine)
    except (ConfigError, IdentificationError, RuntimeError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    r["wall_s"] = time.monotonic() - t0
    if not a.no_plots:
        write_report(out, r)
    series = r.pop("series")
    with open(os.path.join(out, "results.json"), "w") as fh:
        json.dump({**r, "series": series}, fh)
    if a.json:
        print(json.dumps({k: r[k] for k in ("machine", "identified", "reduction", "before", "after", "baseline", "straight_line",
                                            "paper_reduction", "wall_s", "before_pump_map", "reduction_vs_pump_map") if k in r},
                         indent=1))
    else:
        print(open(os.path.join(out, "report.md")).read() if not a.no_plots else json.dumps(r["reduction"]))
        print(f"report: {out} ({r['wall_s']:.0f} s)")
    return 0
