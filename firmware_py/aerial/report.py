"""`firmware-py report` for an aerial run: XY paths of every vehicle against its reference,
per-axis tracking errors, synchronisation errors (Eq. 11: each vehicle's error minus the
mean error), the clients' state timeline, and a Markdown table of the paper's metrics."""
from __future__ import annotations

import os

from firmware_py.aerial.metrics import metrics
from firmware_py.plotting import FigureSink, state_timeline


def write_aerial_report(log, path: str, out_dir: str) -> dict:
    sink = FigureSink(out_dir)
    plt, save, figs = sink.plt, sink.save, sink.written
    rows = [{"t_s": r["t_s"], "p": r["p_ned_m"], "p_d": r["p_ref_ned_m"]} for _, r in log.topic("/aerial/tracking")]
    if not rows:
        raise ValueError(f"{path}: no /aerial/tracking records (the vehicles never reached the trajectory)")
    n = len(rows[0]["p"])
    t = [r["t_s"] for r in rows]
    fig, ax = plt.subplots(figsize=(6, 6))
    for i in range(n):
        ax.plot([r["p_d"][i][1] for r in rows], [r["p_d"][i][0] for r in rows], "k--", lw=0.8,
                label="reference" if i == 0 else None)
        ax.plot([r["p"][i][1] for r in rows], [r["p"][i][0] for r in rows], f"C{i}", lw=1, label=f"vehicle {i + 1}")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    ax.set_title("XY paths (local NED, seen from above)")
    save(fig, "xy_paths.png")
    fig, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    for k, (ax, name) in enumerate(zip(axes, ("x (north)", "y (east)", "z (down)"))):
        for i in range(n):
            ax.plot(t, [(r["p_d"][i][k] - r["p"][i][k]) * 100 for r in rows], f"C{i}", lw=0.9, label=f"vehicle {i + 1}")
        ax.set_ylabel(f"{name} error (cm)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("trajectory time (s)")
    save(fig, "axis_errors.png")
    fig, axes = plt.subplots(2, 1, figsize=(8, 4.5), sharex=True)
    for k, (ax, name) in enumerate(zip(axes, ("x", "y"))):
        for i in range(n):
            mean = [sum(r["p_d"][j][k] - r["p"][j][k] for j in range(n)) / n for r in rows]
            ax.plot(t, [((r["p_d"][i][k] - r["p"][i][k]) - m) * 100 for r, m in zip(rows, mean)], f"C{i}", lw=0.9,
                    label=f"vehicle {i + 1}")
        ax.set_ylabel(f"sync error {name} (cm)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("trajectory time (s)")
    save(fig, "sync_errors.png")
    states = [r for _, r in log.topic("/aerial/client")]
    if states:
        fig, ax = plt.subplots(figsize=(8, 1.6 + 0.4 * n))
        t_end = max(s["t_s"] for s in states) + 1.0
        cycles = log.topic("/aerial/cycle")
        if cycles:
            t_end = max(t_end, max(r["t_s"] for _, r in cycles))
        colours = {"WAIT": "0.8", "STREAM": "C8", "ARMING": "C1", "SWITCHING": "C4", "FLYING": "C2", "FAULT": "C3"}
        lanes = []
        for i in range(n):
            mine = [s for s in states if s["sysid"] == i + 1]
            ends = [s["t_s"] for s in mine[1:]] + [t_end]
            lanes.append((f"vehicle {i + 1}", [(s["t_s"], e, s["state"]) for s, e in zip(mine, ends)]))
        state_timeline(plt, ax, lanes, colours)
        ax.set_xlabel("loop time (s)")
        save(fig, "client_states.png")
    dt = (t[-1] - t[0]) / max(1, len(t) - 1)
    m = metrics(rows, n, dt)
    sw = log.metadata.get("software", {})
    lines = [f"# Aerial run report: {os.path.basename(path)}", "",
             f"- law: {sw.get('law', '?')}, deviation coupling: {sw.get('dcc', '?')}; {n} vehicles, "
             f"{t[-1]:.1f} s of trajectory ({len(rows)} cycles)",
             f"- final client states: {', '.join(s['state'] for s in _last_states(states, n))}", "",
             "| error | IAE (cm s) | ITAE (cm s²) | ISE (cm² s) |", "|---|---:|---:|---:|"]
    lines += [f"| {k} | {v['IAE']:.2f} | {v['ITAE']:.2f} | {v['ISE']:.2f} |" for k, v in m.items()]
    lines += ["", "Xe/Ye: tracking errors per vehicle; Xs/Ys: synchronisation errors (Eq. 11).", "",
              *[f"![{f}]({f})" for f in figs]]
    with open(os.path.join(out_dir, "report.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    return {"out": out_dir, "figures": figs, "sim_log": None, "metrics": m}


def _last_states(states: list, n: int) -> list:
    last = {}
    for s in states:
        last[s["sysid"]] = s
    return [last.get(i + 1, {"state": "?"}) for i in range(n)]
