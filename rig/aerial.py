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
