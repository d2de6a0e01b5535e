"""What a vehicle reports is its navigation estimate, not the truth (pure, seeded).

A GPS-aided EKF's local position is smooth (the output predictor integrates the IMU) and its error
is mostly slow: a velocity error that wanders (first-order Gauss-Markov, sigma and correlation
time) and a position error that integrates it while the GPS fixes pull it back (time constant),
plus a little white noise on both.  Time-correlated errors hardly change the second difference
of Eq. 15; the white part is what the time-delay estimate amplifies by 1/L^2.  All values are
assumptions ([A] in config/aerial.yaml); zeros give the truth.
"""
from __future__ import annotations

import math
import random


class NavError:
    def __init__(self, rng: random.Random, spec: dict):
        self.rng = rng
        self.sigma_v = spec["velocity_drift_m_s"]
        self.tau_v = spec["velocity_drift_tau_s"]
        self.tau_p = spec["position_pull_tau_s"]
        self.white_p = spec["position_white_m"]
        self.white_v = spec["velocity_white_m_s"]
        self.drift_v = [0.0, 0.0, 0.0]
        self.drift_p = [0.0, 0.0, 0.0]
        self.p = (0.0, 0.0, 0.0)       # this period's error, position and velocity
        self.v = (0.0, 0.0, 0.0)
        self._dt = self._a = self._kick = None

    def step(self, dt: float) -> None:
        """Advance the errors by one period and draw this period's white noise."""
        g = self.rng.gauss
        if dt != self._dt:                      # the period's constants, once (the same products)
            self._dt, self._a = dt, dt / self.tau_v
            self._kick = self.sigma_v * math.sqrt(2.0 * self._a)
        a, kick, tau_p, dv, dp = self._a, self._kick, self.tau_p, self.drift_v, self.drift_p
        for k in range(3):
            dv[k] += -a * dv[k] + kick * g(0.0, 1.0)
            dp[k] += (dv[k] - dp[k] / tau_p) * dt
        wp, wv = self.white_p, self.white_v
        self.p = (dp[0] + wp * g(0.0, 1.0), dp[1] + wp * g(0.0, 1.0), dp[2] + wp * g(0.0, 1.0))
        self.v = (dv[0] + wv * g(0.0, 1.0), dv[1] + wv * g(0.0, 1.0), dv[2] + wv * g(0.0, 1.0))


class Estimate:
    """The state as the vehicle's estimator reports it: position and velocity with NavError's
    errors, attitude and rates as they are (an EKF's attitude error is small beside these)."""

    def __init__(self, state, err: NavError):
        self.state, self.err = state, err

    @property
    def p(self):
        p, e = self.state.p, self.err.p
        return (p[0] + e[0], p[1] + e[1], p[2] + e[2])

    @property
    def v(self):
        v, e = self.state.v, self.err.v
        return (v[0] + e[0], v[1] + e[1], v[2] + e[2])

    @property
    def q(self):
        return self.state.q

    @property
    def w(self):
        return self.state.w
