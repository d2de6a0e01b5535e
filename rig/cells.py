"""One straight-line run ("cell") in lockstep, and the figures the experiments report."""
from __future__ import annotations

import copy
from pathlib import Path

from drivers.config import set_path
from drivers.excavator_config import check
from drivers.geometry import FrontGeometry
from firmware_py.analysis import error_stats
from firmware_py.core import ControllerCore
from firmware_py.excavator import RUN, ExcavatorController
from firmware_py.trajectory.straight_line import StraightLine
from sim_hil.lockstep import run_lockstep

ROOT = Path(__file__).resolve().parents[1]
DBC = ROOT / "config" / "excavator.dbc"


def with_overrides(cfg: dict, overrides: dict) -> dict:
    """Deep copy of cfg with dotted-key overrides applied and the whole result re-checked."""
    out = copy.deepcopy(cfg)
    for key, value in overrides.items():
        out = set_path(out, key, value)
    return check(out)


def run_cell(cfg: dict, phase_s: float = 0.005, keep_series: bool = False) -> dict:
    """Closed-loop straight line in lockstep; errors from the simulator's ground truth over the
    RUN window (the line's duration, from the cycle that entered RUN)."""
    res = run_lockstep(cfg, str(DBC), lambda bus, codec: ControllerCore(cfg, bus, codec), max_s=cfg["trajectory"]["duration_s"] + 5.0, phase_s=phase_s)
    app: ExcavatorController = res["node"].app
    out = {"final_state": app.state, "reason": app.reason, "fault_bits": app.fault_bits,
           "simulated_s": res["sim"].t_ns / 1e9}
    k_run = next((k for k, s, _ in app.transitions if s == RUN), None)
    if k_run is None:
        out.update(error_stats([]), ran=False)
        return out
    t0 = phase_s + (k_run - 1) * app.period_s
    line = StraightLine(FrontGeometry.from_config(cfg["machine"]), cfg["trajectory"])
    T = cfg["trajectory"]["duration_s"]
    t, vert, normal = [], [], []
    for g in res["truth"]:
        if t0 <= g["t_s"] <= t0 + T:
            t.append(g["t_s"] - t0)
            vert.append(line.vertical_error_m(g["tip_x_m"], g["tip_y_m"]))
            normal.append(line.normal_error_m(g["tip_x_m"], g["tip_y_m"]))
    out.update(error_stats(vert), ran=True)
    out["normal"] = error_stats(normal)
    out["chatter"] = app.chatter()
    if keep_series:
        out["t_s"], out["vertical_error_m"] = t, vert
    return out
