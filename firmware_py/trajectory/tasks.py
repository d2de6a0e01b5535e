"""What the controller flies (trajectory.task): the straight line (the default), the static
poses of the gravity identification, or the slow motion of the payload tracker.  Built here
from the configuration, so the real-time service and the lockstep rig fly the same reference."""
from __future__ import annotations

import math

from drivers.geometry import FrontGeometry
from firmware_py.ident.gravity import IdentificationError
from firmware_py.trajectory.excitation import SlowWaves
from firmware_py.trajectory.poses import PoseSequence

TASKS = ("line", "identification_poses", "slow_motion")


def start_pose(cfg: dict) -> tuple:
    """The joints at the line's start: where the simulator puts the front and every task begins."""
    geo = FrontGeometry.from_config(cfg["machine"])
    t = cfg["trajectory"]
    return geo.inverse(t["start_tip_m"][0], t["start_tip_m"][1], math.radians(t["bucket_attitude_deg"]))


def identification_poses(cfg: dict) -> PoseSequence:
    geo = FrontGeometry.from_config(cfg["machine"])
    idc = cfg["identification"]
    poses = [start_pose(cfg)] + [tuple(math.radians(a) for a in p) for p in idc["poses_deg"]]
    for i, q in enumerate(poses[1:]):
        l, _ = geo.piston_displacements(*q)
        for j, name in enumerate(("boom", "arm", "bucket")):
            frac = l[j] / geo.cyl_stroke_m[j]
            if not 0.1 <= frac <= 0.9:
                raise IdentificationError(f"identification.poses_deg[{i}] = {idc['poses_deg'][i]}: the {name} "
                                          f"cylinder would be at {frac * 100:.0f} % of its stroke (allowed 10-90 %)")
    return PoseSequence(geo, poses, idc["move_s"], idc["hold_s"], idc["sample_s"], idc["settle_s"])


def slow_motion(cfg: dict) -> SlowWaves:
    """The slow motion for the recursive estimate (identification.recursive.motion)."""
    geo = FrontGeometry.from_config(cfg["machine"])
    m = cfg["identification"]["recursive"]["motion"]
    try:
        return SlowWaves(geo, start_pose(cfg), [math.radians(a) for a in m["shift_deg"]],
                         [math.radians(a) for a in m["amplitude_deg"]], m["period_s"], m["move_s"], m["ramp_s"],
                         m["duration_s"])
    except ValueError as exc:
        raise IdentificationError(f"identification.recursive.motion: {exc}") from None


def task_reference(cfg: dict):
    """The configured task's reference, or None for the straight line (the controller's own)."""
    task = cfg["trajectory"]["task"]
    if task == "identification_poses":
        return identification_poses(cfg)
    if task == "slow_motion":
        return slow_motion(cfg)
    return None
