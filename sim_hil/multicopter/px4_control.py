"""PX4-like flight control inside each virtual vehicle (pure): the multicopter attitude controller
(quaternion error -> rate setpoint, MC_*_P) with the rate PID (MC_*RATE_P/I/D), and the
position controller (MPC_XY_P / MPC_Z_P -> velocity PID MPC_*_VEL_*_ACC -> acceleration ->
attitude and collective thrust, hover thrust MPC_THR_HOVER), as PX4's mc_att_control,
mc_rate_control and mc_pos_control structure them.  Gains come from the vehicle's parameter
table (read into `Gains` at each change), so PARAM_SET changes them live.
"""
from __future__ import annotations

import math

import numpy as np

from drivers.rotations import quat_conj, quat_from_euler, quat_mul
from sim_hil.multicopter.quad import GRAVITY


class Gains:
    """The controllers' gains and limits, read from the vehicle's parameter table once per change
    (PARAM_SET) rather than key by key in every control step."""
    __slots__ = ("rate", "att", "rate_max", "pos_kp", "vel_max", "vel_p", "vel_i", "tilt")

    def __init__(self, params: dict):
        self.rate = tuple((params[p], params[i], params[d]) for p, i, d in _RATE_KEYS)
        self.att = (params["MC_ROLL_P"], params["MC_PITCH_P"], params["MC_YAW_P"])
        self.rate_max = (math.radians(params["MC_ROLLRATE_MAX"]), math.radians(params["MC_PITCHRATE_MAX"]),
                         math.radians(params["MC_YAWRATE_MAX"]))
        self.pos_kp = (params["MPC_XY_P"], params["MPC_XY_P"], params["MPC_Z_P"])
        self.vel_max = (params["MPC_XY_VEL_MAX"], params["MPC_XY_VEL_MAX"], params["MPC_Z_VEL_MAX_DN"])
        self.vel_p = (params["MPC_XY_VEL_P_ACC"], params["MPC_XY_VEL_P_ACC"], params["MPC_Z_VEL_P_ACC"])
        self.vel_i = (params["MPC_XY_VEL_I_ACC"], params["MPC_XY_VEL_I_ACC"], params["MPC_Z_VEL_I_ACC"])
        self.tilt = math.tan(math.radians(params["MPC_TILTMAX_AIR"]))


_RATE_KEYS = (("MC_ROLLRATE_P", "MC_ROLLRATE_I", "MC_ROLLRATE_D"), ("MC_PITCHRATE_P", "MC_PITCHRATE_I", "MC_PITCHRATE_D"),
              ("MC_YAWRATE_P", "MC_YAWRATE_I", "MC_YAWRATE_D"))


class RateController:
    """The rate PID's state is one array, integral (3) then the previous rate (3), so the
    compiled period (vehicle_kernel.py) can work on it in place (the simulator hands it a view)."""

    def __init__(self):
        self.s = np.zeros(6)

    def reset(self):
        self.s[:] = 0.0                 # in place: the array may be a view the simulator holds

    def update(self, rate_sp, rate, gains: Gains, dt, J):
        """Torque (N m) from the rate error; gains are per unit inertia (PX4's normalised output
        times the airframe's authority folded into J)."""
        out = []
        integral, prev = self.s[0:3].tolist(), self.s[3:6].tolist()
        for i, (kp, ki, kd) in enumerate(gains.rate):
            e = rate_sp[i] - rate[i]
            integral[i] = max(-0.3, min(0.3, integral[i] + ki * e * dt))
            d = -(rate[i] - prev[i]) / dt
            prev[i] = rate[i]
            out.append(J[i] * 100.0 * (kp * e + integral[i] + kd * d))
        self.s[0:3], self.s[3:6] = integral, prev
        return out


