"""Dead-zone and start-up time-lag compensators (Lee & Chang 2002, Eqs. 25-26, Fig. 7).

u = u_tdcsa + u_comp1 + u_comp2
  u_comp1: the spool overlap (dead zone) added in the direction of u_tdcsa.  A pure sign()
           chatters when u_tdcsa hovers around zero at rest, so the step is blended in
           linearly over |u_tdcsa| < band (band -> 0 gives the paper's constant).
  u_comp2: boom and arm only.  A constant in the direction of the first commanded motion,
           held from the start of the run until the link is seen moving (piston speed over a
           threshold) or, where pressures are used, until the pump pressure exceeds the loaded
           chamber's by a margin (the Chang & Lee 2002 variant the paper mentions); then decayed
           exponentially to zero; once released it stays off.
"""
from __future__ import annotations

import math


def deadzone_comp(u_tdcsa: float, deadzone: float, band: float) -> float:
    x = u_tdcsa / band
    return deadzone * (-1.0 if x < -1.0 else (1.0 if x > 1.0 else x))


class LagCompensator:
    def __init__(self, magnitude: float, release_speed_m_s: float, decay_s: float, period_s: float):
        self.magnitude = magnitude
        self.release_speed = release_speed_m_s
        self.decay_per_cycle = math.exp(-period_s / decay_s)
        self.direction = 0.0
        self.level = 0.0
        self.released = False

    def start(self, direction: float) -> None:
        """Arm for a new run; direction = sign of the first desired piston motion."""
        self.direction = 1.0 if direction > 0 else (-1.0 if direction < 0 else 0.0)
        self.level = self.magnitude
        self.released = False

    def update(self, piston_speed_m_s: float, supply_ready: bool = False) -> float:
        if not self.released and (supply_ready or abs(piston_speed_m_s) > self.release_speed):
            self.released = True
        if self.released:
            self.level *= self.decay_per_cycle
        return self.direction * self.level


class PressureDamping:
    """Dynamic pressure feedback (beyond the paper): u_dpf = -k HPF(p_load), per axis.

    A link on two oil columns is a lightly damped mass-spring (the boom bounces at 3-4 Hz here,
    chamber pressures swinging in antiphase) and a near-closed valve adds almost no damping.  The
    load pressure p_load = p_head - (A_rod / A_head) p_rod, high-passed so that a static load
    (gravity, the soil) is not fed back, steers the spool like a larger flow-pressure coefficient
    of the valve: it opens towards the side whose pressure is rising.  k in spool fraction per
    MPa, first-order high-pass of corner f_c.  Pure: no I/O.
    """

    def __init__(self, rod_to_head_area: tuple, period_s: float):
        self.ratio = tuple(rod_to_head_area)
        self.period_s = period_s
        self.gain_per_mpa = (0.0,) * len(self.ratio)
        self.a = 0.0
        self.last = None
        self.out = [0.0] * len(self.ratio)

    def configure(self, gain_per_mpa: tuple, corner_hz: float) -> None:
        self.gain_per_mpa = tuple(gain_per_mpa)
        tau = 1.0 / (2.0 * math.pi * corner_hz)
        self.a = tau / (tau + self.period_s)

    def _load_mpa(self, pressure_pa) -> list:
        return [(pressure_pa[2 * j] - self.ratio[j] * pressure_pa[2 * j + 1]) * 1e-6 for j in range(len(self.ratio))]

    def reset(self, pressure_pa) -> None:
        self.last = self._load_mpa(pressure_pa)
        self.hp = [0.0] * len(self.ratio)

    def update(self, pressure_pa) -> list:
        """pressure_pa: (head, rod) per axis, in axis order (further entries ignored)."""
        x = self._load_mpa(pressure_pa)
        if self.last is None:
            self.reset(pressure_pa)
        a = self.a
        for j in range(len(x)):
            self.hp[j] = a * (self.hp[j] + x[j] - self.last[j])
            self.out[j] = -self.gain_per_mpa[j] * self.hp[j]
        self.last = x
        return self.out
