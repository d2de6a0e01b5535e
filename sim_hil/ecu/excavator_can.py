"""The ECUs the excavator plant pretends to be, on the CAN bus.

* four resolver modules (ANG_*), one pressure I/O module (PRESS_1..3), every 10 ms;
* the EPPR valve driver: takes VALVE_CMD_1/2 (checked like any receiver: DLC, CRC, alive
  counter), drives the six coils, reports VALVE_FB_1/2 every 100 ms, and drops its coils to
  0 mA by itself when commands stop for `valve_driver_timeout_s`.  After a timeout, a
  disable, or at power-up it is 'not armed': it energises again only after a neutral
  (all 0 mA) command with enable = 0xA, so nothing moves on its own after a fault.  Its
  'cmd_timeout' status stays set from the timeout until that re-arm;
* the simulator heartbeat SIM_HB.
Time is the simulator's own (ns since start), so the same code runs in lockstep and HIL.
"""
from __future__ import annotations

from drivers.can import codec as cc
from drivers.can.e2e import next_counter
from drivers.can.receiver import Receiver
from drivers.can.records import (COMMAND_MESSAGES, ENABLE_ENERGISE, SENSOR_MESSAGES, Pressures1, Pressures2,
                                 Pressures3, ResolverAngle, SensorsFd, SimHeartbeat, ValveFb1, ValveFb2, message_set)

TX_SLOW = ("VALVE_FB_1", "VALVE_FB_2", "SIM_HB")
RX = COMMAND_MESSAGES["classic"] + ("CTRL_HB",)        # the classic set (the default)
TX = SENSOR_MESSAGES["classic"] + TX_SLOW


def names(kind: str) -> tuple[tuple, tuple]:
    """(received, sent) messages of the simulated ECUs for a message set."""
    return COMMAND_MESSAGES[kind] + ("CTRL_HB",), SENSOR_MESSAGES[kind] + TX_SLOW


def bus_names(cfg: dict) -> tuple:
    """Every message the simulated ECUs receive or send (their kernel filter on socketcan)."""
    rx, tx = names(message_set(cfg["bus"]))
    return rx + tx


class ValveDriver:
    """Two command groups (VALVE_CMD_1: coils 0-2, VALVE_CMD_2: coils 3-5)."""

    def __init__(self, timeout_ns: int, max_current_ma: float = 1000.0):
        self.timeout_ns = timeout_ns
        self.max_ma = max_current_ma
        self.setpoint_ma = [0.0] * 6
        self.last_rx_ns = [None, None]
        self.armed = [False, False]
        self.timed_out = [False, False]
        self.timeouts = 0

    def command(self, group: int, currents_ma: tuple, enable: int, t_ns: int) -> None:
        self.last_rx_ns[group] = t_ns
        if enable != ENABLE_ENERGISE:
            self.armed[group] = False
        elif not self.armed[group] and all(c == 0.0 for c in currents_ma):
            self.armed[group] = True
            # the timeout stays latched in the status until the driver re-arms: commands that
            # resume after it must not turn "cmd_timeout" into a bare "not_armed", which hides why
            self.timed_out[group] = False
        for i, c in enumerate(currents_ma):
            self.setpoint_ma[3 * group + i] = min(max(c, 0.0), self.max_ma) if self.armed[group] else 0.0

    def coil_currents_a(self, t_ns: int) -> list:
        for g in (0, 1):
            last = self.last_rx_ns[g]
            if last is not None and not self.timed_out[g] and t_ns - last > self.timeout_ns:
                self.timed_out[g] = True
                self.armed[g] = False
                self.timeouts += 1
                for i in range(3):
                    self.setpoint_ma[3 * g + i] = 0.0
        return [c * 1e-3 for c in self.setpoint_ma]


