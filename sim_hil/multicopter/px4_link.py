"""One virtual vehicle's PX4 personality on its offboard (API) link, transport-free.

What a MAVLink client sees (../shared/reference/px4-offboard.md): HEARTBEAT at 1 Hz from
MAV_AUTOPILOT_PX4 / QUADROTOR with custom_mode = main << 16 | sub << 24; COMMAND_ACK for every
COMMAND_LONG; arming (400) and DO_SET_MODE (176) with PX4's rules — OFFBOARD only with a
setpoint stream fresher than 0.5 s (above 2 Hz) that already exists; REQUEST_MESSAGE (512),
SET_MESSAGE_INTERVAL (511); PARAM_REQUEST_LIST / READ / SET; the default telemetry streams at
PX4's rates; the offboard-loss failsafe: no setpoint for COM_OF_LOSS_T in OFFBOARD -> the
COM_OBL_RC_ACT action.  Messages for other system ids are ignored and counted; garbage, unknown
ids and NaN fields are counted, never fatal.

`handle(msg, t)` takes a decoded message and returns replies; `telemetry(t, state)` returns the
streams due; `control(...)` turns the active setpoint into motor commands.  Time is passed in.
"""
from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mav

from drivers.mavlink_link import SeqLoss, parse_datagram
from drivers.mavlink_signing import is_signature_reject
from drivers.mavlink_signing import link as signed_link

from drivers.rotations import euler_from_quat
from sim_hil.multicopter import px4_control as ctl
from sim_hil.multicopter.quad import mix

MANUAL, ALTCTL, POSCTL, AUTO, ACRO, OFFBOARD, STABILIZED = 1, 2, 3, 4, 5, 6, 7
AUTO_READY, AUTO_TAKEOFF, AUTO_LOITER, AUTO_MISSION, AUTO_RTL, AUTO_LAND = 1, 2, 3, 4, 5, 6
MODE_NAMES = {(MANUAL, 0): "MANUAL", (ALTCTL, 0): "ALTCTL", (POSCTL, 0): "POSCTL", (OFFBOARD, 0): "OFFBOARD",
              (STABILIZED, 0): "STABILIZED", (AUTO, AUTO_LOITER): "HOLD", (AUTO, AUTO_LAND): "LAND",
              (AUTO, AUTO_RTL): "RTL", (AUTO, AUTO_TAKEOFF): "TAKEOFF"}
# COM_OBL_RC_ACT: what the vehicle does when the offboard stream is lost
LOSS_ACTIONS = {0: (POSCTL, 0), 1: (ALTCTL, 0), 2: (STABILIZED, 0), 3: (AUTO, AUTO_RTL), 4: (AUTO, AUTO_LAND),
                5: (AUTO, AUTO_LOITER), 6: None, 7: None}   # 6 terminate, 7 disarm

# PX4's default streams on the onboard link (Hz), the subset this vehicle produces
DEFAULT_STREAMS = {mav.MAVLINK_MSG_ID_HEARTBEAT: 1.0, mav.MAVLINK_MSG_ID_ATTITUDE: 100.0,
                   mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0, mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
                   mav.MAVLINK_MSG_ID_ODOMETRY: 30.0, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50.0,
                   mav.MAVLINK_MSG_ID_SYS_STATUS: 5.0, mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
                   mav.MAVLINK_MSG_ID_ALTITUDE: 10.0, mav.MAVLINK_MSG_ID_VFR_HUD: 10.0,
                   mav.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0, mav.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
                   mav.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5}

