"""Position control of n aerial manipulators (Wu, Wang et al. 2026), pure: time-delay estimation
(Eq. 7, acceleration from Eq. 15), deviation-coupling errors (Eqs. 8-11), the nonsingular
terminal sliding surface and reaching law (Eqs. 12-13) giving the force of Eq. 14, and the
TDE-based PID the paper compares against; force -> attitude and thrust (Eqs. 19-21).

Per axis k, stacked over the vehicles i = 1..n (local NED, metres, newtons):
  e = p_d - p,  e_s = Psi e,  Psi = I - Theta/n,  e_c = (I + phi Psi) e                 (8-10)
  s = e_c + alpha sig(e_c')^beta                                                        (12)
  f = mbar (p_d'' + alpha^-1 beta^-1 (I + phi Psi)^-1 (sig(e_c')^(2-beta) + s1 s + s2 sig(s)^gamma))
      + f(t-L) - mbar p''(t-L)                                                          (14)
  p''(t-L) = (p - 2 p(t-L) + p(t-2L)) / L^2                                             (15)
(I + phi Psi)^-1 = (I + phi Theta / n) / (1 + phi) for a scalar phi per axis.
The force is what the thrust must produce; TDE absorbs gravity and everything else unknown.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


def sig(x: float, p: float) -> float:
    """sig(x)^p = |x|^p sign(x)."""
    return math.copysign(abs(x) ** p, x) if x else 0.0


@dataclass(frozen=True)
class NtsmGains:
    mbar: tuple          # per axis (x, y, z), kg
    alpha: tuple
    beta: tuple          # 1 < beta < 2
    gamma: tuple         # 0 < gamma < 1
    sigma1: tuple
    sigma2: tuple

    @staticmethod
    def from_config(c: dict) -> "NtsmGains":
        for k, lo, hi in (("beta", 1.0, 2.0), ("gamma", 0.0, 1.0)):
            if not all(lo < v < hi for v in c[k]):
                raise ValueError(f"NTSM {k} = {c[k]}: every entry must lie in ({lo}, {hi})")
        return NtsmGains(*(tuple(c[k]) for k in ("mbar", "alpha", "beta", "gamma", "sigma1", "sigma2")))


@dataclass(frozen=True)
class PidGains:
    mbar: tuple
    kp: tuple
    ki: tuple
    kd: tuple

    @staticmethod
    def from_config(c: dict) -> "PidGains":
        return PidGains(*(tuple(c[k]) for k in ("mbar", "kp", "ki", "kd")))


class _Tde:
    """The delayed force and acceleration of Eq. 7 / Eq. 15 for one vehicle.

    With sample times (the vehicle's own time stamps) the second difference is taken over the
    times the positions were really measured: over a network the newest sample is up to one
    telemetry period old and the spacing jitters, and 1/L^2 = 2500 s^-2 turns a millimetre of
    timing-induced position error into 2.5 m/s^2 of acceleration noise.

    The force sums these estimates: f(t) = ... + f(t-L) - mbar p''(t-L), so each second
    difference's noise cancels in the next only if every one is used once.  A cycle without a
    usable new sample (none came, it is closer than min_spacing_s to the last, or its stamp is
    NaN: the caller judged it unusable) therefore holds the disturbance estimate
    f(t-L) - mbar p''(t-L) as it was (hold_disturbance), not the acceleration, which would be
    counted again against a new f(t-L).  hold_disturbance False is the behaviour before
    2026-12-17 (old recordings' replay)."""

    def __init__(self, L: float):
        self.L = L
        self.p_hist: list = []        # (stamp, p) newest first
        self.f_prev = None
        self.last = (0.0, 0.0, 0.0)
        self.fresh = False            # the last accel_prev gave a new estimate
        self.h = None                 # the last (f(t-L), p''(t-L)) pair of the disturbance estimate
        self.started = False          # a first estimate was made
        self.hold_disturbance = False
        self.min_spacing_s = 0.0

    def accel_prev(self, p, stamp: float | None = None) -> tuple:
        self.fresh = False
        if stamp is None:
            stamp = (self.p_hist[0][0] + self.L) if self.p_hist else 0.0
        elif stamp != stamp:          # NaN: no usable sample this cycle
            return self.last
        if self.p_hist and (stamp <= self.p_hist[0][0] or stamp - self.p_hist[0][0] < self.min_spacing_s):
            return self.last            # no new sample since the last cycle, or too close to it
        self.p_hist = [(stamp, tuple(p))] + self.p_hist[:2]
        if len(self.p_hist) < 3:
            return self.last
        (t0, a), (t1, b), (t2, c) = self.p_hist
        self.last = tuple(2.0 * ((a[k] - b[k]) / (t0 - t1) - (b[k] - c[k]) / (t1 - t2)) / (t0 - t2) for k in range(3))
        self.fresh = True
        return self.last

    def disturbance(self, f_prev: tuple) -> tuple:
        """The (f(t-L), p''(t-L)) pair the disturbance estimate f(t-L) - mbar p''(t-L) is made of:
        this cycle's, or the last one held (see above).  A pair, not the difference, so that the
        law's arithmetic is the same as before to the last bit (replay compares frames exactly)."""
        # held only once a first estimate was made (before it, as before: p'' taken as 0)
        if self.fresh or not (self.hold_disturbance and self.started):
            self.h = (f_prev, self.last)
            self.started |= self.fresh
        return self.h

    def restart(self) -> None:
        """The loop missed cycles: the samples held are not L apart, and without stamps the second
        difference would divide a gap's worth of motion by L^2 (a 0.5 s stall: hundreds of m/s^2).
        The last estimate stands until two new samples are in."""
        self.p_hist = []


class _TdeLaw:
    """What both laws do with their time-delay estimates."""

    tde: list

    def applied(self, forces: list) -> None:
        """What was actually sent (after limits): the f(t-L) of the next step."""
        for i, f in enumerate(forces):
            self.tde[i].f_prev = tuple(f)

    def restart_estimates(self) -> None:
        for t in self.tde:
            t.restart()

    def hold_disturbance_when_no_sample(self, min_spacing_s: float) -> None:
        """Hold the disturbance estimate through a cycle without a usable sample (_Tde)."""
        for t in self.tde:
            t.hold_disturbance, t.min_spacing_s = True, min_spacing_s


class NtsmDcc(_TdeLaw):
    """Eq. 14 for n vehicles; phi = 0 switches the deviation coupling off (Experiment 3)."""

    def __init__(self, gains: list, L: float, phi: float = 1.0, hover_force: list | None = None):
        self.gains = list(gains)
        self.n = len(self.gains)
        self.L = L
        self.phi = phi
        self.tde = [_Tde(L) for _ in range(self.n)]
        # before the first output, f(t-L) is the hover force (a vehicle taken over in flight)
        self.hover_force = hover_force or [(0.0, 0.0, 0.0)] * self.n
        self.s = [[0.0] * 3 for _ in range(self.n)]

    def coupled(self, e: list) -> list:
        """e_c = (I + phi Psi) e per axis; e is [vehicle][axis]."""
        n, phi = self.n, self.phi
        mean = [sum(e[i][k] for i in range(n)) / n for k in range(3)]
        return [[e[i][k] + phi * (e[i][k] - mean[k]) for k in range(3)] for i in range(n)]

    def inverse_coupling(self, x: list) -> list:
        n, phi = self.n, self.phi
        mean = [sum(x[i][k] for i in range(n)) / n for k in range(3)]
        return [[(x[i][k] + phi * mean[k]) / (1.0 + phi) for k in range(3)] for i in range(n)]

    def update(self, p: list, v: list, p_d: list, v_d: list, a_d: list, stamps: list | None = None) -> list:
        """One 20 ms step: force per vehicle (N, NED) from positions/velocities and the references;
        stamps: the time each position was measured (s), if known."""
        e = [[p_d[i][k] - p[i][k] for k in range(3)] for i in range(self.n)]
        de = [[v_d[i][k] - v[i][k] for k in range(3)] for i in range(self.n)]
        ec, dec = self.coupled(e), self.coupled(de)
        inner = []
        for i, g in enumerate(self.gains):
            row = []
            for k in range(3):
                s = ec[i][k] + g.alpha[k] * sig(dec[i][k], g.beta[k])
                self.s[i][k] = s
                row.append(sig(dec[i][k], 2.0 - g.beta[k]) + g.sigma1[k] * s + g.sigma2[k] * sig(s, g.gamma[k]))
            inner.append(row)
        mixed = self.inverse_coupling(inner)
        out = []
        for i, g in enumerate(self.gains):
            self.tde[i].accel_prev(p[i], stamps[i] if stamps else None)
            f_prev, acc_prev = self.tde[i].disturbance(self.tde[i].f_prev or self.hover_force[i])
            f = tuple(g.mbar[k] * (a_d[i][k] + mixed[i][k] / (g.alpha[k] * g.beta[k])) + f_prev[k] - g.mbar[k] * acc_prev[k]
                      for k in range(3))
            out.append(f)
        return out


class TdePid(_TdeLaw):
    """The paper's baseline, a PID on top of the same time-delay estimate.  The paper gives its
    gains (Table 2) but not its equation; vehicle 2's are exactly PX4's default velocity-loop
    gains (MPC_XY_VEL_P/I/D_ACC = 1.8 / 0.4 / 0.2, MPC_Z_VEL_P/I/D_ACC = 4 / 2 / 0, "correction
    acceleration in m/s^2 per m/s velocity error"), so the default form is PX4's: P on the
    velocity error, I on its integral (the position error; taken as e itself, so an initial
    offset is corrected too), D on its derivative (the acceleration error, with p''(t-L) of
    Eq. 15, the estimate the TDE uses anyway):

      velocity (default): f = mbar (p_d'' + kp e' + ki e + kd (p_d'' - p''(t-L))) + f(t-L) - mbar p''(t-L)
      position:           f = mbar (p_d'' + kp e + ki int e + kd e') + f(t-L) - mbar p''(t-L)

    With ideal TDE the position form with kd = 0 (Table 2's z) is s^3 + kp s + ki: unstable for
    any positive gains; the velocity form is (1 + kd) s^2 + kp s + ki, stable."""

    def __init__(self, gains: list, L: float, hover_force: list | None = None, form: str = "velocity"):
        if form not in ("velocity", "position"):
            raise ValueError(f"TDE-PID form {form!r}: expected velocity or position")
        self.gains = list(gains)
        self.n = len(self.gains)
        self.L = L
        self.form = form
        self.tde = [_Tde(L) for _ in range(self.n)]
        self.integral = [[0.0] * 3 for _ in range(self.n)]
        self.hover_force = hover_force or [(0.0, 0.0, 0.0)] * self.n

    def update(self, p, v, p_d, v_d, a_d, stamps: list | None = None) -> list:
        out = []
        velocity = self.form == "velocity"
        for i, g in enumerate(self.gains):
            acc_new = self.tde[i].accel_prev(p[i], stamps[i] if stamps else None)
            # the D term takes the newest estimate; the disturbance pair may be the held one
            f_prev, acc_prev = self.tde[i].disturbance(self.tde[i].f_prev or self.hover_force[i])
            f = []
            for k in range(3):
                e, de = p_d[i][k] - p[i][k], v_d[i][k] - v[i][k]
                if velocity:
                    pid = g.kp[k] * de + g.ki[k] * e + g.kd[k] * (a_d[i][k] - acc_new[k])
                else:
                    self.integral[i][k] += e * self.L
                    pid = g.kp[k] * e + g.ki[k] * self.integral[i][k] + g.kd[k] * de
                f.append(g.mbar[k] * (a_d[i][k] + pid) + f_prev[k] - g.mbar[k] * acc_prev[k])
            out.append(tuple(f))
        return out


def force_to_attitude(f: tuple, yaw: float) -> tuple:
    """Eqs. 19-21 in NED: the thrust (along body -z) must produce f, so body z = -f/|f|:
    roll = asin(u_x sin(yaw) - u_y cos(yaw)), pitch = atan2(u_x cos(yaw) + u_y sin(yaw), u_z),
    u = -f/|f|.  Returns (roll, pitch, |f|)."""
    norm = math.sqrt(sum(c * c for c in f))
    if norm < 1e-9:
        return 0.0, 0.0, 0.0
    ux, uy, uz = (-c / norm for c in f)
    roll = math.asin(max(-1.0, min(1.0, ux * math.sin(yaw) - uy * math.cos(yaw))))
    pitch = math.atan2(ux * math.cos(yaw) + uy * math.sin(yaw), uz)
    return roll, pitch, norm
