"""The excavator simulator's tick: bus in -> valve driver -> plant integration -> sensors out.

Deterministic: time is the tick count; the real-time runner only paces the ticks on the
monotonic clock, the lockstep harness calls them back to back.
"""
from __future__ import annotations

import math
import random
import time

from drivers.can.codec import Codec
from drivers.can.records import message_set
from drivers.geometry import FrontGeometry
from sim_hil.ecu.excavator_can import ExcavatorEcus, ValveDriver
from sim_hil.faults import FaultInjector
from sim_hil.plants import excavator as plant
from sim_hil.sensors import PressureTransducer, Resolver

SIM_RUNNING, SIM_STOPPING = 1, 2   # SIM_HB.state (0 = INIT in the DBC)


def initial_joints(cfg: dict) -> tuple:
    s = cfg["simulation"]
    if s["initial_pose"] == "joints":
        return tuple(math.radians(v) for v in s["initial_joints_deg"])
    t = cfg["trajectory"]
    geo = FrontGeometry.from_config(cfg["machine"])
    return geo.inverse(t["start_tip_m"][0], t["start_tip_m"][1], math.radians(t["bucket_attitude_deg"]))


def _plant_change(cfg: dict, codec: Codec):
    """(variant, its overrides, delay after RUN in ns, the heartbeat's RUN code) or None."""
    s = cfg["simulation"]
    variant = s["plant_change_variant"]
    if variant == "none":
        return None
    from drivers.config import named_set
    change = named_set("simulation.plant_change_variant", variant, cfg["plant_variants"], "plant_variants", also="none")
    choices = codec.db.get_message_by_name("CTRL_HB").get_signal_by_name("state").choices
    run_code = next(int(k) for k, v in choices.items() if str(v) == "RUN")
    return variant, change, int(round(s["plant_change_after_run_s"] * 1e9)), run_code


