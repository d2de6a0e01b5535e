"""Lockstep runs of the collaborative aerial controller against the virtual PX4 vehicles, with
real MAVLink bytes in between (encoded by the client, parsed by each vehicle's link and back),
and the paper's three experiments (Wu, Wang et al. 2026, section 4)."""
from __future__ import annotations

import math
import time

from pymavlink.dialects.v20 import common as mav

from firmware_py.aerial.laws import NtsmDcc, NtsmGains, PidGains, TdePid, force_to_attitude
from firmware_py.aerial.offboard import FLYING, OffboardClient
from sim_hil.multicopter.sim import MulticopterSim

G = 9.81


def reference(t: float, offset) -> tuple:
    """x = 2 cos(0.4 t) - 2, y = 2 sin(0.4 t), altitude 2 m (NED z = -2), yaw 0; plus the vehicle's offset."""
    w = 0.4
    p = (2 * math.cos(w * t) - 2 + offset[0], 2 * math.sin(w * t) + offset[1], -2.0 + offset[2])
    v = (-2 * w * math.sin(w * t), 2 * w * math.cos(w * t), 0.0)
    a = (-2 * w * w * math.cos(w * t), -2 * w * w * math.sin(w * t), 0.0)
    return p, v, a


def make_law(ctl: dict, name: str, masses: list, dcc: bool):
    hover = [(0.0, 0.0, -m * G) for m in masses]
    L = ctl["period_s"]
    if name == "ntsm":
        return NtsmDcc([NtsmGains.from_config(g) for g in ctl["ntsm"]], L, phi=ctl["dcc_phi"] if dcc else 0.0,
                       hover_force=hover)
    return TdePid([PidGains.from_config(g) for g in ctl["pid"]], L, hover_force=hover)


def run(sim_cfg: dict, ctl: dict, law_name: str = "ntsm", dcc: bool = True, duration_s: float = 40.0,
        takeoff_s: float = 8.0) -> dict:
    sim = MulticopterSim(sim_cfg)
    n = len(sim.vehicles)
    clients = [OffboardClient(v.sysid) for v in sim.vehicles]
    parsers = [mav.MAVLink(None, srcSystem=245, srcComponent=190) for _ in range(n)]
    for p in parsers:
        p.robust_parsing = True
    offsets = [tuple(v["start_ned_m"][:2]) + (0.0,) for v in sim_cfg["vehicles"]]
    masses = ctl["nominal_mass_kg"]
    hover_thrust = ctl["hover_thrust"]
    law = make_law(ctl, law_name, masses, dcc)
    every = int(round(ctl["period_s"] / sim.period_s))
    t_exp0 = None
    rows = []
    total = takeoff_s + duration_s
    wall0 = time.perf_counter()
    while sim.t < total:
        t = sim.t
        for i, msgs in sim.tick():
            for m in msgs:
                data = m.pack(sim.vehicles[i].link.mav)
                for dm in parsers[i].parse_buffer(data) or []:
                    clients[i].receive(dm, sim.t)
        if sim.k % every:
            continue
        t = sim.t
        ready = all(c.state == FLYING for c in clients) and all(c.pos for c in clients)
        in_exp = ready and t >= takeoff_s
        if in_exp and t_exp0 is None:
            t_exp0 = t
        if not in_exp:
            sps = [c.position_setpoint(reference(0.0, offsets[i])[0]) for i, c in enumerate(clients)]
        else:
            te = t - t_exp0
            refs = [reference(te, offsets[i]) for i in range(n)]
            p = [c.pos[1] for c in clients]
            v = [c.pos[2] for c in clients]
            forces = law.update(p, v, [r[0] for r in refs], [r[1] for r in refs], [r[2] for r in refs])
            applied, sps = [], []
            for i, f in enumerate(forces):
                # keep the thrust inside the vehicle's range (what is applied is what TDE must see)
                roll, pitch, fmag = force_to_attitude(f, 0.0)
                lim = math.radians(ctl["tilt_max_deg"])
                roll, pitch = max(-lim, min(lim, roll)), max(-lim, min(lim, pitch))
                thrust = min(max(hover_thrust * fmag / (masses[i] * G), 0.05), 1.0)
                fmag_applied = thrust * masses[i] * G / hover_thrust
                # force actually commanded: |f| along the clamped attitude's thrust axis
                cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
                zb = (cr * sp, -sr, cr * cp)          # body z in NED at yaw 0 (Eq. 19)
                applied.append(tuple(-fmag_applied * c for c in zb))
                sps.append(clients[i].attitude_setpoint(roll, pitch, 0.0, thrust))
            law.applied(applied)
            rows.append({"t_s": te, "p": p, "p_d": [r[0] for r in refs]})
        for i, c in enumerate(clients):
            for m in c.step(t, sps[i]):
                out = sim.receive(i, m.pack(c.mav))
                for r in out:
                    for dm in parsers[i].parse_buffer(r.pack(sim.vehicles[i].link.mav)) or []:
                        c.receive(dm, t)
    return {"rows": rows, "clients": [(c.state, c.reason) for c in clients], "wall_s": time.perf_counter() - wall0,
            "sim": sim}


