"""Front dynamics from identified parameters (paper 003, Eqs. 3, 5, 7-8).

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