class ExcavatorSim:
    def __init__(self, cfg: dict, bus, codec: Codec, settle_s: float = 1.0):
        s, sen = cfg["simulation"], cfg["sensors"]
        self.cfg = cfg
        self.p = plant.Params.from_config(cfg)
        self.bus = bus
        self.tick_ns = int(round(1e9 / s["ecu_rate_hz"]))
        self.substeps = s["plant_rate_hz"] // s["ecu_rate_hz"]
        self.h_s = 1.0 / s["plant_rate_hz"]
        self.sensor_ticks = max(1, int(round(s["sensor_period_s"] * s["ecu_rate_hz"])))
        self.feedback_ticks = max(1, int(round(s["feedback_period_s"] * s["ecu_rate_hz"])))
        self.heartbeat_ticks = max(1, int(round(s["heartbeat_period_s"] * s["ecu_rate_hz"])))
        rng = random.Random(sen["seed"])
        resolvers = [Resolver(sen["resolver_resolution_deg"], sen["resolver_noise_deg"], sen["rate_noise_deg_s"],
                              sen["rate_filter_tau_s"], rng) for _ in range(4)]
        transducers = [PressureTransducer(sen["pressure_noise_pa"], rng) for _ in range(9)]
        self.ecu = ExcavatorEcus(codec, resolvers, transducers,
                                 ValveDriver(int(s["valve_driver_timeout_s"] * 1e9)), s["scenario_id"],
                                 message_set(cfg["bus"]))
        self.faults = FaultInjector(codec, cfg["faults"], codec.frame_id("VALVE_CMD_1"))
        self.x = plant.holding_state(initial_joints(cfg), self.p)
        self.u = [0.0] * 6
        # let pressures and the pump settle with the valves neutral before the bus goes live
        self.x = plant.rk4(self.x, self.u, self.p, self.h_s, int(settle_s / self.h_s))
        for r, rate in zip(resolvers, self.x[3:6] + [self.x[plant.DSWING]]):
            r.rate_state = rate
        self.k = 0
        self.state = SIM_RUNNING
        self.nonfinite = False
        self._plant_change = _plant_change(cfg, codec)
        self._run_seen_ns = None
        self.plant_events = []          # applied changes, for the runner's log (drained there)
        self._pending: list = []

    def poll(self) -> None:
        """Take frames off the bus as they arrive; they are handled at the next tick."""
        while True:
            f = self.bus.recv()
            if f is None:
                return
            self._pending.append(f)

    @property
    def t_ns(self) -> int:
        return self.k * self.tick_ns

    def change_plant(self, overrides: dict) -> None:
        """Change the plant's parameters from now on, the state carried over: e.g. material
        dropped into the bucket (a plant variant's overrides: bucket mass, centre, inertia).  The
        test rig's hand on the machine, not a bus message, so the controller learns of it only
        through its sensors."""
        from drivers.config import set_path
        from drivers.excavator_config import check
        cfg = self.cfg
        for key, value in overrides.items():
            cfg = set_path(cfg, key, value)
        self.cfg = check(cfg)
        self.p = plant.Params.from_config(self.cfg)

    def _scheduled_change(self, t_ns: int) -> None:
        """simulation.plant_change_variant: applied plant_change_after_run_s after the controller's
        heartbeat first says RUN (the rig loading the bucket partway through a task)."""
        variant, overrides, after_ns, run_code = self._plant_change
        if self._run_seen_ns is None:
            if self.ecu.controller_state == run_code:
                self._run_seen_ns = t_ns
            return
        if t_ns - self._run_seen_ns >= after_ns:
            self.change_plant(overrides)
            self.plant_events.append({"t_s": t_ns / 1e9, "variant": variant,
                                      "after_run_s": (t_ns - self._run_seen_ns) / 1e9})
            self._plant_change = None

    def tick(self):
        """Advance one ECU tick.  Returns (rx log, tx log, ground truth or None)."""
        t_ns = self.t_ns
        self.poll()
        frames, self._pending = self._pending, []
        frames = self.faults.filter_rx(frames, t_ns)
        rx_log = [self.ecu.on_frame(f, t_ns) for f in frames]
        if self._plant_change is not None:
            self._scheduled_change(t_ns)
        self.u = self.ecu.driver.coil_currents_a(t_ns)
        x, p, u, h = self.x, self.p, self.u, self.h_s
        x = plant.rk4(x, u, p, h, self.substeps)
        if not math.isfinite(sum(x)):      # a NaN or inf anywhere propagates into the sum
            self.nonfinite = True
            raise FloatingPointError(f"plant state became non-finite at t = {t_ns / 1e9:.3f} s")
        self.x = x
        dt = self.tick_ns * 1e-9
        rates = (x[3], x[4], x[5], x[plant.DSWING])
        for r, rate in zip(self.ecu.resolvers, rates):
            r.track(rate, dt)
        self.k += 1
        tx = []
        gt = None
        if self.k % self.sensor_ticks == 0:
            angles = [x[0], x[1], x[2], x[plant.SWING]]
            pressures = list(x[plant.P0:plant.P0 + 6]) + [x[plant.PUMP_P0], x[plant.PUMP_P0 + 1], p.p_pilot_supply]
            tx += self.ecu.sensor_frames(angles, pressures)
            gt = plant.ground_truth(x, u, p)
            gt["t_s"] = self.t_ns * 1e-9
        if self.k % self.feedback_ticks == 0:
            tx += self.ecu.feedback_frames(u)
        if self.k % self.heartbeat_ticks == 0:
            tx.append(self.ecu.heartbeat_frame(self.state, self.t_ns))
        tx_log = [self.send(fid, data) for fid, data in self.faults.apply(tx, t_ns)]
        return rx_log, tx_log, gt

    def send(self, fid: int, data: bytes) -> dict:
        """One frame onto the bus; returns its /can/tx log record."""
        ok = self.bus.send(fid, data)
        # tx_ns: monotonic time just after the send, for latency figures only (never read back)
        return {"id": fid, "data": data.hex(), "ok": ok, "tx_ns": time.monotonic_ns()}