DEFAULT_PARAMS = {
    "COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 0, "COM_RCL_EXCEPT": 4, "COM_FAIL_ACT_T": 0.0,
    "MPC_THR_HOVER": 0.5, "MPC_XY_P": 0.95, "MPC_Z_P": 1.0, "MPC_XY_VEL_P_ACC": 1.8, "MPC_XY_VEL_I_ACC": 0.4,
    "MPC_XY_VEL_D_ACC": 0.2, "MPC_Z_VEL_P_ACC": 4.0, "MPC_Z_VEL_I_ACC": 2.0, "MPC_Z_VEL_D_ACC": 0.0,
    "MPC_XY_VEL_MAX": 12.0, "MPC_Z_VEL_MAX_DN": 1.5, "MPC_TILTMAX_AIR": 45.0, "MPC_LAND_SPEED": 0.7,
    "MC_ROLL_P": 6.5, "MC_PITCH_P": 6.5, "MC_YAW_P": 2.8, "MC_ROLLRATE_MAX": 220.0, "MC_PITCHRATE_MAX": 220.0,
    "MC_YAWRATE_MAX": 200.0, "MC_ROLLRATE_P": 0.15, "MC_ROLLRATE_I": 0.2, "MC_ROLLRATE_D": 0.003,
    "MC_PITCHRATE_P": 0.15, "MC_PITCHRATE_I": 0.2, "MC_PITCHRATE_D": 0.003, "MC_YAWRATE_P": 0.2,
    "MC_YAWRATE_I": 0.1, "MC_YAWRATE_D": 0.0, "MAV_SYS_ID": 1, "MAV_TYPE": 2,
}
INT_PARAMS = {"COM_OBL_RC_ACT", "COM_RCL_EXCEPT", "MAV_SYS_ID", "MAV_TYPE"}
SETPOINT_FRESH_S = 0.5          # PX4 wants the stream above 2 Hz
ORIGIN_LAT_E7, ORIGIN_LON_E7, ORIGIN_ALT_MM = 473977420, 85455940, 488000   # PX4 SITL's default home


