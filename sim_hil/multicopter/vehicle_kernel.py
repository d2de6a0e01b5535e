"""One vehicle's control period in one compiled call: PX4's attitude and rate controllers and the
mixer (px4_control.attitude_rate_sp, RateController.update, quad.mix), the wind gust's step and
the rigid body's substeps (quad._fly).  The same arithmetic in the same order as the Python it
twins, so a simulator with it flies bit-identical runs (tests/unit/test_vehicle_kernel.py); the
mode logic and the position controller (used only off the attitude stream) stay in Python.

Three arrays keep the call cheap (numba's dispatch costs per argument):
  x   the body state (quad.py's layout: p, v, q, w, motors)
  io  per period: the rate controller's state in and out, the gust in and out, the motor
      commands out, the attitude target, collective thrust, the gust's three normal draws, t0
  k   per vehicle: the gains and limits, inertia, airframe, arm, step sizes, gust constants
"""
from __future__ import annotations

import math

import numpy as np

from drivers.jit import njit
from sim_hil.multicopter.quad import MIX_X, MIX_Y, MIX_Z, _fly, _quat_conj, _quat_mul

# io layout
IO_RATE_INT, IO_RATE_PREV, IO_GUST, IO_CMD, IO_QSP, IO_THRUST, IO_Z, IO_T0, IO_STEER = 0, 3, 6, 9, 13, 17, 18, 21, 22
N_IO = 23
# k layout: attitude P (3), rate limits (3), rate P I D per axis (9), inertia (3), airframe (11),
# arm (7), then the scalars
K_ATT, K_RMAX, K_RATE, K_J, K_PAR, K_ARM = 0, 3, 6, 15, 18, 29
K_DTC, K_TMAX, K_DT, K_SUB, K_GA, K_GK, K_WIND = 36, 37, 38, 39, 40, 41, 42
N_K = 45


@njit(cache=True)
def steer_and_fly(x, io, k):
    """One period in place: motor commands from the attitude target (io[IO_STEER] = 0: motors
    off, as disarmed), the gust's step, then the body's substeps."""
    cmd = io[IO_CMD:IO_CMD + 4]
    if io[IO_STEER] > 0.5:
        q = (x[6], x[7], x[8], x[9])
        qe = _quat_mul(_quat_conj(q), (io[IO_QSP], io[IO_QSP + 1], io[IO_QSP + 2], io[IO_QSP + 3]))
        s = 1.0 if qe[0] >= 0 else -1.0
        dtc = k[K_DTC]
        tq = np.empty(3)
        for i in range(3):
            # attitude_rate_sp: max(-lim, min(lim, v)) as Python's min and max decide it
            lim = k[K_RMAX + i]
            v = 2.0 * s * qe[i + 1] * k[K_ATT + i]
            m = v if v < lim else lim
            r_sp = m if m > -lim else -lim
            # RateController.update
            kp, ki, kd = k[K_RATE + 3 * i], k[K_RATE + 3 * i + 1], k[K_RATE + 3 * i + 2]
            w = x[10 + i]
            e = r_sp - w
            ii = io[IO_RATE_INT + i] + ki * e * dtc
            m = ii if ii < 0.3 else 0.3
            ii = m if m > -0.3 else -0.3
            io[IO_RATE_INT + i] = ii
            d = -(w - io[IO_RATE_PREV + i]) / dtc
            io[IO_RATE_PREV + i] = w
            tq[i] = k[K_J + i] * 100.0 * (kp * e + ii + kd * d)
        # quad.mix
        ct, cm, arm_k = k[K_PAR + 5], k[K_PAR + 6], k[K_PAR + 4] * math.sqrt(0.5)
        f = io[IO_THRUST] * k[K_TMAX] / (4 * ct)
        tx, ty, tz = tq[0] / (4 * arm_k * ct), tq[1] / (4 * arm_k * ct), tq[2] / (4 * cm)
        for i in range(4):
            w2 = f + (tx if MIX_X[i] > 0 else -tx) + (ty if MIX_Y[i] > 0 else -ty) + (tz if MIX_Z[i] > 0 else -tz)
            cmd[i] = math.sqrt(0.0 if 0.0 > w2 else w2)
    else:
        cmd[:] = 0.0
    # the gust: Ornstein-Uhlenbeck, one step of the period (MulticopterSim.tick)
    a, kick = k[K_GA], k[K_GK]
    wind = np.empty(3)
    for i in range(3):
        g = io[IO_GUST + i]
        g += -a * g + kick * io[IO_Z + i]
        io[IO_GUST + i] = g
        wind[i] = k[K_WIND + i] + g
    _fly(x, cmd, k[K_PAR:K_PAR + 11], k[K_DT], int(k[K_SUB]), io[IO_T0], k[K_ARM:K_ARM + 7], wind)


def vehicle_constants(gains, inertia, par_vector, arm, dt_ctl: float, max_thrust_n: float, dt: float,
                      substeps: int, gust_a: float, gust_kick: float, wind_mean) -> np.ndarray:
    k = np.empty(N_K)
    k[K_ATT:K_ATT + 3] = gains.att
    k[K_RMAX:K_RMAX + 3] = gains.rate_max
    k[K_RATE:K_RATE + 9] = [c for axis in gains.rate for c in axis]
    k[K_J:K_J + 3] = inertia
    k[K_PAR:K_PAR + 11] = par_vector
    k[K_ARM:K_ARM + 7] = arm
    k[K_DTC], k[K_TMAX], k[K_DT], k[K_SUB], k[K_GA], k[K_GK] = dt_ctl, max_thrust_n, dt, substeps, gust_a, gust_kick
    k[K_WIND:K_WIND + 3] = wind_mean
    return k
