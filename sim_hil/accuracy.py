"""How large is the plant's own integration error?  Replay one coil-current sequence into the
plant at the configured step and at a 4x finer step (RK4 error falls as h^4, so the fine run
is ~256x more accurate) and compare bucket-tip positions.  Open loop on purpose: a closed
loop would feed the difference back and measure the controller, not the integrator.
"""
from __future__ import annotations

import math

from sim_hil.excavator_sim import initial_joints
from sim_hil.plants import excavator as plant


def settled_state(cfg: dict, p: plant.Params, h: float, settle_s: float = 1.0) -> list:
    x = plant.holding_state(initial_joints(cfg), p)
    return plant.rk4(x, [0.0] * 6, p, h, int(round(settle_s / h)))


def tip_error_vs_fine(cfg: dict, currents_a: list, hold_s: float, refine: int = 4) -> dict:
    """currents_a: list of 6-tuples, each held for hold_s.  Returns the max tip difference."""
    p = plant.Params.from_config(cfg)
    h = 1.0 / cfg["simulation"]["plant_rate_hz"]
    n = int(round(hold_s / h))
    xa = settled_state(cfg, p, h)
    xb = list(xa)
    hb = h / refine
    worst = 0.0
    for u in currents_a:
        xa = plant.rk4(xa, u, p, h, n)
        xb = plant.rk4(xb, u, p, hb, n * refine)
        ta, tb = p.geo.tip(*xa[:3]), p.geo.tip(*xb[:3])
        worst = max(worst, math.hypot(ta[0] - tb[0], ta[1] - tb[1]))
    return {"step_s": h, "reference_step_s": hb, "segments": len(currents_a), "max_tip_difference_m": worst}
