"""Follow a payload change while the front moves slowly: recursive least squares with forgetting
on the cylinder torques in motion (paper 003: the gravity model of Eq. 5 identified online).

In motion the measured joint torque (Eq. 6, from the chamber pressures) carries more than gravity:

  tau_j = [M(q) qdd + c(q, qd)]_j + Y_j(q) theta + E_j (Fc_j tanh(v_j / v_s) + Fv_j v_j)

with v_j = E_j qd_j the piston speed and Fc, Fv each seal's Coulomb and viscous friction.  Three
choices make this identifiable in seconds where a free six-group fit on the same data is not
(docs/excavator-experiments.md: a batch fit over a 40 s sweep put Q1 47 % off):

- The unknown is the payload, not six free groups.  A payload rides in the bucket, so with the
  empty machine's groups theta0 known (the static identification) it changes exactly
  P1 by m a1, P2 by m a2, P3 by m x and Q3 by m y, with m its mass and (x, y) its centre in the
  bucket's frame: theta = theta0 + A phi, phi = (m, m x, m y), linear in phi.  Q1 and Q2 keep
  the static identification's values.  With it come the six friction parameters, so 9 in all.
- Both sides pass the same low-pass filter (critically damped, second order).  The oil columns
  ring at a few hertz; filtered, the torques keep the slow gravity-and-friction part.  Because
  the filter is linear, filtering each side's terms sample by sample keeps the equation exact.
- The inertia and Coriolis torques come from the front model (dynamics.FrontModel), evaluated
  every sample from the resolver's rate and its raw difference, and only then filtered.  To first
  order (M changes slowly with q) that is the model's inertia on the filtered acceleration, got
  without differentiating noise into the estimate.  Filtering the rate first and differentiating after
  leaves 0.5-1.5 kN m on the boom: the rate's ringing squared is not the square of its mean.
  The model carries the current payload estimate, rebuilt every model_refresh_s; the payload's
  own rotational inertia is unknown, so it is treated as a point mass.

A payload step (material in, material dumped) shows as a priori errors far above the expected
residual: the payload's covariance then goes back to the prior (_watch_for_change), and the
forgetting's memory starts short again (it grows from memory_s to memory_max_s).

The filters and the acceleration run on the sensors' time base, one step per sensor sample
(update's samples, from the frames' alive counters: Inputs.sample_index).  Over the bus a cycle
can find no new frame and the next one two (the loop's phase drifts against the sensors'), and a
loop the machine stalled sleeps through several samples at once.  A cycle with no new sample is
no step; the samples a stalled loop slept through are filled in on the straight line between the
readings either side, so a stall is not read as a burst of acceleration.  Stepping once per
control period instead, as this tracker first did, cost nothing while the loop kept time, but in
a clean CI run whose controller slept through 76 samples in 30 s (VM stalls) the estimate
reset twice more after it had settled and ended with P3 185 % off; replayed on the sensors'
time base, the same logged readings settle within 2.5 %, as the runs without stalls do (docs/excavator-experiments.md).

A chamber at 0 Pa gauge is a real reading in motion: the low side of a cylinder falls to tank
pressure, the transducer's range floor.  Non-finite, negative or saturated readings are refused
and counted.  A refusal restarts the filters: the gap would otherwise read as a step.
Pure maths: no I/O.
"""
from __future__ import annotations

import copy
import math

import numpy as np

from drivers.geometry import FrontGeometry
from firmware_py.ident.dynamics import FrontModel
from firmware_py.ident.gravity import NAMES, CylinderAreas, IdentificationError, PressureLimits, joint_torques, regressor
from firmware_py.ident.rls import Rls

JOINTS = ("boom", "arm", "bucket")
MAX_FILL = 10          # samples filled in for a stalled loop; beyond (0.1 s at 100 Hz) the filters restart
N_PAYLOAD = 3          # m, m x, m y
N_PARAMS = N_PAYLOAD + 6


class _LowPass:
    """Two cascaded first-order stages (backward Euler) at the same corner: critically damped,
    no overshoot, so a slow torque is not rung by the filter itself."""

    def __init__(self, corner_hz: float, period_s: float):
        w = 2.0 * math.pi * corner_hz * period_s
        self.a = w / (1.0 + w)
        self.s1 = self.s2 = None

    def reset(self) -> None:
        self.s1 = self.s2 = None

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if self.s1 is None:
            self.s1, self.s2 = x.copy(), x.copy()
        self.s1 += self.a * (x - self.s1)
        self.s2 += self.a * (self.s1 - self.s2)
        return self.s2


