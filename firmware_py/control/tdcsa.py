"""Time-delay control and its switching-action variants (Lee & Chang 2002), per axis i in
piston-displacement space (l in m, u dimensionless spool command in [-1, 1]):

  TDC (6):        u(t) = Mbar [l_dd_d + Kv e_d + Kp e] + u(t-L) - Mbar l_dd(t-L)
  TDCSA (9, 15):  u(t) = <TDC> + Kw sat(s/phi)                     sat of Eq. 14
    PD surface:        s = e_d + lambda e                            (section 3.1.4)
    integral surface:  s = e_d + Kv e + Kp int_0^t e - e_d(0) - Kv e(0)   (11)
  Kv = 2 zeta omega, Kp = omega^2                                   (30)

with e = l_d - l and L = delay_cycles control periods (one by default; a faster loop keeps
L near the valve's own lag by looking several cycles back, so the estimate's dynamics do not
change with the sampling rate).  u(t-L) is the law's part of what actually
reached the valve (total after clamping minus the compensators), so a saturated output does
not wind the time-delay estimate up.  The PD surface's slope is lambda = Kv, so the two
surfaces differ only by the integral term and share Kw and phi, as in the paper's comparison.
Pure maths: no I/O, no clock, plain floats.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from firmware_py.control.pid import Pid


@dataclass(frozen=True)
class AxisGains:
    mbar: float      # s^2/m
    kv: float        # 1/s
    kp: float        # 1/s^2
    kw: float        # switching gain (spool fraction)
    phi: float       # boundary layer of sat(), in the units of s (m/s)

    @staticmethod
    def from_config(axis: dict) -> "AxisGains":
        w, z = axis["omega_rad_s"], axis["zeta"]
        return AxisGains(axis["mbar_s2_m"], 2.0 * z * w, w * w, axis["kw"], axis["phi"])


def sat(x: float) -> float:
    """Eq. 14 with the boundary layer already divided out."""
    return -1.0 if x < -1.0 else (1.0 if x > 1.0 else x)


class Tdc:
    """Eq. 6: no switching action (s is kept at 0 for the logs)."""
    name = "tdc"

    def __init__(self, gains: tuple, period_s: float, delay_cycles: int = 1):
        self.gains = tuple(gains)
        self.period_s = period_s
        self.delay_cycles = delay_cycles
        self.reset()

    def reset(self) -> None:
        n = len(self.gains)
        self.u_hist = deque([[0.0] * n] * self.delay_cycles, maxlen=self.delay_cycles)  # applied u, oldest first
        self.s = [0.0] * n
        self.started = False

    @property
    def u_prev(self) -> list:
        """u(t - L) as applied."""
        return self.u_hist[0]

    def _surface(self, i: int, g: AxisGains, e: float, e_dot: float) -> float:
        return 0.0

    def _switching(self, g: AxisGains, s: float) -> float:
        return 0.0

    def _start(self, e: list, e_dot: list) -> None:
        pass

    def _advance(self, e: list) -> None:
        pass

    def update(self, e: list, e_dot: list, l_dd_ref: list, l_dd_prev: list) -> list:
        """One control step; returns u per axis.  Call applied() with what reached the valves."""
        if not self.started:
            self._start(e, e_dot)
            self.started = True
        out = []
        u_prev = self.u_hist[0]
        for i, g in enumerate(self.gains):
            s = self._surface(i, g, e[i], e_dot[i])
            self.s[i] = s
            out.append(g.mbar * (l_dd_ref[i] + g.kv * e_dot[i] + g.kp * e[i]) + u_prev[i]
                       - g.mbar * l_dd_prev[i] + self._switching(g, s))
        self._advance(e)
        return out

    def applied(self, u_applied: list, total=None) -> None:
        self.u_hist.append(list(u_applied))


class TdcsaPdss(Tdc):
    """Eq. 9 with Eq. 14's saturation on the PD-type surface s = e_d + lambda e, lambda = Kv."""
    name = "tdcsa_pdss"

    def _surface(self, i, g, e, e_dot):
        return e_dot + g.kv * e

    def _switching(self, g, s):
        return g.kw * sat(s / g.phi)


class TdcsaIss(TdcsaPdss):
    """Eqs. 11 and 15: the integral surface, zero at the start, whose derivative is the desired
    error dynamics.  Beyond the paper: the integral stands still while the valve command is
    saturated (conditional integration, as the PID's).  A link held back by its pump piles up
    error there, the surface carries it past the moment the load lets go, and the switching
    action then drives the link beyond its reference; on the weak-pump variant, with the arm at
    full stroke for 1 s dragging the teeth up the +30 degree slope, that overshoot was the 4.7-5.0 cm
    tip error of the one cell outside +-4 cm."""
    name = "tdcsa_iss"

    def reset(self) -> None:
        super().reset()
        n = len(self.gains)
        self.integral = [0.0] * n        # int_0^t e, while the command is not saturated
        self.s0 = [0.0] * n              # e_d(0) + Kv e(0)
        self.saturated = [False] * n     # |u| >= 1 in the last command sent

    def applied(self, u_applied: list, total=None) -> None:
        super().applied(u_applied, total)
        if total is not None:
            self.saturated = [abs(v) >= 1.0 for v in total]

    def _start(self, e, e_dot):
        for i, g in enumerate(self.gains):
            self.s0[i] = e_dot[i] + g.kv * e[i]

    def _surface(self, i, g, e, e_dot):
        return e_dot + g.kv * e + g.kp * self.integral[i] - self.s0[i]

    def _advance(self, e):
        T = self.period_s
        for i in range(len(self.gains)):
            if not self.saturated[i]:
                self.integral[i] += e[i] * T


LAWS = {cls.name: cls for cls in (Tdc, TdcsaPdss, TdcsaIss, Pid)}


def make_law(name: str, gains: tuple, period_s: float, delay_cycles: int = 1):
    return LAWS[name](gains, period_s, delay_cycles)
