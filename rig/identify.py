"""`firmware-py identify`: drive the front through static no-load poses, collect the measured
angles and chamber pressures at rest, identify the gravity groups (paper 003, Eqs. 4-6) and
write them to a YAML file the controller can load.

Lockstep (default): the controller and the simulator in one process, the controller seeing
only what came over the (in-memory) CAN bus — quantised, noisy resolver angles and noisy
pressures — exactly as it would on the rig.  The true values printed beside the estimates
come from the plant's configuration, which the identification never reads.
"""
from __future__ import annotations

import json
import math
import sys
import time

from drivers import excavator_config
from drivers.geometry import FrontGeometry
from firmware_py.core import ControllerCore
from firmware_py.excavator import DONE, RUN
from firmware_py.ident.gravity import (NAMES, CylinderAreas, IdentificationError, PressureLimits, identify,
                                       joint_torques, true_parameters)
from firmware_py.trajectory.poses import PoseSequence
from rig.cells import DBC, ROOT, with_overrides
from sim_hil.lockstep import run_lockstep


def pose_sequence(cfg: dict) -> PoseSequence:
    geo = FrontGeometry.from_config(cfg["machine"])
    t = cfg["trajectory"]
    start = geo.inverse(t["start_tip_m"][0], t["start_tip_m"][1], math.radians(t["bucket_attitude_deg"]))
    idc = cfg["identification"]
    poses = [start] + [tuple(math.radians(a) for a in p) for p in idc["poses_deg"]]
    for i, q in enumerate(poses[1:]):
        l, _ = geo.piston_displacements(*q)
        for j, name in enumerate(("boom", "arm", "bucket")):
            frac = l[j] / geo.cyl_stroke_m[j]
            if not 0.1 <= frac <= 0.9:
                raise IdentificationError(f"identification.poses_deg[{i}] = {idc['poses_deg'][i]}: the {name} "
                                          f"cylinder would be at {frac * 100:.0f} % of its stroke (allowed 10-90 %)")
    return PoseSequence(geo, poses, idc["move_s"], idc["hold_s"], idc["sample_s"], idc["settle_s"])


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
                                 description="identify the front's gravity parameters from static poses (lockstep)")
    ap.add_argument("--config", default=str(ROOT / "config" / "excavator.yaml"))
    ap.add_argument("--plant-variant", default="", help="identify on a varied plant (e.g. payload_1500kg)")
    ap.add_argument("--out", default=str(ROOT / "logs" / "gravity_identified.yaml"))
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    from drivers.errors import ConfigError
    try:
        cfg = excavator_config.load(a.config)
        if a.plant_variant and a.plant_variant not in cfg["plant_variants"]:
            raise ConfigError("--plant-variant", a.plant_variant, "one of " + ", ".join(cfg["plant_variants"]))
        plant_cfg = with_overrides(cfg, cfg["plant_variants"].get(a.plant_variant, {}))
        seq = pose_sequence(cfg)
        # the plant runs the variant; the controller is built from the same file (its gains
        # and geometry do not change with a payload)
        rows = collect_lockstep(plant_cfg, seq)
        est = estimate(cfg, rows)
    except (ConfigError, IdentificationError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    rep = report(cfg, est, plant_cfg)
    write_yaml(a.out, rep, cfg)
    rep["written"] = a.out
    if a.json:
        print(json.dumps(rep, indent=1))
        return 0
    print(f"gravity groups from {est.poses} static poses (condition number {est.condition_number:.0f}, "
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
    return 0
