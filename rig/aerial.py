"""Lockstep runs of the collaborative aerial controller against the virtual PX4 vehicles, with
real MAVLink bytes in between (encoded by the client, parsed by each vehicle's link and back),
and the paper's three experiments (Wu, Wang et al. 2026, section 4)."""
from __future__ import annotations

import math
import time

from drivers.mavlink_link import pack_next
from firmware_py.aerial.app import AerialApp
from firmware_py.aerial.metrics import metrics  # noqa: F401 (re-exported for the rig)
from sim_hil.multicopter.sim import MulticopterSim


def run(sim_cfg: dict, ctl: dict, law_name: str = "ntsm", dcc: bool = True, duration_s: float = 40.0,
        takeoff_s: float = 8.0, phase_ticks: int = 0, latency_ticks: int = 0, compiled_sim: bool = True,
        stall: tuple | None = None, machine_stall: bool = False) -> dict:
    """Simulator and controller in one process; every message is packed to bytes by its sender and
    parsed by its receiver, exactly as over UDP.  The controller's 20 ms cycle runs phase_ticks
    simulator ticks after the telemetry-aligned one (a real controller's timer is not in step
    with the vehicles'), and what it sends reaches the vehicles latency_ticks ticks later (0: in
    time for the very next control step).  compiled_sim: the vehicles' compiled period (False:
    the plain Python twin).  stall: (at_s, duration_s) of vehicle 1's time during which the
    controller runs no cycle and reads nothing, as a process stopped by the kernel; what arrived
    meanwhile is read when it runs again.  machine_stall: the whole machine stalled, not only the
    controller: it wakes late, runs one cycle on what it had before the vehicles' side caught up
    and sent what it owes, then reads that and runs on at its next release (a VM stall over the
    real processes: a cycle on 60 ms old samples, the next 9 ms later).  tilt_max_deg: each
    vehicle's largest tilt after the stall began (all run long without one)."""
    cfg = dict(sim_cfg, controller=ctl)
    sim = MulticopterSim(sim_cfg, signing_timestamp=0, compiled=compiled_sim)   # fixed signing clocks: runs repeat
    app = AerialApp(cfg, law_name, dcc, takeoff_s, signing_timestamp=0)
    every = int(round(ctl["period_s"] / sim.period_s))
    wall0 = time.perf_counter()
    clock = time.perf_counter_ns
    cycle_ns: list = []                        # the controller's cycle (all vehicles), each
    sim_ns = 0                                 # wall spent stepping the vehicles
    # the controller's side of one cycle, part by part: parsing what arrived since the last cycle
    # (MAVLink decode + client bookkeeping), the law, the rest of the cycle, packing what it sends
    parts = {"decode + receive": [], "law": [], "setpoints + client state": [], "encode": []}
    pending_decode = [0]
    law_ns = [0]
    update = app.law.update

    def timed_update(*a):
        t_law = clock()
        out = update(*a)
        law_ns[0] += clock() - t_law
        return out
    app.law.update = timed_update

    queued: list = []                          # what arrives while the controller is stalled
    tilt_max = [0.0] * len(sim.vehicles)
    stall_from, stall_to = (stall[0], stall[0] + stall[1]) if stall else (math.inf, math.inf)

    def deliver(i, data, t):
        if stall_from <= sim.t < stall_to:
            queued.append((i, data))
            return
        t_dec = clock()
        for dm in app.decode(i, data):
            app.receive(i, dm, t)
        pending_decode[0] += clock() - t_dec
    in_flight: list = []                       # (due tick, vehicle, bytes) controller -> vehicle

    def controller_cycle(t: float) -> list:
        """One controller cycle at t; what it sends, as (due tick, vehicle, bytes)."""
        law_ns[0] = 0
        t0 = clock()
        outs = app.cycle(t)
        t1 = clock()
        # like the UDP path: what the controller sends is used at the vehicle's next tick
        # (latency_ticks = 1: one tick later, as when it arrives just after a tick began)
        sent = [(sim.k + latency_ticks, i, pack_next(m, app.clients[i].mav)) for i, out in enumerate(outs) for m in out]
        t2 = clock()
        cycle_ns.append(t2 - t0)        # the cycle itself; telemetry is parsed as it arrives, between cycles
        for k, v in (("decode + receive", pending_decode[0]), ("law", law_ns[0]),
                     ("setpoints + client state", t1 - t0 - law_ns[0]), ("encode", t2 - t1)):
            parts[k].append(v)
        pending_decode[0] = 0
        return sent

    while app.t_exp0 is None or sim.t < app.t_exp0 + duration_s:
        if sim.t > takeoff_s + duration_s + 30.0:
            break                              # never came up: the result says so
        due = [x for x in in_flight if x[0] <= sim.k]
        in_flight = [x for x in in_flight if x[0] > sim.k]
        for _, i, data in due:
            for r in sim.receive(i, data):
                deliver(i, pack_next(r, sim.vehicles[i].link.mav), sim.t)
        t0 = clock()
        ticked = sim.tick()
        sim_ns += clock() - t0
        for i, msgs in ticked:
            for m in msgs:
                deliver(i, pack_next(m, sim.vehicles[i].link.mav), sim.t)
        if sim.t >= stall_from:
            for i, v in enumerate(sim.vehicles):
                w, x, y, _ = v.state.q
                tilt_max[i] = max(tilt_max[i], math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y))))))
            if sim.t < stall_to:
                continue
            if queued and machine_stall:
                # the whole machine stalled: the controller wakes late, before the vehicles' side
                # has caught up and sent what it owes, and runs a cycle on what it had
                in_flight += controller_cycle(sim.t)
            while queued:                      # running again: it reads what queued up, in order
                deliver(*queued.pop(0), sim.t)
        if (sim.k - phase_ticks) % every:
            continue
        in_flight += controller_cycle(sim.t)
    return {"rows": app.rows, "clients": [(c.state, c.reason) for c in app.clients], "app": app,
            "wall_s": time.perf_counter() - wall0, "sim": sim, "cycle_ns": cycle_ns, "parts_ns": parts,
            "sim_wall_s": sim_ns / 1e9, "tilt_max_deg": tilt_max}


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
    cfg, label, law, dcc, swing, duration_s, seed, *timing = args      # timing: (phase, latency) ticks
    import copy
    c = copy.deepcopy(cfg)
    c["airframe"]["arm"]["swing"] = swing
    c["environment"]["seed"] = seed
    phase, latency = timing or (0, 0)
    r = run(c, c["controller"], law, dcc, duration_s=duration_s, phase_ticks=phase, latency_ticks=latency)
    rows = r["rows"]
    m = metrics(rows, len(c["vehicles"]), c["controller"]["period_s"])
    worst_cm = max((abs(e) for x in rows for i in range(len(c["vehicles"])) for e in
                    ((x["p_d"][i][0] - x["p"][i][0]) * 100, (x["p_d"][i][1] - x["p"][i][1]) * 100)), default=float("nan"))
    return {"label": label, "controller": law, "dcc": dcc, "arm_swing": swing, "seed": seed, "clients": r["clients"],
            "metrics": m, "max_abs_error_cm": worst_cm, "diverged": not worst_cm < 100.0, "t_s": [x["t_s"] for x in rows],
            "errors_cm": [[[(x["p_d"][i][k] - x["p"][i][k]) * 100 for k in range(2)] for i in range(len(c["vehicles"]))]
                          for x in rows], "wall_s": r["wall_s"]}


