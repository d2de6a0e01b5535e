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

    def step(self, dt: float) -> None:
        """Advance the errors by one period and draw this period's white noise."""
        g = self.rng.gauss
        a = dt / self.tau_v
        for k in range(3):
            self.drift_v[k] += -a * self.drift_v[k] + self.sigma_v * math.sqrt(2.0 * a) * g(0.0, 1.0)
            self.drift_p[k] += (self.drift_v[k] - self.drift_p[k] / self.tau_p) * dt
        self.p = tuple(self.drift_p[k] + self.white_p * g(0.0, 1.0) for k in range(3))
        self.v = tuple(self.drift_v[k] + self.white_v * g(0.0, 1.0) for k in range(3))


class Estimate:
    """The state as the vehicle's estimator reports it: position and velocity with NavError's
    errors, attitude and rates as they are (an EKF's attitude error is small beside these)."""

    def __init__(self, state, err: NavError):
        self.state, self.err = state, err

    @property
    def p(self):
        return tuple(self.state.p[k] + self.err.p[k] for k in range(3))

    @property
    def v(self):
        return tuple(self.state.v[k] + self.err.v[k] for k in range(3))

    @property
    def q(self):
        return self.state.q

    @property
    def w(self):
        return self.state.w
