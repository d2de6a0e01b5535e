"""`firmware-py identify`: drive the front through static no-load poses, collect the measured
angles and chamber pressures at rest, identify the gravity groups (paper 003, Eqs. 4-6) and
write them to a YAML file the controller can load.  --recursive then follows a payload put into
the bucket partway through a slow motion (firmware_py/ident/payload.py).

Lockstep (default): the controller and the simulator in one process, the controller seeing
only what came over the (in-memory) CAN bus — quantised, noisy resolver angles and noisy
pressures — exactly as it would on the rig.  The true values printed beside the estimates
come from the plant's configuration, which the identification never reads.
--hil: the same over the configured bus in real time, two processes as `make run` starts them,
the controller flying trajectory.task; the readings come back from its MCAP log.
"""
from __future__ import annotations

import json
import sys
import time

from drivers import excavator_config
from drivers.geometry import FrontGeometry
from firmware_py.core import ControllerCore
from firmware_py.excavator import DONE, RUN
from firmware_py.ident.gravity import (NAMES, CylinderAreas, IdentificationError, PressureLimits, identify,
                                       joint_torques, true_parameters)
from firmware_py.trajectory.poses import PoseSequence
from firmware_py.trajectory.tasks import identification_poses, slow_motion
from rig.cells import DBC, ROOT, with_overrides
from sim_hil.lockstep import run_lockstep


def pose_sequence(cfg: dict) -> PoseSequence:
    return identification_poses(cfg)


def collect_lockstep(cfg: dict, seq: PoseSequence, phase_s: float = 0.005) -> list:
    """[(window index, angles (3), chamber pressures (6))] for every RUN cycle inside a sample window."""
    rows = []
    windows = seq.sample_windows()

    class Recorder(ControllerCore):
        def cycle(self, overrun=False):
            k_before = self.app.k_run if self.app.state == RUN else None
            out = super().cycle(overrun)
            if k_before is not None:
                t = k_before * self.period_s
                for w, (a, b, _) in enumerate(windows):
                    if a <= t < b:
                        inp = self.last[0]
                        rows.append((w, tuple(inp.angle_rad[:3]), tuple(inp.pressure_pa[:6])))
            return out

    res = run_lockstep(cfg, str(DBC), lambda bus, codec: Recorder(cfg, bus, codec, reference=seq),
                       max_s=seq.duration_s + cfg["trajectory"]["hold_after_s"] + 5.0, phase_s=phase_s)
    app = res["node"].app
    if app.state != DONE:
        raise IdentificationError(f"the pose sequence did not finish: controller in state {app.state} ({app.reason})")
    return rows


def run_hil(config_path: str, task: str, timeout_s: float, sets=(), sim_sets=(), fw_sets=()) -> dict:
    """Two processes over the configured bus, as `make run` starts them: `sim-hil excavator` and
    `firmware-py run` flying trajectory.task = task.  Returns the controller's RUN cycles read back
    from its MCAP log, [(t_run_s, angles (3), rates (3), chamber pressures (6))]: what it saw
    over the bus, cycle by cycle, and both log paths."""
    from drivers.mcap_read import read_mcap
    from firmware_py.demo import run_demo
    rc, r = run_demo(config_path, [*sets, f"trajectory.task={json.dumps(task)}"], timeout_s=timeout_s, quiet=True,
                     summarise=False, sim_extra=sim_sets, fw_extra=fw_sets)
    fw = r["firmware"]
    if fw["final_state"] != "DONE":
        raise IdentificationError(f"the controller did not finish the {task} task over the bus: "
                                  f"{fw['final_state']} ({fw.get('reason')}); logs {fw.get('log')} {r['sim'].get('log')}")
    log = read_mcap(fw["log"])
    t_run = {c["cycle"]: c["t_run_s"] for _, c in log.topic("/ctrl/control") if "t_run_s" in c}
    cycles = sorted((t_run[i["cycle"]], tuple(i["angle_rad"][:3]), tuple(i["rate_rad_s"][:3]), tuple(i["pressure_pa"][:6]))
                    for _, i in log.topic("/ctrl/inputs") if i["cycle"] in t_run)
    return {"cycles": cycles, "firmware_log": fw["log"], "sim_log": r["sim"]["log"], "log": log,
            "sim_summary": r["sim"]}


