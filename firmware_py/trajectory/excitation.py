"""Slow motion for the recursive payload estimate (ident/payload.py): from the start pose, a
quintic move to a centre pose while each joint starts swinging about it, sinusoidally, with its
own period.

  q_j(t) = q0_j + s(t / move_s) shift_j + e(t) amp_j sin(2 pi t / period_j)

s is the quintic 10s^3 - 15s^4 + 6s^5.  The envelope e rises and falls over ramp_s with a
smoothstep, so the motion starts and ends at rest.  Different periods keep the joints out of
step, and the bucket's wide swing carries its absolute angle over ~100 deg.  That range is what
tells a payload's centre along the bucket (P3) from across it (Q3).  Every sample is checked
against the cylinder strokes before a run can use it.
"""
from __future__ import annotations

import math

from drivers.geometry import FrontGeometry
from firmware_py.trajectory.straight_line import piston_table

JOINTS = ("boom", "arm", "bucket")


def _smooth(s: float) -> float:
    s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
    return s * s * (3.0 - 2.0 * s)


def _quintic(s: float) -> float:
    s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


class SlowWaves:
    def __init__(self, geo: FrontGeometry, start_q: tuple, shift_rad, amplitude_rad, period_s, move_s: float,
                 ramp_s: float, duration_s: float, stroke_range=(0.1, 0.9), check_dt_s: float = 0.05):
        if not 0.0 < 2.0 * ramp_s <= duration_s:
            raise ValueError(f"ramp_s ({ramp_s}) must be > 0 and fit twice into duration_s ({duration_s})")
        if not 0.0 <= move_s <= duration_s:
            raise ValueError(f"move_s ({move_s}) must lie within duration_s ({duration_s})")
        if any(p <= 0.0 for p in period_s):
            raise ValueError(f"periods must be > 0 s: {list(period_s)}")
        self.geo = geo
        self.q0 = tuple(start_q)
        self.shift, self.amp = tuple(shift_rad), tuple(amplitude_rad)
        self.omega = tuple(2.0 * math.pi / p for p in period_s)
        self.move_s, self.ramp_s, self.duration_s = move_s, ramp_s, duration_s
        self.start_x_m, self.start_y_m = geo.tip(*self.q0)
        self._check(stroke_range, check_dt_s)

    def envelope(self, t: float) -> float:
        return _smooth(t / self.ramp_s) * _smooth((self.duration_s - t) / self.ramp_s)

    def joints(self, t: float) -> tuple:
        t = min(max(t, 0.0), self.duration_s)
        s = _quintic(t / self.move_s) if self.move_s > 0.0 else 1.0
        e = self.envelope(t)
        return tuple(self.q0[j] + s * self.shift[j] + e * self.amp[j] * math.sin(self.omega[j] * t) for j in range(3))

    def tip(self, t: float) -> tuple:
        return self.geo.tip(*self.joints(t))

    def tracking_error_m(self, t: float, tip_x_m: float, tip_y_m: float) -> float:
        x, y = self.tip(t)
        return math.hypot(tip_x_m - x, tip_y_m - y)

    def piston_table(self, period_s: float, extra_s: float = 0.0, dt_s: float = 1e-3) -> list:
        return piston_table(self.geo, self.joints, self.duration_s, period_s, extra_s, dt_s)

    def _check(self, stroke_range, dt: float) -> None:
        lo, hi = stroke_range
        n = int(self.duration_s / dt) + 1
        for k in range(n):
            t = k * dt
            lengths, _ = self.geo.piston_displacements(*self.joints(t))
            for j, name in enumerate(JOINTS):
                frac = lengths[j] / self.geo.cyl_stroke_m[j]
                if not lo <= frac <= hi:
                    raise ValueError(f"the slow motion puts the {name} cylinder at {frac * 100:.0f} % of its stroke "
                                     f"at t = {t:.2f} s (allowed {lo * 100:.0f}-{hi * 100:.0f} %)")
