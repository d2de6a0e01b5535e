"""`firmware-py report logs/<run>_firmware_*.mcap --out <dir>`: look at an excavator run without
writing code — PNG plots and a Markdown summary from the controller's log (and the simulator's,
found beside it by run time, for ground truth and chamber pressures).  Matplotlib, headless."""
from __future__ import annotations

import glob
import json
import math
import os
import sys

from drivers.geometry import FrontGeometry
from drivers.mcap_read import read_mcap
from firmware_py.analysis import hil_summary, run_window_ns, sample_delivery
from firmware_py.plotting import FigureSink, state_timeline
from firmware_py.trajectory.straight_line import StraightLine

JOINTS = ("boom", "arm", "bucket")
COILS = ("boom up", "boom down", "arm in", "arm out", "bucket curl", "bucket dump")
CHAMBERS = ("boom head", "boom rod", "arm head", "arm rod", "bucket head", "bucket rod", "pump 1", "pump 2")


def _sim_log_for(fw_path: str) -> str | None:
    """The simulator log of the same run: in the same folder, started within 5 s before it."""
    base = os.path.basename(fw_path)
    stamp = base.split("_")[0]
    cands = sorted(glob.glob(os.path.join(os.path.dirname(fw_path) or ".", "*_sim_*.mcap")))
    best = None
    for c in cands:
        s = os.path.basename(c).split("_")[0]
        if s <= stamp:
            best = c
    return best


