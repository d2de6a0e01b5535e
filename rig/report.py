"""Report folder for the straight-line grid: results.json, report.md and paper-style figures
(Figs. 12-14: error vs time per controller over the three inclines; Fig. 15: the three
controllers at 0 deg; Fig. 16: power spectral density of the 0 deg errors; Fig. 17: leveling
with ground contact).  Matplotlib with the headless Agg backend."""
from __future__ import annotations

import json
import math
import os

import numpy as np

LABEL = {"tdc": "TDC", "tdcsa_pdss": "TDCSA-PDSS", "tdcsa_iss": "TDCSA-ISS"}
STYLE = {0.0: "-", 30.0: "--", -30.0: ":"}      # the paper's line styles per incline
LAW_STYLE = {"tdcsa_iss": "-", "tdcsa_pdss": "--", "tdc": ":"}


def welch_psd(x: list, fs_hz: float, nperseg: int = 256) -> tuple:
    """One-sided PSD by Welch's method (Hann window, 50 % overlap), mean NOT removed: the DC
    bin is the offset the paper's Fig. 16 compares.  Units: m^2/Hz."""
    x = np.asarray(x, dtype=float)
    nperseg = min(nperseg, len(x))
    step = nperseg // 2
    win = np.hanning(nperseg)
    scale = 1.0 / (fs_hz * np.sum(win ** 2))
    segs = [x[i:i + nperseg] for i in range(0, len(x) - nperseg + 1, step)]
    p = np.mean([np.abs(np.fft.rfft(win * s)) ** 2 for s in segs], axis=0) * scale
    if nperseg % 2 == 0:
        p[1:-1] *= 2.0          # fold the negative frequencies in (not DC, not Nyquist)
    else:
        p[1:] *= 2.0
    return np.fft.rfftfreq(nperseg, 1.0 / fs_hz), p


def _cell(results, law, inc, contact):
    return next((r for r in results if r["controller"] == law and r["incline_deg"] == inc and r["contact"] == contact), None)


def markdown(results: list, variant: str, wall_s: float, protocol: str = "") -> str:
    from rig.experiment import PAPER
    lines = [f"# Straight-line grid ({variant or 'nominal plant'}; "
             f"{'protocol ' + protocol if protocol else 'the configured controller'})", "",
             "Lockstep (deterministic), 4 m in 8 s, errors on the simulator's ground truth: vertical "
             "distance of the bucket tip from the line over the 8 s of the line.  Paper: Lee & Chang "
             "(2002), section 4.3, Figs. 12-17.", "",
             "| controller | incline | ground | max abs (cm) | mean (cm) | RMS (cm) | paper | end state |",
             "|---|---:|---|---:|---:|---:|---|---|"]
    for r in results:
        paper = PAPER.get((r["controller"], r["incline_deg"], r["contact"]), "")
        ok = "DONE" if r["final_state"] == 4 else f"state {r['final_state']}: {r['reason']}"
        lines.append(f"| {LABEL[r['controller']]} | {r['incline_deg']:+.0f}° | {'contact' if r['contact'] else 'free'} | "
                     f"{r['max_abs_vertical_error_m'] * 100:.2f} | {r['mean_vertical_error_m'] * 100:+.2f} | "
                     f"{r['rms_vertical_error_m'] * 100:.2f} | {paper} | {ok} |")
    lines += ["", f"{len(results)} runs in {wall_s:.1f} s wall time.", ""]
    for law in LABEL:
        rows = [r for r in results if r["controller"] == law and not r["contact"]]
        if rows:
            spread = max(r["max_abs_vertical_error_m"] for r in rows) - min(r["max_abs_vertical_error_m"] for r in rows)
            lines.append(f"- {LABEL[law]}, free space: max error spread over the inclines {spread * 100:.2f} cm, "
                         f"mean |DC| {np.mean([abs(r['mean_vertical_error_m']) for r in rows]) * 100:.2f} cm")
    return "\n".join(lines) + "\n"


def write_report(out_dir: str, results: list, base_cfg: dict, variant: str, wall_s: float, plots: bool = True,
                 protocol: str = "") -> None:
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(out_dir, "results.json"), "w") as fh:
        json.dump({"plant_variant": variant or "nominal", "protocol": protocol or "configured", "wall_s": wall_s,
                   "runs": results}, fh)
    with open(os.path.join(out_dir, "report.md"), "w") as fh:
        fh.write(markdown(results, variant, wall_s, protocol))
        if plots:
            fh.write("\n" + "\n".join(f"![{n}]({n})" for n in _plots(out_dir, results)) + "\n")