def _pooled(per_seed: list) -> dict:
    """One configuration over its seeds: the metrics averaged (the result), each seed's kept
    (the spread); traces and client states from the first seed (the configured one)."""
    first = per_seed[0]
    keys = first["metrics"]
    mean = {k: {m: sum(r["metrics"][k][m] for r in per_seed) / len(per_seed) for m in keys[k]} for k in keys}
    return dict(first, metrics=mean, seeds=[r["seed"] for r in per_seed], seed_metrics=[r["metrics"] for r in per_seed],
                max_abs_error_cm=max(r["max_abs_error_cm"] for r in per_seed),
                diverged=any(r["diverged"] for r in per_seed), wall_s=sum(r["wall_s"] for r in per_seed))


def run_experiments(cfg: dict, names=("exp1", "exp2", "exp3"), duration_s: float = 40.0, seeds: int = 1) -> dict:
    """Every configuration of the named experiments, each flown with the configured seed and the
    seeds - 1 that follow it (gusts and navigation errors differ, everything else is the same);
    a configuration's metrics are the mean over its seeds."""
    from concurrent.futures import ProcessPoolExecutor
    base = cfg["environment"]["seed"]
    specs = [(n, spec) for n in names for spec in EXPERIMENTS[n]]
    jobs = [(cfg, *spec, duration_s, base + j) for _, spec in specs for j in range(seeds)]
    with ProcessPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(_one, jobs))
    out = {n: [] for n in names}
    for i, (n, _) in enumerate(specs):
        out[n].append(_pooled(results[i * seeds:(i + 1) * seeds]))
    return out


def lockstep_twin(cfg: dict, law: str, dcc: bool, swing: bool = False, duration_s: float = 40.0) -> dict:
    """What a HIL run of one configuration should give: its lockstep runs with the same seed over
    what the real loop's timing leaves open.  Its timer keeps one unknown phase against the
    vehicles' 4 ms ticks (every phase of the 20 ms cycle is flown), and a setpoint it sends waits
    up to one tick for the vehicle's next control step (0 and 1 tick of latency are flown).  With
    noisy telemetry each of these samples the noise differently; their IAE spread by 6-33 % per
    axis.  Returns {"metrics": the mean, "runs": [metrics per phase and latency]}."""
    from concurrent.futures import ProcessPoolExecutor
    tick_s = 1.0 / cfg["simulation"]["control_rate_hz"]
    every = int(round(cfg["controller"]["period_s"] / tick_s))
    seed = cfg["environment"]["seed"]
    jobs = [(cfg, law, law, dcc, swing, duration_s, seed, ph, lat) for lat in (0, 1) for ph in range(every)]
    with ProcessPoolExecutor(max_workers=2) as pool:
        per = [r["metrics"] for r in pool.map(_one, jobs)]
    mean = {k: {m: sum(x[k][m] for x in per) / len(per) for m in per[0][k]} for k in per[0]}
    return {"metrics": mean, "runs": per}


def change(a: float, b: float) -> float:
    """Fractional change from a to b (negative = reduction)."""
    return (b - a) / a if a else float("nan")