def write_report(fw_path: str, out_dir: str, sim_path: str | None = None) -> dict:
    from drivers.config import output_path
    fw = read_mcap(fw_path)
    aerial = "/aerial/tracking" in fw.topics
    meta = fw.metadata.get("config")
    if not aerial and (not meta or "resolved" not in meta):
        raise ValueError("no recorded configuration (metadata 'config'); is this a controller log "
                         "(logs/*_firmware_*.mcap)?")
    output_path("--out", out_dir, folder=True)      # only once the log is known to be one
    if aerial:
        from firmware_py.aerial.report import write_aerial_report
        return write_aerial_report(fw, fw_path, out_dir)
    sink = FigureSink(out_dir)
    plt, save, figs = sink.plt, sink.save, sink.written
    cfg = json.loads(meta["resolved"]) if isinstance(meta["resolved"], str) else meta["resolved"]
    sim_path = sim_path or _sim_log_for(fw_path)
    sim = read_mcap(sim_path) if sim_path else None
    # the cycles that ran the law; a valves-neutral hold (identification poses) logs only its time
    ctl = [r for _, r in fw.topic("/ctrl/control") if not r.get("neutral")]
    cmds = fw.topic("/ctrl/command")
    timing = [r for _, r in fw.topic("/ctrl/timing")]
    states = [(t, r) for t, r in fw.topic("/ctrl/state")]

    if ctl:
        t = [r["t_run_s"] for r in ctl]
        fig, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
        for j, ax in enumerate(axes):
            ax.plot(t, [r["l_ref_m"][j] * 1000 for r in ctl], "k--", lw=1, label="reference")
            ax.plot(t, [r["l_m"][j] * 1000 for r in ctl], "C0", lw=1, label="measured")
            ax.set_ylabel(f"{JOINTS[j]} piston (mm)")
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=8)
        axes[-1].set_xlabel("time in RUN (s)")
        save(fig, "joints_reference_vs_actual.png")
        line = StraightLine(FrontGeometry.from_config(cfg["machine"]), cfg["trajectory"])
        fig, ax = plt.subplots(figsize=(8, 4))
        ax.plot([r["tip_ref_m"][0] for r in ctl], [r["tip_ref_m"][1] for r in ctl], "k--", lw=1, label="target line")
        ax.plot([r["tip_meas_m"][0] for r in ctl], [r["tip_meas_m"][1] for r in ctl], "C0", lw=1, label="measured tip")
        if sim is not None:
            gt = [r for _, r in sim.topic("/sim/ground_truth")]
            ax.plot([g["tip_x_m"] for g in gt], [g["tip_y_m"] for g in gt], "C1", lw=0.8, alpha=0.7, label="true tip")
        ax.set_xlabel("x (m, from the boom foot)")
        ax.set_ylabel("y (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        save(fig, "tip_path.png")
        fig, ax = plt.subplots(figsize=(8, 3))
        ax.axhspan(-4, 4, color="0.93", label="the paper's ±4 cm")
        ax.plot(t, [line.vertical_error_m(*r["tip_meas_m"]) * 100 for r in ctl], "C0", lw=1, label="as the controller measured")
        window = run_window_ns(states, cfg["trajectory"]["duration_s"])
        if sim is not None and window is not None:
            gt = [(tl, g) for tl, g in sim.topic("/sim/ground_truth") if window[0] <= tl <= window[0] + (t[-1] + 1) * 1e9]
            ax.plot([(tl - window[0]) / 1e9 for tl, _ in gt],
                    [line.vertical_error_m(g["tip_x_m"], g["tip_y_m"]) * 100 for _, g in gt], "C1", lw=0.8, label="true")
        # the summary's figures cover the line only; what follows is the hold before DONE
        ax.axvline(cfg["trajectory"]["duration_s"], color="0.4", lw=0.8, ls=":", label="end of the line")
        ax.set_xlabel("time in RUN (s)")
        ax.set_ylabel("vertical error (cm)")
        ax.legend(fontsize=7, loc="lower left")
        ax.grid(alpha=0.3)
        save(fig, "vertical_error.png")
    if cmds:
        t0 = cmds[0][0]
        fig, ax = plt.subplots(figsize=(8, 3.5))
        for c in range(6):
            ax.plot([(t - t0) / 1e9 for t, _ in cmds], [r["currents_ma"][c] for _, r in cmds], lw=0.8, label=COILS[c])
        ax.set_xlabel("time (s)")
        ax.set_ylabel("EPPR current (mA)")
        ax.legend(fontsize=7, ncol=3)
        ax.grid(alpha=0.3)
        save(fig, "eppr_currents.png")
        inputs = fw.topic("/ctrl/inputs")
        fig, ax = plt.subplots(figsize=(8, 3.5))
        for c in range(8):
            ax.plot([(t - t0) / 1e9 for t, _ in inputs],
                    [(r["pressure_pa"][c] or math.nan) / 1e5 for _, r in inputs], lw=0.8, label=CHAMBERS[c])
        ax.set_xlabel("time (s)")
        ax.set_ylabel("pressure (bar, as the controller read it)")
        ax.legend(fontsize=7, ncol=4)
        ax.grid(alpha=0.3)
        save(fig, "pressures.png")
    if timing:
        fig, ax = plt.subplots(figsize=(8, 3))
        ax.hist([r["wake_latency_us"] for r in timing], bins=80, log=True)
        ax.set_xlabel("wake latency (us)")
        ax.set_ylabel("cycles")
        save(fig, "wake_latency_histogram.png")
    if states and cmds:
        t0 = cmds[0][0]
        fig, ax = plt.subplots(figsize=(8, 2.0))
        ends = [t for t, _ in states[1:]] + [cmds[-1][0]]
        spans = [((t - t0) / 1e9, (t_end - t0) / 1e9, r["name"]) for (t, r), t_end in zip(states, ends)]
        state_timeline(plt, ax, [("controller", spans)],
                       {"BOOT": "0.7", "WAIT_SENSORS": "C8", "READY": "C1", "RUN": "C2", "DONE": "C0",
                        "STOPPING": "C4", "FAULT": "C3"})
        ax.set_xlabel("time (s)")
        save(fig, "state_timeline.png")
    summary = hil_summary(fw_path, sim_path) if sim_path else {}
    m = summary.get("tip_error_truth", {})
    fs = fw.metadata.get("run_summary", {})
    lines = [f"# Run report: {os.path.basename(fw_path)}", "",
             f"- simulator log: {sim_path or 'not found'}",
             f"- final state: {states[-1][1]['name'] if states else '?'} ({states[-1][1]['reason'] if states else ''})"]
    if m:
        lines.append(f"- bucket-tip vertical error (ground truth): max {m['max_abs_m'] * 100:.2f} cm, "
                     f"mean |e| {m['mean_abs_m'] * 100:.2f} cm, RMS {m['rms_m'] * 100:.2f} cm ({m['samples']} samples)")
    if timing:
        lat = sorted(r["wake_latency_us"] for r in timing)
        lines.append(f"- loop: {len(timing)} cycles, wake latency p50 {lat[len(lat) // 2]:.0f} us, "
                     f"p99 {lat[int(len(lat) * 0.99)]:.0f} us, max {lat[-1]:.0f} us, "
                     f"overruns {sum(1 for r in timing if r['overrun'])}")
    sd = sample_delivery([r for _, r in fw.topic("/ctrl/inputs")])
    if sd:
        lines.append(f"- sensor samples ({sd['message']}'s alive counter): {sd['one'] * 100:.1f} % of the cycles found "
                     f"one new, {sd['none'] * 100:.1f} % none, {sd['more'] * 100:.1f} % two or more (at most "
                     f"{sd['max']}); {sd['samples']} samples in {sd['cycles']} cycles")
    if fs:
        lines.append(f"- frames rejected: {fs.get('frames', {}).get('rx_rejected', '?')}")
    lines += ["", *[f"![{f}]({f})" for f in figs]]
    with open(os.path.join(out_dir, "report.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    return {"out": out_dir, "figures": figs, "sim_log": sim_path}


def main(path: str, out: str | None) -> int:
    from drivers.errors import ConfigError
    out = out or os.path.splitext(path)[0] + "_report"
    if not os.path.isfile(path):
        print(f"error: {path}: no such file (a controller log, logs/*_firmware_*.mcap)", file=sys.stderr)
        return 2
    try:
        r = write_report(path, out)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (OSError, KeyError, ValueError) as exc:
        print(f"error: {path}: {exc}", file=sys.stderr)
        return 2
    print(f"{len(r['figures'])} figures and report.md in {r['out']} (simulator log: {r['sim_log']})")
    return 0