def metrics(rows: list, n: int, dt: float) -> dict:
    """IAE, ITAE, ISE of the X and Y tracking errors per vehicle, in cm (as in the paper), and of
    the synchronisation errors e_si = e_i - mean(e) (Eq. 11)."""
    out = {}
    for i in range(n):
        for k, ax in ((0, "X"), (1, "Y")):
            e = [(r["p_d"][i][k] - r["p"][i][k]) * 100 for r in rows]
            ts = [r["t_s"] for r in rows]
            out[f"{ax}e{i + 1}"] = {"IAE": sum(abs(x) for x in e) * dt, "ITAE": sum(t * abs(x) for t, x in zip(ts, e)) * dt,
                                    "ISE": sum(x * x for x in e) * dt}
            es = [((r["p_d"][i][k] - r["p"][i][k]) - sum(r["p_d"][j][k] - r["p"][j][k] for j in range(n)) / n) * 100
                  for r in rows]
            out[f"{ax}s{i + 1}"] = {"IAE": sum(abs(x) for x in es) * dt, "ITAE": sum(t * abs(x) for t, x in zip(ts, es)) * dt,
                                    "ISE": sum(x * x for x in es) * dt}
    return out


EXPERIMENTS = {
    # name: [(label, law, dcc, arm swing)]
    "exp1": [("TDE-PID", "pid", False, False), ("NTSM", "ntsm", True, False)],
    "exp2": [("NTSM, arm still", "ntsm", True, False), ("NTSM, arm swinging", "ntsm", True, True)],
    "exp3": [("NTSM with DCC", "ntsm", True, False), ("NTSM without DCC", "ntsm", False, False)],
}
PAPER = {"exp1": "NTSM vs TDE-PID: IAE -45.8 ... -66.6 %, ITAE -44.1 ... -66.5 %, ISE -66.5 ... -90.3 % (Table 3)",
         "exp2": "arm swinging raises NTSM's IAE by at most 18.3 % (Table 4)",
         "exp3": "without DCC the synchronisation IAE rises (+22.7 % in X)"}


def _one(args):
    cfg, label, law, dcc, swing, duration_s = args
    import copy
    c = copy.deepcopy(cfg)
    c["airframe"]["arm"]["swing"] = swing
    r = run(c, c["controller"], law, dcc, duration_s=duration_s)
    rows = r["rows"]
    m = metrics(rows, len(c["vehicles"]), c["controller"]["period_s"])
    worst_cm = max((abs(e) for x in rows for i in range(len(c["vehicles"])) for e in
                    ((x["p_d"][i][0] - x["p"][i][0]) * 100, (x["p_d"][i][1] - x["p"][i][1]) * 100)), default=float("nan"))
    return {"label": label, "controller": law, "dcc": dcc, "arm_swing": swing, "clients": r["clients"],
            "metrics": m, "max_abs_error_cm": worst_cm, "diverged": not worst_cm < 100.0, "t_s": [x["t_s"] for x in rows],
            "errors_cm": [[[(x["p_d"][i][k] - x["p"][i][k]) * 100 for k in range(2)] for i in range(len(c["vehicles"]))]
                          for x in rows], "wall_s": r["wall_s"]}


def run_experiments(cfg: dict, names=("exp1", "exp2", "exp3"), duration_s: float = 40.0) -> dict:
    from concurrent.futures import ProcessPoolExecutor
    jobs = [(cfg, *spec, duration_s) for n in names for spec in EXPERIMENTS[n]]
    keys = [(n, spec[0]) for n in names for spec in EXPERIMENTS[n]]
    with ProcessPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(_one, jobs))
    out = {n: [] for n in names}
    for (n, _), r in zip(keys, results):
        out[n].append(r)
    return out


def change(a: float, b: float) -> float:
    """Fractional change from a to b (negative = reduction)."""
    return (b - a) / a if a else float("nan")