def attitude_rate_sp(q, q_sp, gains: Gains) -> list:
    """Rate setpoint (rad/s, body) from the attitude error: 2 sign(w) vec(q^-1 q_sp) times P."""
    qe = quat_mul(quat_conj(q), q_sp)
    s = 1.0 if qe[0] >= 0 else -1.0
    k, lim = gains.att, gains.rate_max
    return [max(-lim[i], min(lim[i], 2.0 * s * qe[i + 1] * k[i])) for i in range(3)]


def thrust_to_attitude(acc_sp_ned, yaw_sp, hover_thrust) -> tuple:
    """Acceleration setpoint (NED, without gravity) -> (q_sp, collective thrust 0..1)."""
    fx, fy, fz = acc_sp_ned[0], acc_sp_ned[1], acc_sp_ned[2] - GRAVITY   # specific force wanted
    norm = math.sqrt(fx * fx + fy * fy + fz * fz)
    if norm < 1e-6:
        return quat_from_euler(0.0, 0.0, yaw_sp), 0.0
    zb = (-fx / norm, -fy / norm, -fz / norm)           # body z (down) opposite to the force
    xc = (math.cos(yaw_sp), math.sin(yaw_sp), 0.0)
    yb = (zb[1] * xc[2] - zb[2] * xc[1], zb[2] * xc[0] - zb[0] * xc[2], zb[0] * xc[1] - zb[1] * xc[0])
    n = math.sqrt(sum(c * c for c in yb)) or 1.0
    yb = tuple(c / n for c in yb)
    xb = (yb[1] * zb[2] - yb[2] * zb[1], yb[2] * zb[0] - yb[0] * zb[2], yb[0] * zb[1] - yb[1] * zb[0])
    # rotation matrix columns xb, yb, zb -> quaternion
    m00, m01, m02 = xb[0], yb[0], zb[0]
    m10, m11, m12 = xb[1], yb[1], zb[1]
    m20, m21, m22 = xb[2], yb[2], zb[2]
    tr = m00 + m11 + m22
    if tr > 0:
        S = math.sqrt(tr + 1.0) * 2
        q = (0.25 * S, (m21 - m12) / S, (m02 - m20) / S, (m10 - m01) / S)
    elif m00 > m11 and m00 > m22:
        S = math.sqrt(1.0 + m00 - m11 - m22) * 2
        q = ((m21 - m12) / S, 0.25 * S, (m01 + m10) / S, (m02 + m20) / S)
    elif m11 > m22:
        S = math.sqrt(1.0 + m11 - m00 - m22) * 2
        q = ((m02 - m20) / S, (m01 + m10) / S, 0.25 * S, (m12 + m21) / S)
    else:
        S = math.sqrt(1.0 + m22 - m00 - m11) * 2
        q = ((m10 - m01) / S, (m02 + m20) / S, (m12 + m21) / S, 0.25 * S)
    return q, min(1.0, hover_thrust * norm / GRAVITY)


class PositionController:
    def __init__(self):
        self.vel_int = [0.0, 0.0, 0.0]

    def reset(self):
        self.vel_int = [0.0, 0.0, 0.0]

    def update(self, p_sp, p, v, gains: Gains, dt, v_ff=(0.0, 0.0, 0.0)) -> list:
        """Acceleration setpoint (NED, m/s^2) from position and velocity errors."""
        kp, vmax, vp, vi, vel_int = gains.pos_kp, gains.vel_max, gains.vel_p, gains.vel_i, self.vel_int
        acc = []
        for i in range(3):
            v_sp = max(-vmax[i], min(vmax[i], kp[i] * (p_sp[i] - p[i]) + v_ff[i]))
            e = v_sp - v[i]
            vel_int[i] = max(-3.0, min(3.0, vel_int[i] + vi[i] * e * dt))
            acc.append(vp[i] * e + vel_int[i])
        tilt = gains.tilt
        h = math.hypot(acc[0], acc[1])
        lim = tilt * max(GRAVITY - acc[2], 1.0)
        if h > lim:
            acc[0] *= lim / h
            acc[1] *= lim / h
        return acc
