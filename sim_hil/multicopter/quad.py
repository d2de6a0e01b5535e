"""Quadrotor rigid body with a swinging arm mass (Wu, Wang et al. 2026, Eqs. 1-3), pure.

Frames: local NED (x north, y east, z down) and body FRD; attitude quaternion q = (w, x, y, z)
rotating body to NED, as MAVLink and PX4 use.  X configuration with the paper's mixer (Eq. 3):
motor i at +-d/sqrt(2) on both axes, thrust c_T w_i^2 along body -z, drag torque c_M w_i^2.
Motors are first-order lags on their speed command.  The stepping is compiled (numba, as the
excavator plant) and runs all of a control period's substeps in one call.  The cable-driven arm is a point mass at
r(t) in the body frame (Experiment 2 swings it); its reaction force and torque disturb the
platform (the f_d, tau_d of Eq. 2).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from drivers import rotations
from drivers.rotations import quat_from_euler
from drivers.jit import njit

GRAVITY = 9.81
# motor order and spin as in the paper's mixer (Eq. 3): rows tau_x, tau_y signs, tau_z sign
MIX_X = (-1.0, 1.0, 1.0, -1.0)
MIX_Y = (1.0, -1.0, 1.0, -1.0)
MIX_Z = (1.0, 1.0, -1.0, -1.0)


@dataclass(frozen=True)
class QuadParams:
    mass_kg: float
    inertia_kg_m2: tuple          # diagonal (Jxx, Jyy, Jzz)
    arm_length_m: float           # centre to each propeller, d (half the wheelbase)
    thrust_coeff: float           # c_T, N / (rad/s)^2
    torque_coeff: float           # c_M, N m / (rad/s)^2
    motor_tau_s: float
    motor_max_rad_s: float
    drag_coeff: float             # linear air drag, N / (m/s)
    arm_mass_kg: float            # the moving part of the manipulator
    vector: np.ndarray = field(default=None, compare=False, repr=False)   # for the compiled stepping

    def __post_init__(self):
        object.__setattr__(self, "vector", np.array(
            (self.mass_kg, *self.inertia_kg_m2, self.arm_length_m, self.thrust_coeff, self.torque_coeff,
             self.motor_tau_s, self.motor_max_rad_s, self.drag_coeff, self.arm_mass_kg), dtype=float))

    @staticmethod
    def from_config(v: dict) -> "QuadParams":
        return QuadParams(v["mass_kg"], tuple(v["inertia_kg_m2"]), v["wheelbase_m"] / 2.0, v["thrust_coeff"],
                          v["torque_coeff"], v["motor_tau_s"], v["motor_max_rad_s"], v["drag_n_s_m"],
                          v["arm"]["mass_kg"])

    @property
    def max_thrust_n(self) -> float:
        return 4.0 * self.thrust_coeff * self.motor_max_rad_s ** 2


class QuadState:
    __slots__ = ("p", "v", "q", "w", "motors")

    def __init__(self, p=(0.0, 0.0, 0.0), yaw=0.0):
        self.p = list(p)
        self.v = [0.0, 0.0, 0.0]
        self.q = quat_from_euler(0.0, 0.0, yaw)
        self.w = [0.0, 0.0, 0.0]
        self.motors = [0.0, 0.0, 0.0, 0.0]

    def vector(self) -> np.ndarray:
        """The compiled stepping's state vector (layout below)."""
        return np.array(self.p + self.v + list(self.q) + self.w + self.motors)

    def set_vector(self, x: np.ndarray) -> None:
        v = x.tolist()
        self.p, self.v, self.q, self.w, self.motors = v[0:3], v[3:6], tuple(v[6:10]), v[10:13], v[13:17]


# state vector of the compiled stepping: p[3], v[3], q[4], w[3], motors[4]
_P, _V, _Q, _W, _M = 0, 3, 6, 10, 13
_quat_rotate = njit(cache=True)(rotations.quat_rotate)
_quat_conj = njit(cache=True)(rotations.quat_conj)
_quat_mul = njit(cache=True)(rotations.quat_mul)


