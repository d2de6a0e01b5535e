"""Straight-line bucket-tip reference (Lee & Chang 2002, section 4.2, Eqs. 27-29).

The tip runs `distance_m` along a task surface inclined `incline_deg` (positive: the surface
rises away from the machine), from the stretched start towards the machine, with the bucket
attitude held constant.  Speed profile: raised-cosine ramps of `ramp_s` and a constant middle,
so acceleration is continuous; peak speed = distance / (duration - ramp) = 0.571 m/s for
4 m in 8 s with 1 s ramps (average 0.5 m/s as in the paper).
"""
from __future__ import annotations

import math

from drivers.geometry import FrontGeometry


class SpeedProfile:
    def __init__(self, distance_m: float, duration_s: float, ramp_s: float):
        self.distance_m, self.duration_s, self.ramp_s = distance_m, duration_s, ramp_s
        self.v_max_m_s = distance_m / (duration_s - ramp_s)

    def at(self, t: float) -> tuple[float, float, float]:
        """(path position m, speed m/s, acceleration m/s^2) at time t."""
        T, R, v = self.duration_s, self.ramp_s, self.v_max_m_s
        if t <= 0.0:
            return 0.0, 0.0, 0.0
        if t >= T:
            return self.distance_m, 0.0, 0.0
        if R > 0.0 and t < R:
            w = math.pi / R
            return v * (t / 2 - math.sin(w * t) / (2 * w)), v * (1 - math.cos(w * t)) / 2, v * w * math.sin(w * t) / 2
        if R > 0.0 and t > T - R:
            s, sd, sdd = self.at(T - t)
            return self.distance_m - s, sd, -sdd
        return v * (t - R / 2), v, 0.0


class StraightLine:
    def __init__(self, geo: FrontGeometry, traj: dict):
        self.geo = geo
        self.start_x_m, self.start_y_m = traj["start_tip_m"]
        a = math.radians(traj["incline_deg"])
        self.dir_x, self.dir_y = -math.cos(a), -math.sin(a)   # towards the machine, along the surface
        self.normal_x, self.normal_y = -self.dir_y, self.dir_x  # unit normal, + away from the surface side
        if self.normal_y < 0:
            self.normal_x, self.normal_y = -self.normal_x, -self.normal_y
        self.cos_incline = math.cos(a)
        self.attitude_rad = math.radians(traj["bucket_attitude_deg"])
        self.profile = SpeedProfile(traj["distance_m"], traj["duration_s"], traj["ramp_s"])
        self.duration_s = traj["duration_s"]

    def tip(self, t: float) -> tuple[float, float]:
        s = self.profile.at(t)[0]
        return self.start_x_m + s * self.dir_x, self.start_y_m + s * self.dir_y

    def joints(self, t: float) -> tuple[float, float, float]:
        x, y = self.tip(t)
        return self.geo.inverse(x, y, self.attitude_rad)

    def normal_error_m(self, tip_x_m: float, tip_y_m: float) -> float:
        """Signed distance of a tip position from the line, normal to the task surface (+ above)."""
        return (tip_x_m - self.start_x_m) * self.normal_x + (tip_y_m - self.start_y_m) * self.normal_y

    def vertical_error_m(self, tip_x_m: float, tip_y_m: float) -> float:
        """Signed vertical (plumb) distance of the tip above the line, as the paper's figures plot it;
        equal to the normal distance on the level line, 1/cos(incline) times it on a slope."""
        return self.normal_error_m(tip_x_m, tip_y_m) / self.cos_incline

    def tracking_error_m(self, t: float, tip_x_m: float, tip_y_m: float) -> float:
        return self.normal_error_m(tip_x_m, tip_y_m)

    def piston_table(self, period_s: float, extra_s: float = 0.0, dt_s: float = 1e-3):
        return piston_table(self.geo, self.joints, self.duration_s, period_s, extra_s, dt_s)


def piston_table(geo: FrontGeometry, joints, duration_s: float, period_s: float, extra_s: float = 0.0,
                 dt_s: float = 1e-3) -> list:
    """Per-cycle piston reference [(l, l_dot, l_ddot) per joint] for k = 0 .. (duration+extra)/T,
    from a joint-angle reference joints(t).

    Derivatives by central differences over dt_s: the reference is smooth, so the O(dt^2)
    error (~1e-9 m/s^2 here) is far below anything the loop resolves.
    """
    n = int(round((duration_s + extra_s) / period_s)) + 1
    table = []
    for k in range(n):
        t = k * period_s
        lm = geo.piston_displacements(*joints(t - dt_s))[0]
        l0 = geo.piston_displacements(*joints(t))[0]
        lp = geo.piston_displacements(*joints(t + dt_s))[0]
        table.append(tuple((l0[j], (lp[j] - lm[j]) / (2 * dt_s), (lp[j] - 2 * l0[j] + lm[j]) / dt_s ** 2)
                           for j in range(3)))
    return table


def joint_table(joints, duration_s: float, period_s: float, extra_s: float = 0.0, dt_s: float = 1e-3) -> list:
    """Per-cycle joint reference [(q, q_dot, q_ddot)] (3-tuples each) from joints(t), central
    differences as in piston_table."""
    n = int(round((duration_s + extra_s) / period_s)) + 1
    out = []
    for k in range(n):
        t = k * period_s
        qm, q0, qp = joints(t - dt_s), joints(t), joints(t + dt_s)
        out.append((tuple(q0), tuple((qp[j] - qm[j]) / (2 * dt_s) for j in range(3)),
                    tuple((qp[j] - 2 * q0[j] + qm[j]) / dt_s ** 2 for j in range(3))))
    return out
