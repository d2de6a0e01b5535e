"""A digging pass for the compensation experiment (paper 003, Fig. 5): a Cartesian tooth-tip
path with the bucket attitude and the swing angle, turned into joint angles by the inverse
kinematics of the front.

Waypoints [t_s, x_m, y_m, attitude_deg, swing_deg] are joined by cubic Hermite segments whose
tangents are Catmull-Rom (central differences of the neighbours), zero at turning points and
at the first and last waypoint (so no coordinate overshoots its waypoints), so the pass starts and ends at rest and the path, attitude and swing are C1.  Every
sample is checked against the cylinder strokes before a run can use it.
"""
from __future__ import annotations

import math

from drivers.geometry import FrontGeometry
from firmware_py.trajectory.straight_line import piston_table


def _hermite(p0, p1, m0, m1, s):
    s2, s3 = s * s, s * s * s
    return (2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * m0 + (-2 * s3 + 3 * s2) * p1 + (s3 - s2) * m1


class DiggingPass:
    def __init__(self, geo: FrontGeometry, waypoints: list, stroke_margin: float = 0.05, check_dt_s: float = 0.05):
        if len(waypoints) < 2:
            raise ValueError("a digging pass needs at least two waypoints")
        ts = [w[0] for w in waypoints]
        if ts[0] != 0.0 or any(b <= a for a, b in zip(ts, ts[1:])):
            raise ValueError(f"waypoint times must start at 0 and increase: {ts}")
        self.geo = geo
        self.w = [tuple(float(v) for v in w) for w in waypoints]
        self.duration_s = ts[-1]
        n = len(self.w)
        self.tangents = []
        for i in range(n):
            if i in (0, n - 1):
                self.tangents.append((0.0,) * 4)
            else:
                dt = self.w[i + 1][0] - self.w[i - 1][0]
                tan = []
                for k in range(1, 5):
                    before, after = self.w[i][k] - self.w[i - 1][k], self.w[i + 1][k] - self.w[i][k]
                    # a turning point or a flat side keeps a zero tangent: no overshoot
                    tan.append(0.0 if before * after <= 0.0 else (self.w[i + 1][k] - self.w[i - 1][k]) / dt)
                self.tangents.append(tuple(tan))
        self.start_x_m, self.start_y_m = self.w[0][1], self.w[0][2]
        self._check(stroke_margin, check_dt_s)

    def pose(self, t: float) -> tuple:
        """(x_m, y_m, attitude_rad, swing_rad) of the teeth at time t."""
        t = min(max(t, 0.0), self.duration_s)
        i = 0
        while i < len(self.w) - 2 and t > self.w[i + 1][0]:
            i += 1
        a, b = self.w[i], self.w[i + 1]
        h = b[0] - a[0]
        s = (t - a[0]) / h
        v = [_hermite(a[k], b[k], self.tangents[i][k - 1] * h, self.tangents[i + 1][k - 1] * h, s) for k in range(1, 5)]
        return v[0], v[1], math.radians(v[2]), math.radians(v[3])

    def joints(self, t: float) -> tuple:
        x, y, att, _ = self.pose(t)
        return self.geo.inverse(x, y, att)

    def swing_rad(self, t: float) -> float:
        return self.pose(t)[3]

    def tip(self, t: float) -> tuple:
        x, y, _, _ = self.pose(t)
        return x, y

    def tracking_error_m(self, t: float, tip_x_m: float, tip_y_m: float) -> float:
        """Spatial distance of the teeth from where the pass puts them (paper 003, Fig. 8)."""
        x, y = self.tip(t)
        return math.hypot(tip_x_m - x, tip_y_m - y)

    def piston_table(self, period_s: float, extra_s: float = 0.0, dt_s: float = 1e-3) -> list:
        return piston_table(self.geo, self.joints, self.duration_s, period_s, extra_s, dt_s)

    def _check(self, margin: float, dt: float) -> None:
        k = 0
        while k * dt <= self.duration_s:
            t = k * dt
            try:
                q = self.joints(t)
                l, _ = self.geo.piston_displacements(*q)
            except ValueError as exc:
                raise ValueError(f"digging pass at t = {t:.2f} s: {exc}") from None
            for j, name in enumerate(("boom", "arm", "bucket")):
                f = l[j] / self.geo.cyl_stroke_m[j]
                if not margin <= f <= 1.0 - margin:
                    raise ValueError(f"digging pass at t = {t:.2f} s puts the {name} cylinder at {f * 100:.0f} % "
                                     f"of its stroke (allowed {margin * 100:.0f}-{100 - margin * 100:.0f} %)")
            k += 1