@njit(cache=True)
def _fly(x, cmd, par, dt, substeps, t0, arm, wind):
    """`substeps` semi-implicit Euler steps of dt, in place on x.  par: mass, Jxx, Jyy, Jzz, d,
    c_T, c_M, motor tau, motor max, drag, arm mass.  arm: rest r (3), swing amplitude (3),
    swing angular frequency (0: no swing).  The arm's point and acceleration and whether the
    wind acts (airborne: z < -0.05 m) are evaluated at each substep."""
    mass, jx, jy, jz, d, ct, cm, tau_m, w_max, drag, ma = (par[0], par[1], par[2], par[3], par[4], par[5], par[6],
                                                          par[7], par[8], par[9], par[10])
    a = dt / (tau_m + dt)
    k = d * math.sqrt(0.5)
    for sub in range(substeps):
        # arm: a point mass at r (body) accelerating at a_rel (Exp. 2 swings it sinusoidally)
        om = arm[6]
        if om > 0.0:
            sw = math.sin(om * (t0 + sub * dt))
            r0, r1, r2 = arm[0] + arm[3] * sw, arm[1] + arm[4] * sw, arm[2] + arm[5] * sw
            ac0, ac1, ac2 = -arm[3] * om * om * sw, -arm[4] * om * om * sw, -arm[5] * om * om * sw
        else:
            r0, r1, r2 = arm[0], arm[1], arm[2]
            ac0 = ac1 = ac2 = 0.0
        airborne = x[_P + 2] < -0.05
        wx_n, wy_n, wz_n = (wind[0], wind[1], wind[2]) if airborne else (0.0, 0.0, 0.0)
        for i in range(4):
            c = min(max(cmd[i], 0.0), w_max)
            x[_M + i] += a * (c - x[_M + i])
        w0, w1, w2, w3 = x[_M] * x[_M], x[_M + 1] * x[_M + 1], x[_M + 2] * x[_M + 2], x[_M + 3] * x[_M + 3]
        thrust = ct * (((w0 + w1) + w2) + w3)
        # the paper's mixer (Eq. 3): MIX_X, MIX_Y, MIX_Z
        tx = k * ct * ((((MIX_X[0] * w0) + MIX_X[1] * w1) + MIX_X[2] * w2) + MIX_X[3] * w3)
        ty = k * ct * ((((MIX_Y[0] * w0) + MIX_Y[1] * w1) + MIX_Y[2] * w2) + MIX_Y[3] * w3)
        tz = cm * ((((MIX_Z[0] * w0) + MIX_Z[1] * w1) + MIX_Z[2] * w2) + MIX_Z[3] * w3)
        q = (x[_Q], x[_Q + 1], x[_Q + 2], x[_Q + 3])
        g0, g1, g2 = _quat_rotate(_quat_conj(q), (0.0, 0.0, GRAVITY))
        fa0, fa1, fa2 = ma * (g0 - ac0), ma * (g1 - ac1), ma * (g2 - ac2)
        tx += r1 * fa2 - r2 * fa1
        ty += r2 * fa0 - r0 * fa2
        tz += r0 * fa1 - r1 * fa0
        # translational: thrust along body -z, gravity (the arm's mass is part of mass_kg), drag, wind
        f0, f1, f2 = _quat_rotate(q, (-ma * ac0, -ma * ac1, -thrust - ma * ac2))
        acc0 = (f0 - drag * x[_V] + wx_n) / mass
        acc1 = (f1 - drag * x[_V + 1] + wy_n) / mass
        acc2 = (f2 - drag * x[_V + 2] + wz_n) / mass + GRAVITY
        x[_V] += acc0 * dt
        x[_V + 1] += acc1 * dt
        x[_V + 2] += acc2 * dt
        for i in range(3):
            x[_P + i] += x[_V + i] * dt
        if x[_P + 2] >= 0.0:           # the ground (z = 0, NED down): no sinking, friction
            x[_P + 2] = 0.0
            if x[_V + 2] > 0.0:
                x[_V + 2] = 0.0
            x[_V] *= 0.9
            x[_V + 1] *= 0.9
            if thrust < mass * GRAVITY:
                x[_W] = 0.0
                x[_W + 1] = 0.0
                x[_W + 2] = x[_W + 2] * 0.9
        wx, wy, wz = x[_W], x[_W + 1], x[_W + 2]
        # J w_dot + w x J w = tau
        dwx = (tx - (wy * jz * wz - wz * jy * wy)) / jx
        dwy = (ty - (wz * jx * wx - wx * jz * wz)) / jy
        dwz = (tz - (wx * jy * wy - wy * jx * wx)) / jz
        x[_W], x[_W + 1], x[_W + 2] = wx + dwx * dt, wy + dwy * dt, wz + dwz * dt
        # q_dot = q * (0, w) / 2, then renormalised
        dq = _quat_mul(q, (0.0, x[_W], x[_W + 1], x[_W + 2]))
        n0, n1, n2, n3 = q[0] + 0.5 * dq[0] * dt, q[1] + 0.5 * dq[1] * dt, q[2] + 0.5 * dq[2] * dt, q[3] + 0.5 * dq[3] * dt
        n = math.sqrt((((0.0 + n0 * n0) + n1 * n1) + n2 * n2) + n3 * n3)
        x[_Q], x[_Q + 1], x[_Q + 2], x[_Q + 3] = n0 / n, n1 / n, n2 / n, n3 / n


def fly(s: QuadState, motor_cmd_rad_s: list, par: QuadParams, dt: float, substeps: int, t0_s: float,
        arm: tuple, wind_force_ned=(0.0, 0.0, 0.0)) -> None:
    """Advance the state by substeps x dt (semi-implicit Euler; 1 kHz in the simulator) in one
    compiled call.  arm = (rest point in body (3), swing amplitude (3), swing angular frequency
    rad/s, 0 = still); the wind force acts while the vehicle is airborne."""
    x = s.vector()
    _fly(x, np.asarray(motor_cmd_rad_s, dtype=float), par.vector, dt, substeps, t0_s, np.asarray(arm, dtype=float),
         np.asarray(wind_force_ned, dtype=float))
    s.set_vector(x)


def mix(thrust_n: float, torque_nm: tuple, par: QuadParams) -> list:
    """Inverse of Eq. 3: motor speed commands (rad/s) for a collective thrust and body torques."""
    ct, cm, k = par.thrust_coeff, par.torque_coeff, par.arm_length_m * math.sqrt(0.5)
    # each term once: the mixer's signs are +-1, and (+-a) / b is exactly +-(a / b)
    f, tx, ty, tz = thrust_n / (4 * ct), torque_nm[0] / (4 * k * ct), torque_nm[1] / (4 * k * ct), torque_nm[2] / (4 * cm)
    sq = math.sqrt
    return [sq(max(f + (tx if sx > 0 else -tx) + (ty if sy > 0 else -ty) + (tz if sz > 0 else -tz), 0.0))
            for sx, sy, sz in _MIX]


_MIX = tuple(zip(MIX_X, MIX_Y, MIX_Z))
