"""N virtual PX4 vehicles: dynamics, the PX4-like controllers and each vehicle's MAVLink link.

`MulticopterSim.tick()` advances one control period (physics substeps inside) and is
deterministic (time = tick count, seeded noise); `sim-hil multicopter` paces it on the
monotonic clock and moves bytes between each vehicle and its UDP socket
(127.0.0.1:14580+i <-> 14540+i, PX4 SITL's offboard ports).
"""
from __future__ import annotations

import math
import random

import numpy as np

from drivers.mavlink_signing import now_timestamp, signing_key
from sim_hil.multicopter import vehicle_kernel as vk
from sim_hil.multicopter.estimator import Estimate, NavError
from sim_hil.multicopter.faults import LinkFaults
from sim_hil.multicopter.px4_link import Px4Link
from sim_hil.multicopter.quad import GRAVITY, QuadParams, QuadState, fly


class Vehicle:
    def __init__(self, index: int, cfg: dict, rng: random.Random, signing_timestamp: int = 0,
                 key: bytes | None = None):
        a, v = cfg["airframe"], cfg["vehicles"][index]
        self.index = index
        self.sysid = index + 1
        mass = v["mass_kg"]
        # motors' top speed from the thrust-to-weight ratio: T_max = TW m g = 4 c_T w_max^2
        w_max = math.sqrt(a["thrust_to_weight"] * mass * GRAVITY / (4 * a["thrust_coeff"]))
        self.par = QuadParams(mass, tuple(a["inertia_kg_m2"]), a["wheelbase_m"] / 2, a["thrust_coeff"],
                              a["torque_coeff"], a["motor_tau_s"], w_max, a["drag_n_s_m"], a["arm"]["mass_kg"])
        self.state = QuadState(v["start_ned_m"])
        params = {"MPC_THR_HOVER": 1.0 / a["thrust_to_weight"], **cfg["simulation"]["px4_params"]}
        self.link = Px4Link(self.sysid, params, key, signing_timestamp)
        self.arm = a["arm"]
        # the arm's motion for the compiled stepping: rest point, swing amplitude, angular frequency
        swing_w = 2 * math.pi / self.arm["swing_period_s"] if self.arm["swing"] else 0.0
        self.arm_motion = np.array((*self.arm["rest_body_m"], *self.arm["swing_amplitude_m"], swing_w))
        self.rng = rng
        # the estimate's errors draw from their own stream, so the gusts stay what they were
        self.nav = NavError(random.Random(cfg["environment"]["seed"] + 1000 * index + 500), cfg["environment"]["nav_error"])
        self.estimate = Estimate(self.state, self.nav)
        # one array per period for the compiled step (vehicle_kernel.py); the rate controller's
        # state and the gust are views into it, so both steppings share one state
        self.io = np.zeros(vk.N_IO)
        self.link.rate_ctl.s = self.io[vk.IO_RATE_INT:vk.IO_RATE_INT + 6]
        self.gust = self.io[vk.IO_GUST:vk.IO_GUST + 3]
        self.motor_cmd = [0.0] * 4
        self.consts = self.consts_gains = None    # vehicle_kernel constants, for these gains


