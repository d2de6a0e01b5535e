"""Recursive least squares with exponential forgetting, one scalar equation at a time.

Shared by the static-torque RLS (gravity.RecursiveGravity) and the payload tracker in slow
motion (payload.PayloadTracker).  Pure maths, no I/O.
"""
from __future__ import annotations

import numpy as np


class Rls:
    """theta minimising sum_k lambda^(n-k) (y_k - phi_k theta)^2 plus the prior's term.

    p_max: per-parameter cap on the covariance's diagonal.  With forgetting, a direction the data
    stop exciting has its covariance grow without bound (wind-up) and the next sample then throws
    that parameter about; capping the diagonal at the prior's variance keeps it no less certain
    than it was before any data."""

    def __init__(self, theta0, p0_diag, forgetting: float, p_max=None):
        if not 0.0 < forgetting <= 1.0:
            raise ValueError(f"forgetting factor {forgetting}: allowed 0 < lambda <= 1")
        self.theta = np.array(theta0, dtype=float)
        self.P = np.diag(np.asarray(p0_diag, dtype=float))
        self.lam = forgetting
        self.p_max = None if p_max is None else np.asarray(p_max, dtype=float)

    def update(self, phi, y: float, forget: bool = True) -> None:
        """One equation y = phi theta.  forget=False for all but the last equation of a sample
        that brings several, so the memory is counted in samples, not equations."""
        phi = np.asarray(phi, dtype=float)
        lam = self.lam if forget else 1.0
        Pphi = self.P @ phi
        gain = Pphi / (lam + phi @ Pphi)
        self.theta = self.theta + gain * (y - phi @ self.theta)
        P = (self.P - np.outer(gain, Pphi)) / lam
        P = 0.5 * (P + P.T)
        if self.p_max is not None:
            d = np.diag(P)
            over = d > self.p_max
            if over.any():
                s = np.ones_like(d)
                s[over] = np.sqrt(self.p_max[over] / d[over])
                P = P * np.outer(s, s)          # congruence: stays positive definite
        self.P = P

    def std(self) -> np.ndarray:
        return np.sqrt(np.maximum(np.diag(self.P), 0.0))
