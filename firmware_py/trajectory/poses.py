"""A sequence of static poses for identification: smooth joint-space moves, each followed by a
hold during which the machine is at rest (paper 003: no-load poses, Eqs. 4-6).

Each segment: a move, a settle under closed-loop control (so the valves do not close on a
moving front and leave it bouncing on its oil columns), then a hold with the valves neutral.
Moves use the quintic 10s^3 - 15s^4 + 6s^5 (zero speed and acceleration at both ends), so a
hold really is static once the hydraulics settle; the last `sample_s` of each hold is where
the identification averages its readings.  During a hold the controller puts the valves in
neutral (see neutral()), so nothing but gravity loads the cylinders.
"""
from __future__ import annotations

from drivers.geometry import FrontGeometry
from firmware_py.trajectory.straight_line import piston_table


def _quintic(s: float) -> float:
    s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


class PoseSequence:
    def __init__(self, geo: FrontGeometry, poses_rad: list, move_s: float, hold_s: float, sample_s: float,
                 settle_s: float = 0.0):
        if len(poses_rad) < 2:
            raise ValueError("a pose sequence needs the start pose and at least one more")
        if not 0.0 < sample_s < hold_s:
            raise ValueError(f"sample_s ({sample_s}) must lie inside hold_s ({hold_s})")
        self.geo = geo
        self.poses = [tuple(p) for p in poses_rad]
        self.move_s, self.hold_s, self.sample_s, self.settle_s = move_s, hold_s, sample_s, settle_s
        self.segment_s = move_s + settle_s + hold_s
        self.duration_s = (len(self.poses) - 1) * self.segment_s
        self.start_x_m, self.start_y_m = geo.tip(*self.poses[0])

    def joints(self, t: float) -> tuple:
        if t <= 0.0:
            return self.poses[0]
        i = min(int(t // self.segment_s), len(self.poses) - 2)
        s = _quintic((t - i * self.segment_s) / self.move_s)
        a, b = self.poses[i], self.poses[i + 1]
        return tuple(a[j] + s * (b[j] - a[j]) for j in range(3))

    def tip(self, t: float) -> tuple:
        return self.geo.tip(*self.joints(t))

    def sample_windows(self) -> list:
        """(t_start, t_end, pose index) of the averaging window at the end of every hold."""
        return [((i + 1) * self.segment_s - self.sample_s, (i + 1) * self.segment_s, i + 1)
                for i in range(len(self.poses) - 1)]

    def neutral(self, t: float) -> bool:
        """True during a hold: the valves go to neutral so the front rests on its sealed
        chambers and the pressures carry gravity alone (the no-load static condition)."""
        return 0.0 < t < self.duration_s and (t % self.segment_s) >= self.move_s + self.settle_s

    def tracking_error_m(self, t: float, tip_x_m: float, tip_y_m: float) -> float:
        """Vertical offset of the tip from where the reference puts it."""
        return tip_y_m - self.tip(t)[1]

    def piston_table(self, period_s: float, extra_s: float = 0.0, dt_s: float = 1e-3) -> list:
        return piston_table(self.geo, self.joints, self.duration_s, period_s, extra_s, dt_s)