def collect_hil(config_path: str, cfg: dict, seq: PoseSequence, sim_sets=(), sets=()) -> list:
    """The pose sequence over the bus; rows as collect_lockstep's, from the controller's log.
    sets: overrides for both processes (a test's own bus port and log folder)."""
    run = run_hil(config_path, "identification_poses", seq.duration_s + cfg["trajectory"]["hold_after_s"] + 60.0,
                  sets=sets, sim_sets=sim_sets)
    windows = seq.sample_windows()
    rows = []
    for t, q, _, p in run["cycles"]:
        for w, (a, b, _) in enumerate(windows):
            if a <= t < b:
                rows.append((w, q, p))
    if len({r[0] for r in rows}) != len(windows):
        raise IdentificationError(f"the controller's log has readings in {len({r[0] for r in rows})} of the "
                                  f"{len(windows)} sample windows ({run['firmware_log']})")
    return rows


def samples_from_rows(cfg: dict, rows: list) -> list:
    """Average each window's readings; torques through the force arms (Eq. 6); and each
    cylinder's creep over the window (force arm times piston speed, the slope of a straight
    line through the window's angles), which the identification's creep drag needs."""
    geo = FrontGeometry.from_config(cfg["machine"])
    period_s = cfg["controller"]["period_s"]
    areas = CylinderAreas.from_config(cfg["machine"])
    limits = PressureLimits(max_pa=cfg["identification"]["pressure_full_scale_pa"])
    out = []
    for w in sorted({r[0] for r in rows}):
        sel = [r for r in rows if r[0] == w]
        q = tuple(sum(r[1][j] for r in sel) / len(sel) for j in range(3))
        for r in sel:   # any single bad reading spoils the pose: refuse it, naming it
            joint_torques(geo, areas, r[1], r[2], limits)
        p = tuple(sum(r[2][i] for r in sel) / len(sel) for i in range(6))
        _, arm = geo.piston_displacements(*q)
        creep = tuple(arm[j] ** 2 * _slope([r[1][j] for r in sel], period_s) for j in range(3))
        out.append((q, joint_torques(geo, areas, q, p, limits), creep))
    return out


def estimate(cfg: dict, rows: list):
    """The batch identification over collected rows, as configured (identification.cond_limit,
    identification.creep_drag)."""
    idc = cfg["identification"]
    return identify(samples_from_rows(cfg, rows), cond_limit=idc["cond_limit"], creep_drag=idc["creep_drag"])


def _history(records: list, until_s: float) -> list:
    """[(t_s into the motion, groups, payload mass kg)] from the controller's payload records."""
    return [(r["t_run_s"], r["groups"], r["mass_kg"]) for r in records if r["t_run_s"] <= until_s]


def track_payload(cfg: dict, plant_cfg: dict, groups0: dict, change: dict, change_at_s: float,
                  bus_wrap=None) -> dict:
    """Lockstep: the controller (cfg) flies the slow motion on the plant (plant_cfg), its online
    payload tracker starting from the empty machine's groups0 and fed every RUN cycle's bus
    readings.  change_at_s into the motion the plant takes the overrides `change` (say, a plant
    variant's payload in the bucket); the controller is not told.  Returns the estimate's
    history [(t_s into the motion, groups, payload mass kg)] and the last payload record.
    bus_wrap: wraps the controller's end of the link (say, sim_hil.lockstep.LateDelivery)."""
    from firmware_py.core import payload_tracker
    from sim_hil.excavator_sim import ExcavatorSim
    motion = slow_motion(cfg)
    if not 0.0 <= change_at_s < motion.duration_s:
        raise IdentificationError(f"identification.recursive.change_at_s = {change_at_s}: must lie within the "
                                  f"slow motion's {motion.duration_s} s")
    period_s = cfg["controller"]["period_s"]
    tracker = payload_tracker(cfg, groups0)
    records = []
    box = {}

    def make_sim(c, bus, codec):
        box["sim"] = ExcavatorSim(c, bus, codec)
        return box["sim"]

    class Loader(ControllerCore):
        """The rig's hand: loads the bucket at the exact cycle (over the bus the simulator does it
        itself, simulation.plant_change_*)."""
        def cycle(self, overrun=False):
            if self.app.state == RUN and "changed" not in box and self.app.k_run * period_s >= change_at_s:
                box["sim"].change_plant(change)
                box["changed"] = self.app.k_run * period_s
            out = super().cycle(overrun)
            if self.payload_record is not None:
                records.append(self.payload_record)
            return out

    def make_node(bus, codec):
        return Loader(cfg, bus if bus_wrap is None else bus_wrap(bus), codec, reference=motion, tracker=tracker)

    res = run_lockstep(plant_cfg, str(DBC), make_node,
                       max_s=motion.duration_s + cfg["trajectory"]["hold_after_s"] + 5.0, make_sim=make_sim)
    app = res["node"].app
    if app.state != DONE:
        raise IdentificationError(f"the slow motion did not finish: controller in state {app.state} ({app.reason})")
    return {"history": _history(records, motion.duration_s), "final": records[-1], "duration_s": motion.duration_s,
            "changed_at_s": box.get("changed")}


