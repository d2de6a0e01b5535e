"""Quadrotor rigid body with a swinging arm mass (Wu, Wang et al. 2026, Eqs. 1-3), pure.

Frames: local NED (x north, y east, z down) and body FRD; attitude quaternion q = (w, x, y, z)
rotating body to NED, as MAVLink and PX4 use.  X configuration with the paper's mixer (Eq. 3):
motor i at +-d/sqrt(2) on both axes, thrust c_T w_i^2 along body -z, drag torque c_M w_i^2.
Motors are first-order lags on their speed command.  The cable-driven arm is a point mass at
r(t) in the body frame (Experiment 2 swings it); its reaction force and torque disturb the
platform (the f_d, tau_d of Eq. 2).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from drivers.rotations import quat_conj, quat_from_euler, quat_mul, quat_rotate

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


def step(s: QuadState, motor_cmd_rad_s: list, par: QuadParams, dt: float, arm_r_body=(0.0, 0.0, 0.0),
         arm_acc_body=(0.0, 0.0, 0.0), wind_force_ned=(0.0, 0.0, 0.0), on_ground: bool = True) -> None:
    """Advance the state by dt (semi-implicit Euler at a small dt; 1 kHz in the simulator)."""
    a = dt / (par.motor_tau_s + dt)
    for i in range(4):
        c = min(max(motor_cmd_rad_s[i], 0.0), par.motor_max_rad_s)
        s.motors[i] += a * (c - s.motors[i])
    w2 = [m * m for m in s.motors]
    ct, cm, k = par.thrust_coeff, par.torque_coeff, par.arm_length_m * math.sqrt(0.5)
    thrust = ct * sum(w2)
    tau = [k * ct * sum(MIX_X[i] * w2[i] for i in range(4)), k * ct * sum(MIX_Y[i] * w2[i] for i in range(4)),
           cm * sum(MIX_Z[i] * w2[i] for i in range(4))]
    # arm: reaction of a point mass at r (body) accelerating at a_rel, plus its weight's moment
    ma = par.arm_mass_kg
    g_body = quat_rotate(quat_conj(s.q), (0.0, 0.0, GRAVITY))
    f_arm_body = [ma * (g_body[i] - arm_acc_body[i]) for i in range(3)]
    r = arm_r_body
    tau[0] += r[1] * f_arm_body[2] - r[2] * f_arm_body[1]
    tau[1] += r[2] * f_arm_body[0] - r[0] * f_arm_body[2]
    tau[2] += r[0] * f_arm_body[1] - r[1] * f_arm_body[0]
    # translational: thrust along body -z, gravity (the arm's mass is part of mass_kg), drag, wind
    f_body = (-ma * arm_acc_body[0], -ma * arm_acc_body[1], -thrust - ma * arm_acc_body[2])
    f_ned = quat_rotate(s.q, f_body)
    m = par.mass_kg
    acc = [(f_ned[i] - par.drag_coeff * s.v[i] + wind_force_ned[i]) / m for i in range(3)]
    acc[2] += GRAVITY
    for i in range(3):
        s.v[i] += acc[i] * dt
        s.p[i] += s.v[i] * dt
    if on_ground and s.p[2] >= 0.0:           # the ground (z = 0, NED down): no sinking, friction
        s.p[2] = 0.0
        if s.v[2] > 0.0:
            s.v[2] = 0.0
        s.v[0] *= 0.9
        s.v[1] *= 0.9
        if thrust < m * GRAVITY:
            s.w = [0.0, 0.0, s.w[2] * 0.9]
    J = par.inertia_kg_m2
    wx, wy, wz = s.w
    # J w_dot + w x J w = tau
    dwx = (tau[0] - (wy * J[2] * wz - wz * J[1] * wy)) / J[0]
    dwy = (tau[1] - (wz * J[0] * wx - wx * J[2] * wz)) / J[1]
    dwz = (tau[2] - (wx * J[1] * wy - wy * J[0] * wx)) / J[2]
    s.w = [wx + dwx * dt, wy + dwy * dt, wz + dwz * dt]
    # q_dot = q * (0, w) / 2
    dq = quat_mul(s.q, (0.0, s.w[0], s.w[1], s.w[2]))
    q = [s.q[i] + 0.5 * dq[i] * dt for i in range(4)]
    n = math.sqrt(sum(c * c for c in q))
    s.q = tuple(c / n for c in q)


def mix(thrust_n: float, torque_nm: tuple, par: QuadParams) -> list:
    """Inverse of Eq. 3: motor speed commands (rad/s) for a collective thrust and body torques."""
    ct, cm, k = par.thrust_coeff, par.torque_coeff, par.arm_length_m * math.sqrt(0.5)
    out = []
    for i in range(4):
        w2 = (thrust_n / (4 * ct) + MIX_X[i] * torque_nm[0] / (4 * k * ct) + MIX_Y[i] * torque_nm[1] / (4 * k * ct)
              + MIX_Z[i] * torque_nm[2] / (4 * cm))
        out.append(math.sqrt(max(w2, 0.0)))
    return out
