"""The conventional baseline for the compensation experiment (paper 003 names no controller):
per axis, in piston-displacement space,

    u = Kp e + Ki int e + Kd e_dot          (spool fraction; e = l_d - l in m)

with the integral frozen while the output saturates (conditional integration, so a long
saturation does not wind it up).  Feed-forward terms (dead zone, velocity or load feed-forward)
are added by the controller, outside the law.  Same interface as the TDC family; pure maths.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PidGains:
    kp: float        # spool fraction per m
    ki: float        # per m s
    kd: float        # per m/s

    @staticmethod
    def from_config(axis: dict) -> "PidGains":
        return PidGains(axis["kp"], axis["ki"], axis["kd"])


class Pid:
    name = "pid"

    def __init__(self, gains: tuple, period_s: float, delay_cycles: int = 1):
        self.gains = tuple(gains)
        self.period_s = period_s
        self.reset()

    def reset(self) -> None:
        n = len(self.gains)
        self.integral = [0.0] * n
        self.s = [0.0] * n                  # logged like the TDC family's sliding variable: here the integral
        self.saturated = [False] * n

    def update(self, e: list, e_dot: list, l_dd_ref=None, l_dd_prev=None) -> list:
        out = []
        for i, g in enumerate(self.gains):
            if not self.saturated[i]:
                self.integral[i] += e[i] * self.period_s
            self.s[i] = self.integral[i]
            out.append(g.kp * e[i] + g.ki * self.integral[i] + g.kd * e_dot[i])
        return out

    def applied(self, u_applied: list, total=None) -> None:
        """total: the whole command that reached the valve; at +-1 the integral holds still."""
        if total is not None:
            self.saturated = [abs(v) >= 1.0 for v in total]