def track_payload_hil(config_path: str, cfg: dict, groups0: dict, variant: str, change_at_s: float,
                      sim_sets=(), sets=()) -> dict:
    """track_payload over the bus: the controller flies the slow motion in real time with its
    online tracker on (identification.recursive.online, from groups0); the simulator loads the
    bucket change_at_s after the controller's heartbeat says RUN (simulation.plant_change_*).
    The history is the controller's /ctrl/payload log; the change's time, the simulator's."""
    from drivers.mcap_read import read_mcap
    motion = slow_motion(cfg)
    sim_change = [*sim_sets, f"simulation.plant_change_variant={json.dumps(variant)}",
                  f"simulation.plant_change_after_run_s={json.dumps(change_at_s)}"]
    fw_sets = ["identification.recursive.online=true", f"controller.load_ff.gravity_groups={json.dumps(groups0)}"]
    run = run_hil(config_path, "slow_motion", motion.duration_s + cfg["trajectory"]["hold_after_s"] + 60.0,
                  sets=sets, sim_sets=sim_change, fw_sets=fw_sets)
    events = read_mcap(run["sim_log"]).topic("/sim/plant")
    if not events:
        raise IdentificationError(f"the simulator's log has no plant change ({run['sim_log']})")
    t_ev = events[0][0]
    ctrl = [(t, c["t_run_s"]) for t, c in run["log"].topic("/ctrl/control") if "t_run_s" in c]
    changed_at = min(ctrl, key=lambda tc: abs(tc[0] - t_ev))[1]
    records = [r for _, r in run["log"].topic("/ctrl/payload")]
    if not records:
        raise IdentificationError(f"the controller's log has no payload estimates ({run['firmware_log']})")
    return {"history": _history(records, motion.duration_s), "final": records[-1], "duration_s": motion.duration_s,
            "changed_at_s": changed_at, "change_event": events[0][1], "firmware_log": run["firmware_log"],
            "sim_log": run["sim_log"]}


def converged_at(history: list, truth: dict, tolerance: float, after_s: float = 0.0,
                 until_s: float = float("inf")) -> float | None:
    """The first time from after_s on after which every group stays within tolerance of truth
    up to until_s; None if it never settles."""
    t_in = None
    for t, groups, _ in history:
        if t < after_s or t > until_s:
            continue
        ok = all(abs(groups[n] - truth[n]) <= tolerance * abs(truth[n]) for n in NAMES)
        if not ok:
            t_in = None
        elif t_in is None:
            t_in = t
    return t_in


def payload_truth(plant_cfg: dict, change: dict) -> dict:
    """The payload a change puts in the bucket, from the configurations (never read by the
    tracker): mass and centre in the bucket's frame."""
    before = plant_cfg["machine"]["links"]["bucket"]
    after = with_overrides(plant_cfg, change)["machine"]["links"]["bucket"]
    m = after["mass_kg"] - before["mass_kg"]
    if abs(m) < 1e-9:
        return {"mass_kg": 0.0, "com_m": None}
    return {"mass_kg": m, "com_m": [(after["mass_kg"] * after["com_m"][i] - before["mass_kg"] * before["com_m"][i]) / m
                                    for i in range(2)]}