class ExcavatorEcus:
    def __init__(self, codec: cc.Codec, resolvers: list, transducers: list, valve_driver: ValveDriver,
                 scenario_id: int, kind: str = "classic"):
        self.codec = codec
        self.fd = kind == "fd"
        rx, tx = names(kind)
        self.rx = Receiver(codec, rx, tx)
        self.command_ids = {codec.frame_id(n): i for i, n in enumerate(COMMAND_MESSAGES[kind])}
        self.resolvers = resolvers          # boom, arm, bucket, swing
        self.transducers = transducers      # 9: six chambers, pump 1, pump 2, pilot
        self.driver = valve_driver
        self.counters = {n: 0 for n in tx}
        self.scenario_id = scenario_id
        self.e2e_error = [False, False]
        self.controller_state = None

    def on_frame(self, frame, t_ns: int) -> dict:
        out = self.rx.feed(frame.frame_id, frame.data, frame.rx_ns, is_extended=frame.is_extended,
                           is_error=frame.is_error, is_remote=frame.is_remote)
        if isinstance(out, cc.Decoded):
            r = out.record
            if out.name == "VALVE_CMD_1":
                self.driver.command(0, (r.boom_up_ma, r.boom_down_ma, r.arm_in_ma), r.enable, t_ns)
                self.e2e_error[0] = False
            elif out.name == "VALVE_CMD_2":
                self.driver.command(1, (r.arm_out_ma, r.bucket_curl_ma, r.bucket_dump_ma), r.enable, t_ns)
                self.e2e_error[1] = False
            elif out.name == "VALVE_CMD_FD":       # one frame drives both coil groups
                self.driver.command(0, (r.boom_up_ma, r.boom_down_ma, r.arm_in_ma), r.enable, t_ns)
                self.driver.command(1, (r.arm_out_ma, r.bucket_curl_ma, r.bucket_dump_ma), r.enable, t_ns)
                self.e2e_error = [False, False]
            elif out.name == "CTRL_HB":
                self.controller_state = r.state
            return {"id": frame.frame_id, "data": frame.data.hex(), "rx_ns": frame.rx_ns, "result": "ok"}
        group = self.command_ids.get(out.frame_id)
        if group is not None:
            if self.fd:
                self.e2e_error = [True, True]
            else:
                self.e2e_error[group] = True
        return {"id": frame.frame_id, "data": frame.data.hex(), "rx_ns": frame.rx_ns, "result": out.kind}

    def _frame(self, name: str, record) -> tuple[int, bytes]:
        fid, data, _ = self.codec.encode(name, record, self.counters[name])
        self.counters[name] = next_counter(self.counters[name])
        return fid, data

    def sensor_frames(self, angles_rad: list, pressures_pa: list) -> list:
        if self.fd:
            return [self._sensors_fd(angles_rad, pressures_pa)]
        out = []
        for name, res, ang in zip(("ANG_BOOM", "ANG_ARM", "ANG_BUCKET", "ANG_SWING"), self.resolvers, angles_rad):
            a, r = res.sample(ang)
            out.append(self._frame(name, ResolverAngle(a, r, 3)))
        p = [t.sample(v) for t, v in zip(self.transducers, pressures_pa)]
        out.append(self._frame("PRESS_1", Pressures1(p[0], p[1], p[2])))
        out.append(self._frame("PRESS_2", Pressures2(p[3], p[4], p[5])))
        out.append(self._frame("PRESS_3", Pressures3(p[6], p[7], p[8])))
        return out

    def _sensors_fd(self, angles_rad: list, pressures_pa: list) -> tuple[int, bytes]:
        ar = []
        for res, ang in zip(self.resolvers, angles_rad):
            ar += res.sample(ang)
        p = [t.sample(v) for t, v in zip(self.transducers, pressures_pa)]
        return self._frame("SENSORS_FD", SensorsFd(*ar, 3, 3, 3, 3, *p))

    def feedback_frames(self, coil_a: list) -> list:
        d = self.driver
        ma = [round(c * 1e3, 1) for c in coil_a]
        st = [(int(d.timed_out[g]), int(not d.armed[g]), int(self.e2e_error[g])) for g in (0, 1)]
        return [self._frame("VALVE_FB_1", ValveFb1(ma[0], ma[1], ma[2], *st[0])),
                self._frame("VALVE_FB_2", ValveFb2(ma[3], ma[4], ma[5], *st[1]))]

    def heartbeat_frame(self, state: int, t_ns: int) -> tuple[int, bytes]:
        return self._frame("SIM_HB", SimHeartbeat(state, self.scenario_id, (t_ns // 1_000_000) & 0xFFFFFFFF))

