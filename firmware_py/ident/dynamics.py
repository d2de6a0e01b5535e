"""Front dynamics from identified parameters (paper 003, Eqs. 3, 5, 7-8).

tau = M(theta) theta_dd + c(theta, theta_d) + G(theta)                        (3)
G from the six identified gravity groups (Eq. 5); M from the links' masses and centres of mass
(Eq. 7: sum of m Jv^T Jv + I Jw^T Jw), the centres placed where the identified first moments put
them given the masses; c (Eq. 8) and M theta_dd together by the recursive Newton-Euler equations
of the planar chain (exact, and a few dozen operations where Christoffel symbols by differences
cost seven mass matrices).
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

    def _frames(self, q) -> tuple:
        """Pins and centres of mass in the base frame, each link's absolute angle."""
        a = [q[0], q[0] + q[1], q[0] + q[1] + q[2]]
        pins = [(0.0, 0.0)]
        for i in range(2):
            pins.append((pins[-1][0] + self.len[i] * math.cos(a[i]), pins[-1][1] + self.len[i] * math.sin(a[i])))
        coms = []
        for i in range(3):
            cx, cy = self.com[i]
            coms.append((pins[i][0] + cx * math.cos(a[i]) - cy * math.sin(a[i]),
                         pins[i][1] + cx * math.sin(a[i]) + cy * math.cos(a[i])))
        return pins, coms

    def mass_matrix(self, q) -> list:
        pins, coms = self._frames(q)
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

    def coriolis(self, q, qd) -> list:
        """c(q, qd) of Eq. 8: the inertial torques at zero joint acceleration."""
        return self.inertial_torques(q, qd, (0.0, 0.0, 0.0))

    def inertial_torques(self, q, qd, qdd) -> list:
        """M(q) qdd + c(q, qd), gravity left out: recursive Newton-Euler on the planar chain.
        Outwards, each centre's acceleration (a point of a link turning at w, alpha:
        a_pin + alpha z x r - w^2 r); inwards, the force each link takes from the one before
        (f_i = m_i a_ci + f_i+1) and its moment about the link's own pin, which is the joint torque
        (n_i = I_i alpha_i + r_ci x m_i a_ci + (pin_i+1 - pin_i) x f_i+1 + n_i+1)."""
        pins, coms = self._frames(q)
        w = (qd[0], qd[0] + qd[1], qd[0] + qd[1] + qd[2])
        al = (qdd[0], qdd[0] + qdd[1], qdd[0] + qdd[1] + qdd[2])
        ax = ay = 0.0                      # the pin's acceleration (the boom foot is fixed)
        acc = []
        for i in range(3):
            rx, ry = coms[i][0] - pins[i][0], coms[i][1] - pins[i][1]
            w2 = w[i] * w[i]
            acc.append((ax - al[i] * ry - w2 * rx, ay + al[i] * rx - w2 * ry))
            if i < 2:
                dx, dy = pins[i + 1][0] - pins[i][0], pins[i + 1][1] - pins[i][1]
                ax, ay = ax - al[i] * dy - w2 * dx, ay + al[i] * dx - w2 * dy
        tau = [0.0, 0.0, 0.0]
        fx = fy = n = 0.0                  # from the link outboard of i
        for i in (2, 1, 0):
            rx, ry = coms[i][0] - pins[i][0], coms[i][1] - pins[i][1]
            mx, my = self.mass[i] * acc[i][0], self.mass[i] * acc[i][1]
            if i < 2:
                dx, dy = pins[i + 1][0] - pins[i][0], pins[i + 1][1] - pins[i][1]
                n += dx * fy - dy * fx
            n += self.izz[i] * al[i] + rx * my - ry * mx
            fx, fy = mx + fx, my + fy
            tau[i] = n
        return tau

    def joint_torques(self, q, qd, qdd, gravity_only: bool = False) -> list:
        g = self.gravity(q)
        if gravity_only:
            return g
        d = self.inertial_torques(q, qd, qdd)
        return [d[i] + g[i] for i in range(3)]
