"""Front dynamics from identified parameters (paper 003, Eqs. 3, 5, 7-9) and the feed-forward
that turns the compensated cylinder forces into spool commands for a valve-controlled cylinder.

tau = M(theta) theta_dd + c(theta, theta_d) + G(theta)                        (3)
G from the six identified gravity groups (Eq. 5); M from the links' masses and centres of mass
(Eq. 7: sum of m Jv^T Jv + I Jw^T Jw), the centres placed where the identified first moments put
them given the masses; c from the Christoffel symbols of M (Eq. 8), by central differences.
Cylinder force = joint torque / force arm E (Eq. 6).  Pure maths, plain floats.
"""
from __future__ import annotations

import math

from firmware_py.ident.gravity import NAMES, regressor

JOINTS = ("boom", "arm", "bucket")


class FrontModel:
    def __init__(self, machine: dict, groups: dict):
        L = machine["links"]
        self.mass = [L[j]["mass_kg"] for j in JOINTS]
        self.izz = [L[j]["izz_com_kg_m2"] for j in JOINTS]
        self.len = [L["boom"]["length_m"], L["arm"]["length_m"]]
        self.groups = [groups[n] for n in NAMES]
        m2, m3 = self.mass[1], self.mass[2]
        a1, a2 = self.len
        # first moments per link (x along, y perpendicular) from the groups, outermost first
        first = [(groups["P1"] - (m2 + m3) * a1, groups["Q1"]), (groups["P2"] - m3 * a2, groups["Q2"]),
                 (groups["P3"], groups["Q3"])]
        self.com = [(fx / m, fy / m) for (fx, fy), m in zip(first, self.mass)]

    def gravity(self, q) -> list:
        Y = regressor(*q)
        return [float(sum(Y[r][c] * self.groups[c] for c in range(6))) for r in range(3)]

    def mass_matrix(self, q) -> list:
        a = [q[0], q[0] + q[1], q[0] + q[1] + q[2]]
        pins = [(0.0, 0.0)]
        for i in range(2):
            pins.append((pins[-1][0] + self.len[i] * math.cos(a[i]), pins[-1][1] + self.len[i] * math.sin(a[i])))
        coms = []
        for i in range(3):
            cx, cy = self.com[i]
            coms.append((pins[i][0] + cx * math.cos(a[i]) - cy * math.sin(a[i]),
                         pins[i][1] + cx * math.sin(a[i]) + cy * math.cos(a[i])))
        M = [[0.0] * 3 for _ in range(3)]
        for i in range(3):
            # column k of Jv_i: z x (com_i - pin_k) for k <= i; Jw_i: 1 for k <= i
            cols = [(-(coms[i][1] - pins[k][1]), coms[i][0] - pins[k][0]) if k <= i else (0.0, 0.0) for k in range(3)]
            for r in range(3):
                for c in range(3):
                    M[r][c] += self.mass[i] * (cols[r][0] * cols[c][0] + cols[r][1] * cols[c][1])
                    if r <= i and c <= i:
                        M[r][c] += self.izz[i]
        return M

    def coriolis(self, q, qd, h: float = 1e-6) -> list:
        """c_i = sum_jk C_ijk qd_j qd_k with C_ijk = (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) / 2."""
        dM = []
        for k in range(3):
            qp, qm = list(q), list(q)
            qp[k] += h
            qm[k] -= h
            Mp, Mm = self.mass_matrix(qp), self.mass_matrix(qm)
            dM.append([[(Mp[r][c] - Mm[r][c]) / (2 * h) for c in range(3)] for r in range(3)])
        return [sum(0.5 * (dM[k][i][j] + dM[j][i][k] - dM[i][j][k]) * qd[j] * qd[k] for j in range(3) for k in range(3))
                for i in range(3)]

    def joint_torques(self, q, qd, qdd, gravity_only: bool = False) -> list:
        g = self.gravity(q)
        if gravity_only:
            return g
        M = self.mass_matrix(q)
        c = self.coriolis(q, qd)
        return [sum(M[i][j] * qdd[j] for j in range(3)) + c[i] + g[i] for i in range(3)]


def spool_for_force(force_n: float, speed_m_s: float, supply_pa: float, tank_pa: float, area_head_m2: float,
                    area_rod_m2: float, meter_in_max_m2: float, out_in_ratio: float, cd: float, rho: float,
                    area_exp: float) -> float:
    """Spool travel past the overlap (0..1) at which a valve-controlled cylinder moves at
    speed_m_s against force_n (positive: pushing the piston out), from the two orifice
    equations with both edges of the same spool:
        extending:  F = p_s A_h - p_t A_r - (rho v^2 / 2 Cd^2 a^2) (A_h^3 + A_r^3 / r^2)
    (retracting: head and rod swap roles, F -> -F).  a = a_max * travel^n.  0 when at rest;
    1 when the supply cannot move the load at that speed (the valve is simply opened fully)."""
    if speed_m_s == 0.0:
        return 0.0
    if speed_m_s > 0.0:
        a_in, a_out, drive = area_head_m2, area_rod_m2, supply_pa * area_head_m2 - tank_pa * area_rod_m2 - force_n
    else:
        a_in, a_out, drive = area_rod_m2, area_head_m2, supply_pa * area_rod_m2 - tank_pa * area_head_m2 + force_n
    if drive <= 0.0:
        return 1.0
    a2 = rho * speed_m_s * speed_m_s * (a_in ** 3 + a_out ** 3 / out_in_ratio ** 2) / (2.0 * cd * cd * drive)
    frac = math.sqrt(a2) / meter_in_max_m2
    return min(frac, 1.0) ** (1.0 / area_exp)