def recursive_report(cfg: dict, plant_cfg: dict, groups0: dict, hil_config: str | None = None, sim_sets=()) -> dict:
    """The payload-tracking run as configured (identification.recursive), in lockstep or, with
    hil_config, over the bus; scored against the plant's configuration before and after."""
    rc = cfg["identification"]["recursive"]
    variant = rc["change_variant"]
    from drivers.config import named_set
    change = named_set("identification.recursive.change_variant", variant, cfg["plant_variants"], "plant_variants")
    if hil_config:
        run = track_payload_hil(hil_config, cfg, groups0, variant, rc["change_at_s"], sim_sets)
    else:
        run = track_payload(cfg, plant_cfg, groups0, change, rc["change_at_s"])
    t_ch, end, tol = run["changed_at_s"], run["duration_s"], rc["tolerance"]
    before, after = true_parameters(plant_cfg["machine"]), true_parameters(with_overrides(plant_cfg, change)["machine"])

    def worst(groups, truth):
        return max(abs(groups[n] - truth[n]) / abs(truth[n]) for n in NAMES)

    at_change = max((h for h in run["history"] if h[0] < t_ch), key=lambda h: h[0])
    conv = converged_at(run["history"], after, tol, t_ch, end)
    timeline = [{"t_s": t, "after_change_s": t - t_ch, "mass_kg": m, "worst_rel_error": worst(g, before if t < t_ch else after)}
                for t, g, m in run["history"]]
    final = run["history"][-1][1]
    last = run["final"]               # the controller's last payload record
    m, (mx, my) = last["mass_kg"], last["moment_kg_m"]
    fr = plant_cfg["friction"]
    return {
        "mode": "hil" if hil_config else "lockstep",
        "change_variant": variant, "changed_at_s": t_ch, "motion_s": end, "tolerance": tol,
        "converged_after_change_s": None if conv is None else conv - t_ch,
        "before_change_worst_rel_error": worst(at_change[1], before),
        "payload": {"mass_kg": m, "moment_kg_m": [mx, my], "com_m": [mx / m, my / m] if m > 1.0 else None,
                    "true": payload_truth(plant_cfg, change)},
        "groups": {n: {"value": final[n], "true_value": after[n], "rel_error": abs(final[n] - after[n]) / abs(after[n])}
                   for n in NAMES},
        "friction": {j: {**v, "plant_coulomb_n": fr["coulomb_n"][j], "plant_viscous_n_s_m": fr["viscous_n_s_m"][j]}
                     for j, v in last["friction"].items()},
        "samples_used": last["used"], "samples_rejected": last["rejected"], "covariance_resets": last["resets"],
        "timeline": timeline, **{k: run[k] for k in ("firmware_log", "sim_log") if k in run}}


def plot_recursive(rep: dict, path: str) -> None:
    import os
    from firmware_py.plotting import FigureSink
    sink = FigureSink(os.path.dirname(path) or ".")
    plt = sink.plt
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    t = [r["t_s"] for r in rep["timeline"]]
    a1.plot(t, [r["mass_kg"] for r in rep["timeline"]], label="estimate")
    a1.axhline(rep["payload"]["true"]["mass_kg"], color="k", ls="--", lw=0.8, label="loaded (plant config)")
    a1.set_ylabel("payload mass (kg)")
    a2.semilogy(t, [max(r["worst_rel_error"], 1e-4) * 100 for r in rep["timeline"]])
    a2.axhline(rep["tolerance"] * 100, color="r", ls="--", lw=0.8, label=f"{rep['tolerance'] * 100:.0f} %")
    a2.set_ylabel("worst group error (%)")
    a2.set_xlabel("time into the slow motion (s)")
    for ax in (a1, a2):
        ax.axvline(rep["changed_at_s"], color="C3", lw=0.8)
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    conv = rep["converged_after_change_s"]
    a1.set_title(f"payload tracking: bucket loaded at {rep['changed_at_s']:.1f} s ({rep['change_variant']}); "
                 + (f"all groups within {rep['tolerance'] * 100:.0f} % {conv:.1f} s later" if conv is not None else "not converged"),
                 fontsize=9)
    sink.save(fig, os.path.basename(path))


