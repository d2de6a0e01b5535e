"""`firmware-py experiment aerial-collaborative`: the paper's three experiments in lockstep
(Wu, Wang et al. 2026, section 4), a Markdown table like Tables 3-4, plots like Figs. 4-6, and
with --json the IAE / ITAE / ISE (cm-based) per axis and vehicle."""
from __future__ import annotations

import json
import os
import sys
import time

from drivers import aerial_config
from drivers.errors import ConfigError
from drivers.config import cli_number, name_list, output_path, override_arg, parse_overrides
from rig.aerial import EXPERIMENTS, PAPER, change, run_experiments
from rig.cells import ROOT
from drivers.children import popen_child, run_child

AXES = ("Xe1", "Ye1", "Xe2", "Ye2")
SYNC = ("Xs1", "Ys1", "Xs2", "Ys2")


def summarise(results: dict) -> dict:
    out = {}
    for name, runs in results.items():
        entry = {"configurations": [{"label": r["label"], "clients": r["clients"], "diverged": r["diverged"],
                                     "max_abs_error_cm": r["max_abs_error_cm"], "seeds": r["seeds"],
                                     **{k: r["metrics"][k] for k in AXES}, **({k: r["metrics"][k] for k in SYNC} if name == "exp3" else {})}
                                    for r in runs]}
        a, b = runs[0]["metrics"], runs[1]["metrics"]
        keys = SYNC if name == "exp3" else AXES
        entry["change_second_vs_first"] = {k: {m: change(a[k][m], b[k][m]) for m in ("IAE", "ITAE", "ISE")} for k in keys}
        # the same change seed by seed (both configurations meet the same gusts and sensor errors)
        entry["change_per_seed"] = {k: {m: [change(x[k][m], y[k][m]) for x, y in zip(runs[0]["seed_metrics"], runs[1]["seed_metrics"])]
                                        for m in ("IAE", "ITAE", "ISE")} for k in keys}
        out[name] = entry
    return out


def markdown(summary: dict, wall_s: float) -> str:
    lines = ["# Collaborative aerial manipulators (lockstep)", "",
             "Trajectory x = 2cos(0.4t) - 2, y = 2sin(0.4t), 2 m altitude, yaw 0; 20 ms loop, L = 20 ms, phi = I, "
             "Table 2 gains; errors in cm, integrals over the run (IAE cm s, ITAE cm s^2, ISE cm^2 s).", ""]
    for name, e in summary.items():
        lines += [f"## {name}: " + " vs ".join(c["label"] for c in e["configurations"]), "", f"Paper: {PAPER[name]}", ""]
        # every diverged run is named above the table (inside it the note would break the rows)
        for c in e["configurations"]:
            if c["diverged"]:
                lines += [f"**{c['label']} diverged** (max error {c['max_abs_error_cm']:.0f} cm): the comparison "
                          "below involves an unstable run, not a result.", ""]
        lines += ["| configuration | axis | IAE | ITAE | ISE |", "|---|---|---:|---:|---:|"]
        keys = SYNC if name == "exp3" else AXES
        for c in e["configurations"]:
            for k in keys:
                lines.append(f"| {c['label']} | {k} | {c[k]['IAE']:.1f} | {c[k]['ITAE']:.1f} | {c[k]['ISE']:.1f} |")
        n_seeds = len(e["configurations"][0]["seeds"])
        lines += ["", f"Mean over {n_seeds} simulator seed{'s' if n_seeds > 1 else ''} "
                      f"({', '.join(map(str, e['configurations'][0]['seeds']))}); in brackets the range seed by seed.", "",
                  "| axis | IAE change | ITAE change | ISE change |", "|---|---:|---:|---:|"]
        for k, v in e["change_second_vs_first"].items():
            per = e["change_per_seed"][k]
            lines.append(f"| {k} | " + " | ".join(f"{v[m] * 100:+.1f} % [{min(per[m]) * 100:+.0f} … {max(per[m]) * 100:+.0f}]"
                                                 for m in ("IAE", "ITAE", "ISE")) + " |")
        lines.append("")
    n_cfg = sum(len(e["configurations"]) for e in summary.values())
    n_flights = sum(len(c["seeds"]) for e in summary.values() for c in e["configurations"])
    lines.append(f"{n_cfg} configurations, {n_flights} flights in {wall_s:.1f} s wall time; the plots show the first seed.")
    return "\n".join(lines) + "\n"


def plots(out_dir: str, results: dict) -> list:
    from firmware_py.plotting import FigureSink
    sink = FigureSink(out_dir)
    plt = sink.plt
    for fig_no, (name, runs) in zip((4, 5, 6), results.items()):
        fig, axes = plt.subplots(2, 2, figsize=(9, 5), sharex=True)
        for r, style in zip(runs, ("k-", "r-")):
            for i in range(2):
                for k, ax_name in enumerate(("X", "Y")):
                    ax = axes[k][i]
                    ax.plot(r["t_s"], [e[i][k] for e in r["errors_cm"]], style, lw=0.9, label=r["label"])
                    ax.set_title(f"{ax_name}e{i + 1}")
                    ax.set_ylabel("error (cm)")
                    ax.grid(alpha=0.3)
        axes[1][0].set_xlabel("time (s)")
        axes[1][1].set_xlabel("time (s)")
        axes[0][0].legend(fontsize=7)
        fig.suptitle(f"Fig. {fig_no}-style: {name}")
        sink.save(fig, f"fig{fig_no}_{name}.png")
    return sink.written