class PayloadTracker:
    def __init__(self, machine: dict, groups0: dict, period_s: float, settings: dict,
                 full_scale_pa: float = 60.0e6):
        """machine: the controller's datasheet (links, cylinders, geometry); groups0: the empty
        machine's six groups (static identification); settings: identification.recursive."""
        self.machine = machine
        self.geo = FrontGeometry.from_config(machine)
        self.areas = CylinderAreas.from_config(machine)
        self.limits = PressureLimits(min_pa=-1.0, max_pa=full_scale_pa)   # 0 Pa accepted (tank)
        L = machine["links"]
        a1, a2 = L["boom"]["length_m"], L["arm"]["length_m"]
        self.A = np.zeros((6, N_PAYLOAD))
        self.A[0, 0], self.A[2, 0], self.A[4, 1], self.A[5, 2] = a1, a2, 1.0, 1.0
        self.theta0 = np.array([groups0[n] for n in NAMES], dtype=float)
        self.groups0 = dict(groups0)
        self.dt = period_s
        s = settings
        self.v_s = s["friction_speed_m_s"]
        self.w = 1.0 / np.asarray(s["torque_noise_nm"], dtype=float)
        prior = ([s["prior_mass_std_kg"] ** 2] + [s["prior_moment_std_kg_m"] ** 2] * 2
                 + [s["prior_coulomb_std_n"] ** 2] * 3 + [s["prior_viscous_std_n_s_m"] ** 2] * 3)
        self.prior = np.array(prior)
        if s["memory_max_s"] < s["memory_s"]:
            raise IdentificationError(f"identification.recursive.memory_max_s = {s['memory_max_s']}: allowed "
                                      f"memory_s ({s['memory_s']}) or more")
        self.memory_s, self.memory_max_s = s["memory_s"], s["memory_max_s"]
        self.rls = Rls(np.zeros(N_PARAMS), prior, 1.0 - period_s / s["memory_s"], p_max=prior)
        self._memory_from = 0             # samples used at the start or the last reset
        self.reset_sigma = s["reset_sigma"]
        self.reset_after = max(1, round(s["reset_after_s"] / period_s))
        self.reset_holdoff = max(1, round(s["reset_holdoff_s"] / period_s))
        self.resets = 0
        self._over = 0
        self._last_reset = -self.reset_holdoff
        self.last_innovation = np.zeros(3)
        self.lp = _LowPass(s["filter_hz"], period_s)
        self.warmup = max(1, round(s["warmup_s"] / period_s))
        self.refresh = max(1, round(s["model_refresh_s"] / period_s))
        self.model = FrontModel(machine, groups0)
        self.used = self.rejected = 0
        self.filled = 0                   # samples filled in for a stalled loop (update's samples > 1)
        self._since_reset = 0
        self._prev_rate = None
        self._last = None                 # the last accepted reading, where a fill starts

    # -- estimates ------------------------------------------------------------------------
    def groups(self) -> dict:
        return dict(zip(NAMES, map(float, self.theta0 + self.A @ self.rls.theta[:N_PAYLOAD])))

    def payload(self) -> dict:
        m, mx, my = map(float, self.rls.theta[:N_PAYLOAD])
        std = self.rls.std()
        out = {"mass_kg": m, "mass_std_kg": float(std[0]), "moment_kg_m": [mx, my],
               "moment_std_kg_m": [float(std[1]), float(std[2])]}
        out["com_m"] = [mx / m, my / m] if m > 1.0 else None     # bucket frame, from its pin
        return out

    def friction(self) -> dict:
        th = self.rls.theta
        return {j: {"coulomb_n": float(th[3 + i]), "viscous_n_s_m": float(th[6 + i])} for i, j in enumerate(JOINTS)}

    # -- one sample -----------------------------------------------------------------------
    def update(self, q: tuple, rate_rad_s: tuple, chamber_pa: tuple, samples: int = 1) -> bool:
        """One control period's reading, `samples` sensor samples after the previous one (the
        sensors' own count).  0: nothing new, nothing done.  More than 1: the samples in between
        are filled in on the straight line from the last reading (at most MAX_FILL of them; a
        longer gap restarts the filters, as a refused reading does).  False when the reading
        was refused (bad pressure reading)."""
        if samples <= 0:
            return True
        if samples > 1 and self._last is not None:
            if samples - 1 > MAX_FILL:
                self._restart()
            else:
                q0, r0, p0 = self._last
                for k in range(1, samples):
                    f = k / samples
                    self._step(tuple(a + f * (b - a) for a, b in zip(q0, q)),
                               tuple(a + f * (b - a) for a, b in zip(r0, rate_rad_s)),
                               tuple(a + f * (b - a) for a, b in zip(p0, chamber_pa)))
                    self.filled += 1
        return self._step(q, rate_rad_s, chamber_pa)

    def _restart(self) -> None:
        self.lp.reset()
        self._since_reset = 0
        self._prev_rate = None
        self._last = None

    def _step(self, q: tuple, rate_rad_s: tuple, chamber_pa: tuple) -> bool:
        """One sensor sample."""
        try:
            tau = np.array(joint_torques(self.geo, self.areas, q, chamber_pa, self.limits))
        except IdentificationError:
            self.rejected += 1
            self._restart()
            return False
        self._last = (q, rate_rad_s, chamber_pa)
        rate = np.asarray(rate_rad_s, dtype=float)
        qdd = (rate - self._prev_rate) / self.dt if self._prev_rate is not None else np.zeros(3)
        self._prev_rate = rate
        Y = regressor(*q)
        dyn = np.array(self.model.inertial_torques(q, rate, qdd))
        y = tau - Y @ self.theta0 - dyn
        _, E = self.geo.piston_displacements(*q)
        X = np.zeros((3, N_PARAMS))
        X[:, :N_PAYLOAD] = Y @ self.A
        for j in range(3):
            v = E[j] * rate[j]
            X[j, 3 + j] = E[j] * math.tanh(v / self.v_s)
            X[j, 6 + j] = E[j] * v
        z = self.lp(np.concatenate([y, X.ravel()]))
        self._since_reset += 1
        if self._since_reset <= self.warmup:        # the filter still remembers its first sample
            return True
        yf, Xf = z[:3], z[3:].reshape(3, N_PARAMS)
        self.last_innovation = (yf - Xf @ self.rls.theta) * self.w     # a priori, in noise units
        self._watch_for_change()
        # the memory grows a second a second from memory_s at a start or reset to memory_max_s:
        # short while the estimate is far off, long once it has settled (a fixed 1.5 s let the
        # settled estimate follow the residual's slow wander; a fixed 10 s kept the transient
        # after a step for too long: README)
        memory = min(self.memory_max_s, self.memory_s + (self.used - self._memory_from) * self.dt)
        self.rls.lam = 1.0 - self.dt / memory
        for j in range(3):
            self.rls.update(Xf[j] * self.w[j], yf[j] * self.w[j], forget=(j == 2))
        self.used += 1
        if self.used % self.refresh == 0:
            self._refresh_model()
        return True

    def _watch_for_change(self) -> None:
        """A step in the payload (material in, material dumped) shows as an a priori error far
        above the noise on some joint, sample after sample.  Forgetting alone would take several
        memory lengths to walk there, the friction terms soaking up part of the step on the way;
        so the payload's covariance goes back to the prior and the estimate re-converges as
        from a fresh start, the friction kept.  While the errors stay large the reset repeats,
        at most once per reset_holdoff_s: the first seconds after a step are the front's own
        transient (it sags, the controller catches it), and what the estimate learnt from them
        is better forgotten once the inertia model carries the new mass."""
        if float(np.max(np.abs(self.last_innovation))) > self.reset_sigma:
            if self._over == 0:        # the friction as it was before the step began
                self._fric_before = (self.rls.theta[N_PAYLOAD:].copy(), self.rls.P[N_PAYLOAD:, N_PAYLOAD:].copy())
            self._over += 1
        else:
            self._over = 0
        if self._over >= self.reset_after and self.used - self._last_reset >= self.reset_holdoff:
            # while the step went undetected the friction terms took up part of it: put them back
            theta_f, P_f = self._fric_before
            self.rls.theta[N_PAYLOAD:] = theta_f
            P = np.zeros_like(self.rls.P)
            P[:N_PAYLOAD, :N_PAYLOAD] = np.diag(self.prior[:N_PAYLOAD])
            P[N_PAYLOAD:, N_PAYLOAD:] = P_f
            self.rls.P = P
            self.resets += 1
            self._last_reset = self._memory_from = self.used
            self._over = 0

    def _refresh_model(self) -> None:
        """The front model with the payload as estimated so far (a point mass in the bucket)."""
        m, mx, my = map(float, self.rls.theta[:N_PAYLOAD])
        if m <= 1.0:
            self.model = FrontModel(self.machine, self.groups0)
            return
        # before the bucket has swung far, its moment is poorly known and can read metres off;
        # a payload lies inside the bucket, so the model puts it no further out than the bucket's
        # length (an inertia built on a wild centre would corrupt the next estimates)
        mach = {"links": copy.deepcopy(self.machine["links"])}
        b = mach["links"]["bucket"]
        r_max = b["length_m"]
        r = math.hypot(mx, my) / m
        if r > r_max:
            mx, my = mx * r_max / r, my * r_max / r
        m3, (x3, y3) = b["mass_kg"], b["com_m"]
        cx, cy = (m3 * x3 + mx) / (m3 + m), (m3 * y3 + my) / (m3 + m)
        b["izz_com_kg_m2"] = (b["izz_com_kg_m2"] + m3 * ((x3 - cx) ** 2 + (y3 - cy) ** 2)
                              + m * ((mx / m - cx) ** 2 + (my / m - cy) ** 2))
        b["mass_kg"], b["com_m"] = m3 + m, [cx, cy]
        g = dict(self.groups())
        g["P3"], g["Q3"] = self.theta0[4] + mx, self.theta0[5] + my
        self.model = FrontModel(mach, g)