def _slope(values: list, period_s: float) -> float:
    """Least-squares slope of evenly spaced samples (per second); 0 for fewer than two."""
    n = len(values)
    if n < 2:
        return 0.0
    t_mid = (n - 1) / 2.0
    num = sum((k - t_mid) * v for k, v in enumerate(values))
    den = sum((k - t_mid) ** 2 for k in range(n))
    return num / den / period_s


def report(cfg: dict, est, true_cfg: dict | None) -> dict:
    truth = true_parameters(true_cfg["machine"]) if true_cfg else {}
    identified = {}
    for n in NAMES:
        row = {"value": est.theta[n], "std_error": est.std_error[n]}
        if truth:
            row["true_value"] = truth[n]
            row["rel_error"] = abs(est.theta[n] - truth[n]) / abs(truth[n]) if truth[n] else None
        identified[n] = row
    out = {"identified": identified, "condition_number": est.condition_number,
           "residual_rms_nm": est.residual_rms_nm, "poses": est.poses, "links": est.recover(cfg["machine"])}
    if est.drag_n_s_m is not None:
        out["creep_drag_n_s_m"] = {c: {"value": v, "std_error": est.drag_std_error[c]} for c, v in est.drag_n_s_m.items()}
    return out


def write_yaml(path: str, rep: dict, cfg: dict) -> None:
    import yaml
    doc = {"gravity_parameters": {"units": "kg m (first moments)", "model": "paper 003 Eq. 5",
                                  **{n: float(rep["identified"][n]["value"]) for n in NAMES}},
           "std_error": {n: float(rep["identified"][n]["std_error"]) for n in NAMES},
           "condition_number": float(rep["condition_number"]), "poses": rep["poses"],
           "written": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    with open(path, "w") as fh:
        fh.write("# Identified gravity groups (firmware-py identify); load with the controller's\n"
                 "# gravity feed-forward.  P_i / Q_i: see firmware_py/ident/gravity.py\n")
        yaml.safe_dump(doc, fh, sort_keys=False)


def main(argv: list[str]) -> int:
    import argparse
    ap = argparse.ArgumentParser(prog="firmware-py identify",
                                 description="identify the front's gravity parameters from static poses "
                                             "(lockstep, or over the bus with --hil)")
    ap.add_argument("--config", default=str(ROOT / "config" / "excavator.yaml"))
    ap.add_argument("--plant-variant", default="", help="identify on a varied plant (e.g. payload_1500kg)")
    ap.add_argument("--out", default=str(ROOT / "logs" / "gravity_identified.yaml"))
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--recursive", action="store_true",
                    help="then track a payload in slow motion: the bucket is loaded with identification.recursive."
                         "change_variant partway through and the recursive estimate has to follow it")
    ap.add_argument("--plot", default=str(ROOT / "logs" / "payload_tracking.png"), help="with --recursive: the figure")
    ap.add_argument("--hil", action="store_true",
                    help="over the bus in real time (two processes, the configured bus) instead of lockstep")
    a = ap.parse_args(argv)
    from drivers.errors import ConfigError
    try:
        from drivers.config import named_set, output_path
        output_path("--out", a.out)
        if a.recursive:
            output_path("--plot", a.plot)
        cfg = excavator_config.load(a.config)
        variant = named_set("--plant-variant", a.plant_variant, cfg["plant_variants"], "plant_variants")
        plant_cfg = with_overrides(cfg, variant)
        seq = pose_sequence(cfg)
        # the plant runs the variant; the controller is built from the same file (its gains
        # and geometry do not change with a payload)
        sim_sets = [f"{k}={json.dumps(v)}" for k, v in variant.items()]
        rows = collect_hil(a.config, cfg, seq, sim_sets=sim_sets) if a.hil else collect_lockstep(plant_cfg, seq)
        est = estimate(cfg, rows)
        rec = (recursive_report(cfg, plant_cfg, est.theta, hil_config=a.config if a.hil else None, sim_sets=sim_sets)
               if a.recursive else None)
    except (ConfigError, IdentificationError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    rep = report(cfg, est, plant_cfg)
    rep["mode"] = "hil" if a.hil else "lockstep"
    write_yaml(a.out, rep, cfg)
    rep["written"] = a.out
    if rec is not None:
        plot_recursive(rec, a.plot)
        rep["recursive"] = rec
        rep["recursive"]["plot"] = a.plot
    if a.json:
        print(json.dumps(rep, indent=1))
        return 0
    print(f"gravity groups from {est.poses} static poses, {'over the bus' if a.hil else 'lockstep'} "
          f"(condition number {est.condition_number:.0f}, "
          f"torque residual RMS {est.residual_rms_nm:.0f} N m)")
    print(f"{'group':6s} {'identified':>12s} {'std err':>9s} {'true':>12s} {'error':>8s}   meaning")
    from firmware_py.ident.gravity import MEANING
    for n in NAMES:
        r = rep["identified"][n]
        print(f"{n:6s} {r['value']:12.2f} {r['std_error']:9.2f} {r.get('true_value', float('nan')):12.2f} "
              f"{r.get('rel_error', float('nan')) * 100:7.2f} %   {MEANING[n]} (kg m)")
    for link, v in rep["links"].items():
        print(f"{link:6s}: m l = {v['m_l_kg_m']:.1f} kg m, phi = {v['phi_deg']:.2f} deg, "
              f"l = {v['l_m_given_mass']:.3f} m given m = {v['mass_kg_assumed']:.0f} kg "
              f"(masses are not identifiable from static poses)")
    for cyl, v in rep.get("creep_drag_n_s_m", {}).items():
        print(f"{cyl:6s}: seal drag on the hold's creep {v['value']:.3g} +- {v['std_error']:.2g} N s/m")
    print(f"written: {a.out}")
    if rec is not None:
        _print_recursive(rec)
    return 0


def _print_recursive(rec: dict) -> None:
    pl, true = rec["payload"], rec["payload"]["true"]
    print(f"\npayload tracking ({rec['motion_s']:.0f} s of slow motion, {rec['mode']}): the bucket takes "
          f"{rec['change_variant']} ({true['mass_kg']:.0f} kg) at {rec['changed_at_s']:.1f} s; the estimate starts "
          f"from the groups above")
    print(f"  before the change: worst group {rec['before_change_worst_rel_error'] * 100:.2f} % off the empty machine")
    conv = rec["converged_after_change_s"]
    print("  after the change: " + (f"every group within {rec['tolerance'] * 100:.0f} % of the loaded plant "
                                    f"{conv:.1f} s later, and staying"
                                    if conv is not None else f"NOT within {rec['tolerance'] * 100:.0f} % by the end"))
    marks = (0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 10.0)
    for m in marks:
        r = min(rec["timeline"], key=lambda r: abs(r["after_change_s"] - m))
        print(f"    +{m:4.1f} s: mass {r['mass_kg']:7.0f} kg, worst group {r['worst_rel_error'] * 100:7.2f} %")
    com = pl["com_m"]
    print(f"  payload: {pl['mass_kg']:.0f} kg (loaded {true['mass_kg']:.0f}), centre "
          + (f"[{com[0]:.3f}, {com[1]:.3f}] m" if com else "-")
          + (f" (loaded [{true['com_m'][0]:.3f}, {true['com_m'][1]:.3f}])" if true["com_m"] else ""))
    for n, g in rec["groups"].items():
        print(f"  {n}: {g['value']:10.2f}  true {g['true_value']:10.2f}  {g['rel_error'] * 100:6.2f} %")
    for j, f in rec["friction"].items():
        print(f"  {j:6s} friction: Coulomb {f['coulomb_n']:7.0f} N (plant {f['plant_coulomb_n']:.0f}), "
              f"viscous {f['viscous_n_s_m']:8.0f} N s/m (plant {f['plant_viscous_n_s_m']:.0f})")
    print(f"  samples used {rec['samples_used']}, refused {rec['samples_rejected']}, "
          f"covariance resets {rec['covariance_resets']}; figure: {rec['plot']}")
