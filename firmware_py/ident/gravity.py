"""Gravity parameters of the front from no-load poses (paper 003, Eqs. 4-6), batch and recursive.

Joint torque from gravity, absolute link angles a1 = q1, a12 = q1 + q2, a123 = q1 + q2 + q3
(counter-clockwise positive; every link's centre of mass at distance l_i, angle phi_i from
its proximal pin along the link), is linear in six parameter groups (Eq. 5):

  tau_1 / g = P1 cos a1 - Q1 sin a1 + P2 cos a12 - Q2 sin a12 + P3 cos a123 - Q3 sin a123
  tau_2 / g =                          P2 cos a12 - Q2 sin a12 + P3 cos a123 - Q3 sin a123
  tau_3 / g =                                                    P3 cos a123 - Q3 sin a123

  P1 = m1 l1 cos phi1 + (m2 + m3) a1,  Q1 = m1 l1 sin phi1
  P2 = m2 l2 cos phi2 + m3 a2,         Q2 = m2 l2 sin phi2
  P3 = m3 l3 cos phi3,                 Q3 = m3 l3 sin phi3           (a1, a2: boom, arm lengths)

Measured side (Eq. 6): cylinder force f = p_head A_head - p_rod A_rod, joint torque
tau = f E with E = d(cylinder length)/d(joint angle), the force arm of the pin geometry.
Creep: with the valves in neutral a loaded piston still creeps (cross-piston leakage lets oil
from the loaded chamber past the seal), and the seal drags on it, so part of the load is carried
by friction and the static torque is biased (0.1 mm/s of creep is 100-300 N m at the arm, 10 %
of Q2).  Given each pose's measured piston creep speed v_j, the drag is identified with the
groups: tau_j = Y_j theta + c_j E_j v_j, one drag coefficient c_j (N s/m) per cylinder.
Static gravity data identify exactly these six groups; the masses themselves are not
identifiable from them (a mass change at a fixed first moment leaves every torque unchanged),
so m_i, l_i, phi_i are recovered link by link from the outermost in, given the masses.
Pure maths: no I/O.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drivers.errors import HilError

G = 9.81
NAMES = ("P1", "Q1", "P2", "Q2", "P3", "Q3")
DRAG_NAMES = ("boom", "arm", "bucket")
MEANING = {"P1": "m1 l1 cos(phi1) + (m2 + m3) a1", "Q1": "m1 l1 sin(phi1)", "P2": "m2 l2 cos(phi2) + m3 a2",
           "Q2": "m2 l2 sin(phi2)", "P3": "m3 l3 cos(phi3)", "Q3": "m3 l3 sin(phi3)"}


class IdentificationError(HilError):
    """The data cannot identify the parameters (too few or ill-conditioned poses, bad readings)."""


def regressor(q1: float, q2: float, q3: float) -> np.ndarray:
    """Y (3 x 6) with tau = Y @ [P1, Q1, P2, Q2, P3, Q3] (N m)."""
    a1, a12, a123 = q1, q1 + q2, q1 + q2 + q3
    c1, s1, c12, s12, c123, s123 = (math.cos(a1), math.sin(a1), math.cos(a12), math.sin(a12),
                                    math.cos(a123), math.sin(a123))
    return G * np.array([[c1, -s1, c12, -s12, c123, -s123],
                         [0.0, 0.0, c12, -s12, c123, -s123],
                         [0.0, 0.0, 0.0, 0.0, c123, -s123]])


def true_parameters(machine: dict) -> dict:
    """The six groups from the link masses and centres of mass of a machine configuration
    (com_m = [along the link, perpendicular CCW] from the proximal pin)."""
    L = machine["links"]
    m = [L[j]["mass_kg"] for j in ("boom", "arm", "bucket")]
    c = [L[j]["com_m"] for j in ("boom", "arm", "bucket")]
    a1, a2 = L["boom"]["length_m"], L["arm"]["length_m"]
    return {"P1": m[0] * c[0][0] + (m[1] + m[2]) * a1, "Q1": m[0] * c[0][1],
            "P2": m[1] * c[1][0] + m[2] * a2, "Q2": m[1] * c[1][1],
            "P3": m[2] * c[2][0], "Q3": m[2] * c[2][1]}


@dataclass(frozen=True)
class CylinderAreas:
    head_m2: tuple
    rod_m2: tuple          # annulus

    @staticmethod
    def from_config(machine: dict) -> "CylinderAreas":
        cyl = machine["cylinders"]
        j3 = ("boom", "arm", "bucket")
        return CylinderAreas(tuple(cyl[j]["count"] * math.pi / 4 * cyl[j]["bore_m"] ** 2 for j in j3),
                             tuple(cyl[j]["count"] * math.pi / 4 * (cyl[j]["bore_m"] ** 2 - cyl[j]["rod_m"] ** 2)
                                   for j in j3))


@dataclass(frozen=True)
class PressureLimits:
    min_pa: float = 0.0            # a reading at or below this is a dead or disconnected sensor
    max_pa: float = 60.0e6         # transducer full scale: at or above it the reading is saturated


def joint_torques(geo, areas: CylinderAreas, q: tuple, chamber_pa: tuple, limits: PressureLimits = PressureLimits()):
    """Eq. 6 backwards: the joint torques the cylinders exert at angles q (N m).
    chamber_pa = (boom head, boom rod, arm head, arm rod, bucket head, bucket rod)."""
    if len(chamber_pa) != 6 or any(p is None or not math.isfinite(p) for p in chamber_pa):
        raise IdentificationError(f"chamber pressures missing or not finite: {chamber_pa!r}")
    for i, p in enumerate(chamber_pa):
        if p <= limits.min_pa or p >= limits.max_pa:
            raise IdentificationError(
                f"chamber pressure {i} ({('boom', 'arm', 'bucket')[i // 2]} {('head', 'rod')[i % 2]}) = {p:.4g} Pa "
                f"is outside the transducer's valid range ({limits.min_pa:.3g}, {limits.max_pa:.3g}) Pa: saturated or dead")
    _, arm = geo.piston_displacements(*q)
    return tuple((chamber_pa[2 * j] * areas.head_m2[j] - chamber_pa[2 * j + 1] * areas.rod_m2[j]) * arm[j]
                 for j in range(3))


@dataclass
class Estimate:
    theta: dict            # name -> value
    std_error: dict        # name -> standard error
    condition_number: float
    residual_rms_nm: float
    poses: int
    drag_n_s_m: dict | None = None       # cylinder -> creep drag coefficient, when identified
    drag_std_error: dict | None = None

    def recover(self, machine: dict) -> dict:
        """m_i l_i and phi_i per link, outermost first, using the configured masses for the
        groups that mix them in (the masses are not identifiable from static data)."""
        L = machine["links"]
        m2, m3 = L["arm"]["mass_kg"], L["bucket"]["mass_kg"]
        a1, a2 = L["boom"]["length_m"], L["arm"]["length_m"]
        t = self.theta
        c3 = (t["P3"], t["Q3"])
        c2 = (t["P2"] - m3 * a2, t["Q2"])
        c1 = (t["P1"] - (m2 + m3) * a1, t["Q1"])
        out = {}
        for name, (x, y), mass in (("bucket", c3, m3), ("arm", c2, m2), ("boom", c1, L["boom"]["mass_kg"])):
            out[name] = {"m_l_kg_m": math.hypot(x, y), "phi_deg": math.degrees(math.atan2(y, x)),
                         "l_m_given_mass": math.hypot(x, y) / mass, "mass_kg_assumed": mass}
        return out


def identify(samples: list, cond_limit: float = 1e3, min_poses: int = 4, creep_drag: bool = False) -> Estimate:
    """Batch least squares over static poses.  samples: [(q (3), tau (3))] with tau in N m, or
    [(q, tau, creep (3))] with creep_j = E_j v_j (m^2/s: force arm times piston creep speed).

    creep_drag: identify a drag coefficient per cylinder with the groups (module docstring);
    a cylinder that never creeps in the data gets none.  Refuses, naming the problem, when there
    are too few poses or the poses do not excite every parameter group (condition number of the
    scaled gravity regressor above cond_limit)."""
    if len(samples) < min_poses:
        raise IdentificationError(f"{len(samples)} poses: at least {min_poses} distinct static poses are needed "
                                  f"for the 6 gravity groups (each pose gives 3 equations)")
    Y = np.vstack([regressor(*s[0]) for s in samples])
    tau = np.concatenate([np.asarray(s[1], dtype=float) for s in samples])
    # scale rows per joint so the boom's large torques do not swamp the bucket's
    w = np.tile(1.0 / np.maximum(np.abs(tau).reshape(-1, 3).mean(axis=0), 1.0), len(samples))
    Yw, tw = Y * w[:, None], tau * w
    sv = np.linalg.svd(Yw, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    if not cond < cond_limit:
        _, s, vt = np.linalg.svd(Yw)
        weak = vt[-1]
        combo = " + ".join(f"{c:+.2f} {n}" for c, n in sorted(zip(weak, NAMES), key=lambda x: -abs(x[0])) if abs(c) > 0.1)
        raise IdentificationError(f"poses do not identify the gravity groups: condition number {cond:.3g} "
                                  f"(limit {cond_limit:.3g}); unidentifiable direction: {combo}. "
                                  "Use poses that spread each link's absolute angle over a wide range")
    drag = []                     # the cylinders whose drag is identified
    if creep_drag:
        if any(len(s) < 3 for s in samples):
            raise IdentificationError("creep_drag needs each pose's piston creep (q, tau, creep); a sample has none")
        creep = np.array([np.asarray(s[2], dtype=float) for s in samples])      # poses x 3
        drag = [j for j in range(3) if np.any(np.abs(creep[:, j]) > 0.0)]
        D = np.zeros((Y.shape[0], len(drag)))
        for c, j in enumerate(drag):
            D[j::3, c] = creep[:, j]
        Y = np.hstack([Y, D])
        Yw = Y * w[:, None]
    # columns scaled to unit norm for the solve (creep columns are ~1e-4 of the gravity ones)
    col = np.linalg.norm(Yw, axis=0)
    col[col == 0.0] = 1.0
    Ys = Yw / col
    theta_s, *_ = np.linalg.lstsq(Ys, tw, rcond=None)
    theta = theta_s / col
    r = tw - Ys @ theta_s
    dof = max(len(tw) - len(theta), 1)
    sigma2 = float(r @ r) / dof
    std = np.sqrt(np.diag(sigma2 * np.linalg.inv(Ys.T @ Ys))) / col
    res_nm = tau - Y @ theta
    est = Estimate(dict(zip(NAMES, map(float, theta[:6]))), dict(zip(NAMES, map(float, std[:6]))),
                   cond, float(np.sqrt(np.mean(res_nm ** 2))), len(samples))
    if creep_drag:
        est.drag_n_s_m = {DRAG_NAMES[j]: float(theta[6 + c]) for c, j in enumerate(drag)}
        est.drag_std_error = {DRAG_NAMES[j]: float(std[6 + c]) for c, j in enumerate(drag)}
    return est


class RecursiveGravity:
    """Recursive least squares with exponential forgetting over the same regressor, one pose
    sample (3 equations) at a time, on static torques (gravity alone).  The forgetting factor
    applies per equation, three times a sample: 0.99 at 100 Hz remembers ~0.3 s.  In motion the torques carry
    inertia and friction too: payload.PayloadTracker handles those."""

    def __init__(self, theta0: dict | None = None, forgetting: float = 0.995, p0: float = 1e8):
        from firmware_py.ident.rls import Rls
        theta = [theta0[n] for n in NAMES] if theta0 else [0.0] * 6
        self.rls = Rls(theta, [p0] * 6, forgetting, p_max=[1e12] * 6)
        self.updates = 0

    @property
    def theta(self) -> np.ndarray:
        return self.rls.theta

    def update(self, q: tuple, tau: tuple) -> dict:
        Y = regressor(*q)
        for k in range(3):
            self.rls.update(Y[k], tau[k], forget=True)
        self.updates += 1
        return dict(zip(NAMES, map(float, self.rls.theta)))