class Px4Link:
    def __init__(self, sysid: int, params: dict | None = None, signing_key: bytes | None = None,
                 signing_timestamp: int = 0):
        self.sysid = sysid
        self.params = dict(DEFAULT_PARAMS)
        self.params["MAV_SYS_ID"] = sysid
        if params:
            self.params.update(params)
        self.mav = signed_link(sysid, 1, signing_key, signing_timestamp)
        self.armed = False
        self.mode = (POSCTL, 0)
        self.failsafe = False
        self.setpoint = None            # ("attitude", q, thrust) | ("position", p, yaw, v)
        self.setpoint_t = -math.inf
        self.offboard_since = None
        self.hold_point = None
        self.intervals = {k: 1.0 / v for k, v in DEFAULT_STREAMS.items()}
        self.next_due = {k: 0.0 for k in self.intervals}
        self.counters = {"garbage": 0, "bad_signature": 0, "unknown": 0, "nan": 0, "foreign_target": 0, "commands": 0,
                         "rejected_commands": 0, "setpoints": 0, "handler_errors": 0,
                         # frames missing from the senders' numbering (PX4: rx_message_lost_count)
                         "seq_lost": 0}
        self.seq_loss = SeqLoss()
        self.events: list = []          # (t, text) mode/arming/failsafe changes, for logs and tests
        self.failsafe_log: list = []    # {t_s, last_setpoint_t_s, action} per offboard-loss failsafe
        self.gains = ctl.Gains(self.params)
        self.pos_ctl = ctl.PositionController()
        self.rate_ctl = ctl.RateController()
        self.boot_t = 0.0

    # ---- helpers ---------------------------------------------------------------------------
    @property
    def custom_mode(self) -> int:
        return (self.mode[0] << 16) | (self.mode[1] << 24)

    @property
    def mode_name(self) -> str:
        return MODE_NAMES.get(self.mode, f"{self.mode}")

    def _event(self, t, text):
        self.events.append((t, text))

    def _ack(self, cmd, result, target_sys=0, target_comp=0):
        return self.mav.command_ack_encode(cmd, result, 0, 0, target_sys, target_comp)

    def _fresh(self, t) -> bool:
        return t - self.setpoint_t <= SETPOINT_FRESH_S

    def _for_us(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        if ts not in (0, self.sysid):
            self.counters["foreign_target"] += 1
            return False
        return True

    # ---- incoming ----------------------------------------------------------------------------
    def parse(self, data: bytes, t: float = 0.0) -> list:
        """Bytes from the link -> decoded messages; bad bytes are counted, not raised."""
        try:
            msgs, left_over = parse_datagram(self.mav, data)
        except Exception:       # pymavlink raises on some malformed input even in robust mode
            self.counters["garbage"] += 1
            return []
        if left_over:           # a partial frame at the datagram's end: garbage
            self.counters["garbage"] += 1
        good = []
        for m in msgs:
            if is_signature_reject(m):
                # unsigned, forged or replayed with signing on: refused, and said so (row 20)
                self.counters["bad_signature"] += 1
                if self.counters["bad_signature"] in (1, 10, 100, 1000):
                    self._event(t, f"ALARM: {self.counters['bad_signature']} frame(s) refused by signing")
            elif m.get_type() == "BAD_DATA":
                self.counters["garbage"] += 1
            elif m.get_type() == "UNKNOWN" or m.get_msgId() < 0:
                self.counters["unknown"] += 1
            else:
                self.counters["seq_lost"] += self.seq_loss.see(m)
                good.append(m)
        return good

    def handle(self, msg, t: float, state) -> list:
        typ = msg.get_type()
        if typ == "HEARTBEAT":
            return []
        if not self._for_us(msg):
            return []
        if typ == "COMMAND_LONG":
            self.counters["commands"] += 1
            return self._command(msg, t, state)
        if typ == "SET_ATTITUDE_TARGET":
            q = tuple(msg.q)
            if not all(math.isfinite(v) for v in (*q, msg.thrust)) or abs(sum(c * c for c in q) - 1.0) > 0.1:
                self.counters["nan"] += 1
                return []
            if msg.type_mask & 128:       # attitude ignored: rates only are not supported here
                self.counters["rejected_commands"] += 1
                return []
            self.setpoint = ("attitude", q, min(max(msg.thrust, 0.0), 1.0))
            self.setpoint_t = t
            self.counters["setpoints"] += 1
            return []
        if typ == "SET_POSITION_TARGET_LOCAL_NED":
            if msg.coordinate_frame != mav.MAV_FRAME_LOCAL_NED or msg.type_mask & 512:
                self.counters["rejected_commands"] += 1
                return []
            p = (msg.x, msg.y, msg.z)
            v = (msg.vx, msg.vy, msg.vz)
            if msg.type_mask & 7 or not all(math.isfinite(c) for c in p):
                self.counters["nan" if not all(math.isfinite(c) for c in p) else "rejected_commands"] += 1
                return []
            v = tuple(c if math.isfinite(c) and not (msg.type_mask & 56) else 0.0 for c in v)
            yaw = msg.yaw if math.isfinite(msg.yaw) and not (msg.type_mask & 1024) else 0.0
            self.setpoint = ("position", p, yaw, v)
            self.setpoint_t = t
            self.counters["setpoints"] += 1
            return []
        if typ == "PARAM_REQUEST_LIST":
            names = sorted(self.params)
            return [self._param_value(n, i, len(names)) for i, n in enumerate(names)]
        if typ == "PARAM_REQUEST_READ":
            names = sorted(self.params)
            name = msg.param_id if msg.param_index < 0 else (names[msg.param_index] if msg.param_index < len(names) else None)
            if isinstance(name, bytes):
                name = name.decode(errors="replace")
            name = (name or "").rstrip("\x00")
            return [self._param_value(name, names.index(name), len(names))] if name in self.params else []
        if typ == "PARAM_SET":
            name = msg.param_id.decode(errors="replace") if isinstance(msg.param_id, bytes) else msg.param_id
            name = name.rstrip("\x00")
            names = sorted(self.params)
            if name not in self.params or not math.isfinite(msg.param_value):
                self.counters["rejected_commands"] += 1
                return []
            self.params[name] = int(msg.param_value) if name in INT_PARAMS else float(msg.param_value)
            self.gains = ctl.Gains(self.params)
            return [self._param_value(name, names.index(name), len(names))]
        if typ == "MISSION_REQUEST_LIST":
            return [self.mav.mission_count_encode(msg.get_srcSystem(), msg.get_srcComponent(), 0, 0)]
        if typ == "TIMESYNC":
            if msg.tc1 == 0:
                return [self.mav.timesync_encode(int(t * 1e9), msg.ts1)]
            return []
        return []

    def _param_value(self, name, index, count):
        v = self.params[name]
        ptype = mav.MAV_PARAM_TYPE_INT32 if name in INT_PARAMS else mav.MAV_PARAM_TYPE_REAL32
        if name in INT_PARAMS:   # PX4 sends int params bytewise in the float field
            import struct
            value = struct.unpack("<f", struct.pack("<i", int(v)))[0]
        else:
            value = float(v)
        return self.mav.param_value_encode(name.encode(), value, ptype, count, index)

    def _command(self, m, t, state) -> list:
        cmd = m.command
        src = (m.get_srcSystem(), m.get_srcComponent())
        ok, rej, unsup, denied = (mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_TEMPORARILY_REJECTED,
                                  mav.MAV_RESULT_UNSUPPORTED, mav.MAV_RESULT_DENIED)
        if cmd == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            if not math.isfinite(m.param1):
                self.counters["nan"] += 1
                return [self._ack(cmd, denied, *src)]
            if m.param1 >= 0.5:
                if self.armed:
                    return [self._ack(cmd, ok, *src)]
                if self.mode == (OFFBOARD, 0) and not self._fresh(t):
                    self.counters["rejected_commands"] += 1
                    return [self._ack(cmd, rej, *src)]
                self.armed = True
                self.failsafe = False
                self.pos_ctl.reset()
                self.rate_ctl.reset()
                self.hold_point = (tuple(state.p), euler_from_quat(state.q)[2])
                self._event(t, "armed")
                return [self._ack(cmd, ok, *src)]
            landed = state.p[2] > -0.05
            forced = math.isfinite(m.param2) and int(m.param2) == 21196
            if self.armed and not landed and not forced:
                self.counters["rejected_commands"] += 1
                return [self._ack(cmd, denied, *src)]
            self.armed = False
            self._event(t, "disarmed")
            return [self._ack(cmd, ok, *src)]
        if cmd == mav.MAV_CMD_DO_SET_MODE:
            if not all(math.isfinite(v) for v in (m.param1, m.param2, m.param3)):
                self.counters["nan"] += 1
                return [self._ack(cmd, denied, *src)]
            if not int(m.param1) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return [self._ack(cmd, unsup, *src)]
            main, sub = int(m.param2) & 0xFF, int(m.param3) & 0xFF   # PX4 casts to uint8
            if main == OFFBOARD:
                if not self._fresh(t) or self.setpoint is None:
                    self.counters["rejected_commands"] += 1
                    return [self._ack(cmd, rej, *src)]
                sub = 0
            elif (main, sub) not in MODE_NAMES and main not in (MANUAL, ALTCTL, POSCTL, STABILIZED, ACRO):
                return [self._ack(cmd, unsup, *src)]
            self._set_mode((main, sub), t, state)
            return [self._ack(cmd, ok, *src)]
        if cmd == mav.MAV_CMD_REQUEST_MESSAGE:
            mid = int(m.param1) if math.isfinite(m.param1) else -1
            msg = self._one_shot(mid, t, state, src)
            if msg is None:
                return [self._ack(cmd, unsup, *src)]
            return [self._ack(cmd, ok, *src), msg]
        if cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            if not (math.isfinite(m.param1) and math.isfinite(m.param2)):
                self.counters["nan"] += 1
                return [self._ack(cmd, denied, *src)]
            mid, us = int(m.param1), m.param2
            if mid not in DEFAULT_STREAMS:
                return [self._ack(cmd, unsup, *src)]        # only the streams this vehicle produces
            if us < 0:
                self.intervals.pop(mid, None)
            elif us == 0:
                self.intervals[mid] = 1.0 / DEFAULT_STREAMS.get(mid, 1.0)
            else:
                self.intervals[mid] = us / 1e6
            self.next_due.setdefault(mid, t)
            return [self._ack(cmd, ok, *src)]
        if cmd in (mav.MAV_CMD_NAV_LAND,):
            self._set_mode((AUTO, AUTO_LAND), t, state)
            return [self._ack(cmd, ok, *src)]
        return [self._ack(cmd, unsup, *src)]

    def _set_mode(self, mode, t, state) -> None:
        if mode != self.mode:
            self.mode = mode
            self._event(t, f"mode {self.mode_name}")
            self.pos_ctl.reset()
            if mode != (OFFBOARD, 0):
                self.hold_point = (tuple(state.p), euler_from_quat(state.q)[2])

    # ---- failsafe, telemetry ---------------------------------------------------------------------
    def supervise(self, t: float, state) -> None:
        if self.mode == (OFFBOARD, 0) and t - self.setpoint_t > self.params["COM_OF_LOSS_T"]:
            act = int(self.params["COM_OBL_RC_ACT"])
            self.failsafe = True
            self.failsafe_log.append({"t_s": t, "last_setpoint_t_s": self.setpoint_t, "action": act})
            self._event(t, f"failsafe: offboard setpoints lost for more than {self.params['COM_OF_LOSS_T']} s")
            target = LOSS_ACTIONS.get(act, (POSCTL, 0))
            if target is None:
                self.armed = False
                self._event(t, "disarmed by failsafe")
                target = (POSCTL, 0)
            self._set_mode(target, t, state)

    def _one_shot(self, mid, t, state, src):
        if mid == mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            caps = (mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mav.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                    | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                    | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)
            return self.mav.autopilot_version_encode(caps, (1 << 24) | (14 << 16) | (0 << 8) | 255, 0, 0, 0,
                                                     [0] * 8, [0] * 8, [0] * 8, 0, 0, self.sysid)
        if mid == 300 and hasattr(self.mav, "protocol_version_encode"):    # PROTOCOL_VERSION
            return self.mav.protocol_version_encode(200, 100, 200, [0] * 8, [0] * 8)
        return self._stream(mid, t, state)

    def _stream(self, mid, t, state):
        # whole microseconds first (as PX4's hrt clock), then floored to ms: t = k * 0.004 in
        # floating point must not land a millisecond early
        tb = (int(round((t - self.boot_t) * 1e6)) // 1000) & 0xFFFFFFFF
        p, v, w = state.p, state.v, state.w
        if mid == mav.MAVLINK_MSG_ID_HEARTBEAT:
            base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mav.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
            status = mav.MAV_STATE_CRITICAL if self.failsafe else (mav.MAV_STATE_ACTIVE if self.armed else mav.MAV_STATE_STANDBY)
            return self.mav.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, base, self.custom_mode, status)
        if mid == mav.MAVLINK_MSG_ID_ATTITUDE:
            roll, pitch, yaw = euler_from_quat(state.q)
            return self.mav.attitude_encode(tb, roll, pitch, yaw, w[0], w[1], w[2])
        if mid == mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            return self.mav.attitude_quaternion_encode(tb, *state.q, w[0], w[1], w[2])
        if mid == mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            return self.mav.local_position_ned_encode(tb, p[0], p[1], p[2], v[0], v[1], v[2])
        if mid == mav.MAVLINK_MSG_ID_ODOMETRY:
            nan_cov = [float("nan")] + [0.0] * 20
            return self.mav.odometry_encode(int((t - self.boot_t) * 1e6), mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_BODY_FRD,
                                            p[0], p[1], p[2], list(state.q), v[0], v[1], v[2], w[0], w[1], w[2],
                                            nan_cov, nan_cov, 0, mav.MAV_ESTIMATOR_TYPE_VISION, 100)
        if mid == mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            yaw = euler_from_quat(state.q)[2]
            lat = ORIGIN_LAT_E7 + int(p[0] / 6371000.0 * 180 / math.pi * 1e7)
            lon = ORIGIN_LON_E7 + int(p[1] / (6371000.0 * math.cos(math.radians(47.397742))) * 180 / math.pi * 1e7)
            return self.mav.global_position_int_encode(tb, lat, lon, ORIGIN_ALT_MM - int(p[2] * 1000), -int(p[2] * 1000),
                                                       int(v[0] * 100), int(v[1] * 100), int(v[2] * 100),
                                                       int((math.degrees(yaw) % 360) * 100))
        if mid == mav.MAVLINK_MSG_ID_SYS_STATUS:
            sensors = (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL | mav.MAV_SYS_STATUS_SENSOR_3D_MAG
                       | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | mav.MAV_SYS_STATUS_SENSOR_GPS
                       | mav.MAV_SYS_STATUS_AHRS | mav.MAV_SYS_STATUS_PREARM_CHECK)
            return self.mav.sys_status_encode(sensors, sensors, sensors, 200, 16200, 1000, 90, 0, 0, 0, 0, 0, 0)
        if mid == mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            landed = mav.MAV_LANDED_STATE_ON_GROUND if p[2] > -0.05 else mav.MAV_LANDED_STATE_IN_AIR
            return self.mav.extended_sys_state_encode(mav.MAV_VTOL_STATE_MC, landed)
        if mid == mav.MAVLINK_MSG_ID_ALTITUDE:
            return self.mav.altitude_encode(int((t - self.boot_t) * 1e6), -p[2], 488.0 - p[2], -p[2], -p[2], -p[2], float("nan"))
        if mid == mav.MAVLINK_MSG_ID_VFR_HUD:
            yaw = euler_from_quat(state.q)[2]
            return self.mav.vfr_hud_encode(math.hypot(v[0], v[1]), math.hypot(v[0], v[1]), int(math.degrees(yaw) % 360),
                                           50 if self.armed else 0, 488.0 - p[2], -v[2])
        if mid == mav.MAVLINK_MSG_ID_SYSTEM_TIME:
            return self.mav.system_time_encode(0, tb)
        if mid == mav.MAVLINK_MSG_ID_HOME_POSITION:
            return self.mav.home_position_encode(ORIGIN_LAT_E7, ORIGIN_LON_E7, ORIGIN_ALT_MM, 0.0, 0.0, 0.0,
                                                 [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0)
        if mid == mav.MAVLINK_MSG_ID_BATTERY_STATUS:
            return self.mav.battery_status_encode(0, mav.MAV_BATTERY_FUNCTION_ALL, mav.MAV_BATTERY_TYPE_LIPO, 2500,
                                                  [4050] * 4 + [65535] * 6, 1000, -1, -1, 90)
        return None

    def telemetry(self, t: float, state) -> list:
        out = []
        for mid, period in self.intervals.items():
            if t >= self.next_due.get(mid, 0.0):
                msg = self._stream(mid, t, state)
                if msg is not None:
                    out.append(msg)
                self.next_due[mid] = max(self.next_due.get(mid, 0.0) + period, t)
        return out

    # ---- flight control ---------------------------------------------------------------------------
    def attitude_target(self, t: float, state, dt: float):
        """What the attitude controller tracks this period: (q_sp, collective thrust 0..1) for the
        active mode and setpoint, or None when the motors are off (disarmed, or just landed)."""
        if not self.armed:
            return None
        hover = self.params["MPC_THR_HOVER"]
        if self.mode == (OFFBOARD, 0) and self.setpoint is not None:
            if self.setpoint[0] == "attitude":
                return self.setpoint[1], self.setpoint[2]
            _, p_sp, yaw_sp, v_ff = self.setpoint
            acc = self.pos_ctl.update(p_sp, state.p, state.v, self.gains, dt, v_ff)
            return ctl.thrust_to_attitude(acc, yaw_sp, hover)
        hp, hyaw = self.hold_point or (tuple(state.p), 0.0)
        if self.mode == (AUTO, AUTO_LAND):
            hp = (hp[0], hp[1], min(state.p[2] + self.params["MPC_LAND_SPEED"], 0.5))
            if state.p[2] > -0.05 and abs(state.v[2]) < 0.1:
                self.armed = False
                self._event(t, "landed and disarmed")
                return None
        acc = self.pos_ctl.update(hp, state.p, state.v, self.gains, dt)
        return ctl.thrust_to_attitude(acc, hyaw, hover)

    def control(self, t: float, state, par, dt: float) -> list:
        """Motor speed commands (rad/s) for the active mode and setpoint (the plain Python form of
        what vehicle_kernel.steer_and_fly does after attitude_target)."""
        target = self.attitude_target(t, state, dt)
        if target is None:
            return [0.0] * 4
        q_sp, thrust = target
        rate_sp = ctl.attitude_rate_sp(state.q, q_sp, self.gains)
        torque = self.rate_ctl.update(rate_sp, state.w, self.gains, dt, par.inertia_kg_m2)
        # collective thrust 0..1 of the motors' maximum (linear, PX4's THR_MDL_FAC = 0); the
        # vehicle's MPC_THR_HOVER is set to m g / T_max so PX4's hover convention holds
        return mix(thrust * par.max_thrust_n, torque, par)