def main(argv: list[str]) -> int:
    import argparse
    ap = argparse.ArgumentParser(prog="firmware-py experiment aerial-collaborative")
    ap.add_argument("--config", default=str(ROOT / "config" / "aerial.yaml"))
    ap.add_argument("--experiments", default="exp1,exp2,exp3")
    ap.add_argument("--duration", type=cli_number("seconds", 0.0), default=40.0, help="seconds of the trajectory per run")
    ap.add_argument("--seeds", type=int, default=5,
                    help="fly each configuration with this many simulator seeds (the configured one and the "
                         "following), report the mean (lockstep only)")
    ap.add_argument("--out", default=None)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--hil", action="store_true")
    ap.add_argument("--set", type=override_arg, action="append", default=[], metavar="KEY=VALUE",
                    help="override a config key for every run (with --hil: in both processes), "
                         "e.g. controller.attitude_lead_s=from_vehicle")
    a = ap.parse_args(argv)
    out = a.out or str(ROOT / "logs" / "experiments" / time.strftime("aerial-%Y%m%d-%H%M%S"))
    try:
        cfg = aerial_config.load_with(a.config, parse_overrides(a.set))
        names = name_list("--experiments", a.experiments, EXPERIMENTS)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if a.seeds < 1:
        print(f"error: --seeds {a.seeds}: expected 1 or more", file=sys.stderr)
        return 2
    if a.hil:
        return _hil(a, cfg, names)
    try:
        output_path("--out", out, folder=True)      # last: a refused option leaves no empty folder
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    t0 = time.monotonic()
    results = run_experiments(cfg, names, a.duration, a.seeds)
    wall = time.monotonic() - t0
    summary = summarise(results)
    with open(os.path.join(out, "results.json"), "w") as fh:
        json.dump({"summary": summary, "runs": results}, fh)
    md = markdown(summary, wall)
    figs = plots(out, results)
    with open(os.path.join(out, "report.md"), "w") as fh:
        fh.write(md + "\n" + "\n".join(f"![{f}]({f})" for f in figs) + "\n")
    if a.json:
        print(json.dumps(summary, indent=1))
    else:
        print(md)
        print(f"report: {out}")
    return 0


def hil_run(config: str, label: str, law: str, dcc: bool, swing: bool, duration_s: float, extra_sets=()) -> dict:
    """One configuration as two real processes on loopback UDP: sim-hil multicopter and firmware-py run."""
    import signal
    import subprocess
    bindir = os.path.dirname(sys.executable)
    sets = []
    for kv in (f"airframe.arm.swing={'true' if swing else 'false'}", *extra_sets):
        sets += ["--set", kv]
    sim = popen_child([os.path.join(bindir, "sim-hil"), "multicopter", "--config", config, *sets],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        if sim.stdout.readline().strip() != "READY":
            raise RuntimeError("the simulator did not start")
        cmd = [os.path.join(bindir, "firmware-py"), "run", "--config", config, "--law", law, "--duration", str(duration_s),
               *[x for kv in extra_sets for x in ("--set", kv)]]
        if not dcc:
            cmd.append("--no-dcc")
        fw = run_child(cmd, capture_output=True, text=True, timeout=duration_s + 90)
    finally:
        sim.send_signal(signal.SIGTERM)
        sim_out, _ = sim.communicate(timeout=30)
    summary = json.loads(fw.stdout.strip().splitlines()[-1])
    # the simulator's own summary (its timing: ticks it ran late or missed; its links' counters)
    lines = (sim_out or "").strip().splitlines()
    try:
        sim_summary = json.loads(lines[-1]) if lines else None
    except ValueError:
        sim_summary = None
    return {"label": label, "mode": "hil", "rc": fw.returncode, **summary, "sim": sim_summary}


def _hil(a, cfg, names) -> int:
    """Each configuration over the bus, beside its lockstep twin (rig.aerial.lockstep_twin): IAE
    per axis, the ratio HIL / lockstep per axis and of the four axes' total."""
    from rig.aerial import lockstep_twin
    rows = []
    for n in names:
        for label, law, dcc, swing in EXPERIMENTS[n]:
            r = {"experiment": n, **hil_run(a.config, label, law, dcc, swing, a.duration, a.set)}
            twin = lockstep_twin(cfg, law, dcc, swing, a.duration)["metrics"]
            r["lockstep_twin"] = {k: twin[k] for k in AXES}
            r["hil_over_lockstep_IAE"] = {k: r["metrics"][k]["IAE"] / twin[k]["IAE"] for k in AXES}
            r["hil_over_lockstep_IAE"]["total"] = (sum(r["metrics"][k]["IAE"] for k in AXES)
                                                   / sum(twin[k]["IAE"] for k in AXES))
            rows.append(r)
    print(json.dumps(rows, indent=1) if a.json else "\n".join(
        f"{r['experiment']} {r['label']}: " + ", ".join(
            f"{k} IAE {r['metrics'][k]['IAE']:.1f} (lockstep {r['lockstep_twin'][k]['IAE']:.1f}, "
            f"{r['hil_over_lockstep_IAE'][k]:.2f}x)" for k in AXES) + f"; total {r['hil_over_lockstep_IAE']['total']:.2f}x"
        for r in rows))
    return 0 if all(r["rc"] == 0 for r in rows) else 1