class MulticopterSim:
    def __init__(self, cfg: dict, signing_timestamp: int | None = None, compiled: bool = True):
        """signing_timestamp: the vehicles' first signing timestamp (default: now, as a real
        autopilot's clock; lockstep passes a fixed one so runs repeat).  compiled: each vehicle's
        attitude and rate control, mixer, gust and substeps in one compiled call
        (vehicle_kernel.py); False: the plain Python they twin, bit for bit."""
        self.cfg = cfg
        self.compiled = compiled
        ts = now_timestamp() if signing_timestamp is None else signing_timestamp
        s, env = cfg["simulation"], cfg["environment"]
        key = signing_key(cfg["link"])          # read once (it may be a file), shared by every vehicle
        self.vehicles = [Vehicle(i, cfg, random.Random(env["seed"] + 1000 * i), ts, key)
                         for i in range(len(cfg["vehicles"]))]
        self.dt = 1.0 / s["physics_rate_hz"]
        self.substeps = s["physics_rate_hz"] // s["control_rate_hz"]
        self.period_s = self.substeps * self.dt
        self.k = 0
        self.faults = LinkFaults(cfg["faults"], len(self.vehicles), env["seed"])
        if compiled and self.vehicles:
            self._warm()

    def _warm(self) -> None:
        """Load (or compile) the vehicles' compiled period now, on scratch copies, so the first
        real tick of a paced run is not late by it."""
        v, a = self.vehicles[0], self.period_s / 1.0
        env = self.cfg["environment"]
        k = self._constants(v, a, env["wind_gust_n"] * math.sqrt(2 * a), env["wind_mean_n"])
        st = v.state
        io = v.io.copy()
        io[vk.IO_QSP:] = (1.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 1.0)
        vk.steer_and_fly(st.vector(), io, k)

    @property
    def t(self) -> float:
        return self.k * self.period_s

    def receive(self, index: int, data: bytes) -> list:
        """Bytes from vehicle index's link -> replies to send back."""
        v = self.vehicles[index]
        out = []
        if not self.faults.inbound(index, self.t):
            return out
        for msg in v.link.parse(data, self.t):
            try:
                out += v.link.handle(msg, self.t, v.state)
            except Exception as exc:   # a message we mishandle is counted and dropped, never fatal
                v.link.counters["handler_errors"] += 1
                v.link._event(self.t, f"error handling {msg.get_type()}: {type(exc).__name__}: {exc}")
        return self.faults.replies(index, self.t, out)

    def tick(self) -> list:
        """One control period: supervise, fly, integrate; returns [(index, [messages to send])]."""
        env = self.cfg["environment"]
        t = self.t
        out = []
        a = self.period_s / 1.0                       # the gusts' step over their 1 s correlation time
        kick, mean = env["wind_gust_n"] * math.sqrt(2 * a), env["wind_mean_n"]
        for v in self.vehicles:
            for data in self.faults.injected(v.index, t):
                self.receive(v.index, data)          # the vehicle answers an attacker into the void
            v.link.supervise(t, v.state)
            if self.compiled:
                self._steer_and_fly(v, t, a, kick, mean)
            else:
                v.motor_cmd = v.link.control(t, v.state, v.par, self.period_s)
                # wind gusts: Ornstein-Uhlenbeck with a 1 s correlation time, seeded per vehicle
                g, gauss = v.gust, v.rng.gauss
                for i in range(3):
                    g[i] += -a * g[i] + kick * gauss(0.0, 1.0)
                wind = (mean[0] + g[0], mean[1] + g[1], mean[2] + g[2])
                fly(v.state, v.motor_cmd, v.par, self.dt, self.substeps, t, v.arm_motion, wind)
            # telemetry describes the state just integrated, so it carries that state's time
            # (time_boot_ms is when the estimate holds, as PX4 stamps its estimator output)
            t_state = t + self.period_s
            # what the vehicle reports is its estimate (its own controllers fly on the truth)
            v.nav.step(self.period_s)
            out.append((v.index, self.faults.outgoing(v.index, t, v.link.telemetry(t_state, v.estimate))))
        self.k += 1
        return out

    def _constants(self, v: Vehicle, gust_a: float, gust_kick: float, wind_mean):
        return vk.vehicle_constants(v.link.gains, v.par.inertia_kg_m2, v.par.vector, v.arm_motion, self.period_s,
                                    v.par.max_thrust_n, self.dt, self.substeps, gust_a, gust_kick, wind_mean)

    def _steer_and_fly(self, v: Vehicle, t: float, gust_a: float, gust_kick: float, wind_mean) -> None:
        target = v.link.attitude_target(t, v.state, self.period_s)
        if v.consts_gains is not v.link.gains:            # first period, or a PARAM_SET since
            v.consts, v.consts_gains = self._constants(v, gust_a, gust_kick, wind_mean), v.link.gains
        gauss, st = v.rng.gauss, v.state
        z0, z1, z2 = gauss(0.0, 1.0), gauss(0.0, 1.0), gauss(0.0, 1.0)     # the gust's draws, as before
        if target is None:
            v.io[vk.IO_QSP:] = (1.0, 0.0, 0.0, 0.0, 0.0, z0, z1, z2, t, 0.0)
        else:
            q, thrust = target
            v.io[vk.IO_QSP:] = (q[0], q[1], q[2], q[3], thrust, z0, z1, z2, t, 1.0)
        x = st.vector()
        vk.steer_and_fly(x, v.io, v.consts)
        st.set_vector(x)
        v.motor_cmd = v.io[vk.IO_CMD:vk.IO_CMD + 4].tolist()