def _plots(out_dir: str, results: list) -> list:
    from firmware_py.plotting import FigureSink
    sink = FigureSink(out_dir, dpi=110)
    plt, save, written = sink.plt, sink.save, sink.written

    def err_axes(ax, title):
        ax.axhspan(-4, 4, color="0.93", zorder=0)
        ax.axhline(0, color="0.6", lw=0.6)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("vertical error (cm)")
        ax.set_title(title)
        ax.grid(alpha=0.3)

    for fig_no, law in ((12, "tdc"), (13, "tdcsa_pdss"), (14, "tdcsa_iss")):
        rows = [r for r in results if r["controller"] == law and not r["contact"]]
        if not rows:
            continue
        fig, ax = plt.subplots(figsize=(7, 3.4))
        for r in rows:
            ax.plot(r["t_s"], np.asarray(r["vertical_error_m"]) * 100, STYLE.get(r["incline_deg"], "-"), lw=1.1,
                    label=f"{r['incline_deg']:+.0f}°  max {r['max_abs_vertical_error_m'] * 100:.1f} cm")
        err_axes(ax, f"Fig. {fig_no}-style: {LABEL[law]}, free space (band: ±4 cm)")
        ax.legend(fontsize=8)
        save(fig, f"fig{fig_no}_{law}.png")
    zero = [r for r in results if r["incline_deg"] == 0.0 and not r["contact"]]
    if zero:
        fig, ax = plt.subplots(figsize=(7, 3.4))
        for r in zero:
            ax.plot(r["t_s"], np.asarray(r["vertical_error_m"]) * 100, LAW_STYLE[r["controller"]], lw=1.1,
                    label=f"{LABEL[r['controller']]}  mean {r['mean_vertical_error_m'] * 100:+.2f} cm")
        err_axes(ax, "Fig. 15-style: the three controllers at 0°")
        ax.legend(fontsize=8)
        save(fig, "fig15_zero_incline.png")
        fig, ax = plt.subplots(figsize=(7, 3.4))
        for r in zero:
            t = r["t_s"]
            fs = (len(t) - 1) / (t[-1] - t[0]) if len(t) > 1 else 100.0
            f, p = welch_psd(r["vertical_error_m"], fs)
            ax.semilogy(f, p * 1e4, LAW_STYLE[r["controller"]], lw=1.1, label=f"{LABEL[r['controller']]} (DC {p[0] * 1e4:.2g})")
        ax.set_xlim(0, 10)
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("PSD (cm²/Hz)")
        ax.set_title("Fig. 16-style: power spectral density of the 0° errors")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
        save(fig, "fig16_psd_zero_incline.png")
    contact = [r for r in results if r["contact"] and r["controller"] == "tdcsa_iss"]
    if contact:
        fig, ax = plt.subplots(figsize=(7, 3.4))
        for r in contact:
            ax.plot(r["t_s"], np.asarray(r["vertical_error_m"]) * 100, STYLE.get(r["incline_deg"], "-"), lw=1.1,
                    label=f"{r['incline_deg']:+.0f}°  max {r['max_abs_vertical_error_m'] * 100:.1f} cm")
        err_axes(ax, "Fig. 17-style: TDCSA-ISS leveling, bucket on the ground")
        ax.legend(fontsize=8)
        save(fig, "fig17_contact_iss.png")
    # the whole grid at a glance: max error per cell
    fig, ax = plt.subplots(figsize=(7, 3.2))
    names = [f"{LABEL[r['controller']]}\n{r['incline_deg']:+.0f}° {'c' if r['contact'] else 'f'}" for r in results]
    vals = [r["max_abs_vertical_error_m"] * 100 if math.isfinite(r["max_abs_vertical_error_m"]) else 0 for r in results]
    ax.bar(range(len(vals)), vals, color=["C0" if not r["contact"] else "C1" for r in results])
    ax.axhline(4, color="k", lw=0.8, ls="--")
    ax.set_xticks(range(len(vals)), names, fontsize=6)
    ax.set_ylabel("max |error| (cm)")
    ax.set_title("max vertical error per cell (blue free, orange contact; dashed: ±4 cm)")
    save(fig, "grid_max_error.png")
    return written
