"""A well-behaved PX4 offboard client for one vehicle, transport-free (the 20 ms loop calls it).

Sequence (../shared/reference/px4-offboard.md): raise LOCAL_POSITION_NED to the loop's needs
(SET_MESSAGE_INTERVAL), stream setpoints from the loop itself for >= 1 s, arm (400), switch to
OFFBOARD (176: 1, 6, 0), check every COMMAND_ACK and retry TEMPORARILY_REJECTED, confirm armed and
OFFBOARD from the heartbeat, notice when the vehicle leaves OFFBOARD or its telemetry goes stale
(then stop commanding, request Hold, and report FAULT).  Own system id 245.
The FAULT's Hold request is re-sent every 0.1 s, five times at most, until the vehicle answers it
(COMMAND_ACK or a Hold heartbeat): a link that lost the telemetry may lose the first request too,
and one lost datagram must not leave the vehicle to the offboard-loss failsafe.
When the controller itself stops (SIGTERM), a vehicle it armed or flies is asked to Hold at once
(`stop`), not left on its last setpoint until the offboard-loss failsafe (COM_OF_LOSS_T).
Parameters the controller needs from the vehicle (`params_wanted`: name -> allowed range) are read
with PARAM_REQUEST_READ while the setpoints pre-stream; it does not arm before it has them all.
With the vehicle's COM_OF_LOSS_T among them, a gap in our own setpoint stream longer than it (this
process stalled) is a FAULT at the first cycle after it: the vehicle has failed safe by then, and
waiting for its 1 Hz heartbeat to say so would stream to it for up to a second more.
"""
from __future__ import annotations

import math
import struct

from pymavlink.dialects.v20 import common as mav

from drivers.mavlink_signing import link as signed_link
from drivers.rotations import quat_from_euler

CLIENT_SYSID = 245
OFFBOARD_MODE = 6 << 16
WAIT, STREAM, ARMING, SWITCHING, FLYING, FAULT = "WAIT", "STREAM", "ARMING", "SWITCHING", "FLYING", "FAULT"
STOPPING, HOLD = "STOPPING", "HOLD"
HOLD_MODE = (3 << 24) | (4 << 16)        # PX4 custom mode AUTO (4) . LOITER (3): Hold
OF_LOSS_PARAM = "COM_OF_LOSS_T"          # PX4's offboard-loss timeout (s): no setpoint for this long, failsafe


class OffboardClient:
    def __init__(self, target_sysid: int, stale_s: float = 0.5, prestream_s: float = 1.0, position_rate_hz: float = 100.0,
                 signing_key: bytes | None = None, signing_timestamp: int = 0, params_wanted: dict | None = None):
        self.target = target_sysid
        self.mav = signed_link(CLIENT_SYSID, 190, signing_key, signing_timestamp)
        self.state = WAIT
        self.reason = ""
        self.stale_s, self.prestream_s, self.rate_hz = stale_s, prestream_s, position_rate_hz
        self.t_state = 0.0
        self.pos = None            # (t received, p, v, t measured on the vehicle) from LOCAL_POSITION_NED
        self.pos_prev = None       # the sample before it: the acceleration for extrapolating
        # the vehicle's clock in ours: t_ours = t_vehicle + offset.  The smallest (arrival -
        # stamp) seen is the offset plus the shortest transit; the minimum is kept over two
        # 1 s buckets so a clock that steps (a vehicle reboot) is followed within 2 s.
        self.clock_offset = None
        self._offset_buckets = [math.inf, math.inf]
        self._bucket_t = None
        self.hb = None             # (t, custom_mode, armed)
        self.pending = None        # (command, sent_t, tries)
        self.rejections = 0
        self.rejected_nonfinite = 0
        self.events: list = []
        self.params_wanted = dict(params_wanted or {})     # name -> (lo, hi)
        self.params: dict = {}                             # name -> value, as the vehicle reported it
        self._param_asks: dict = {}                        # name -> (last request t, requests)
        self.fault_hold = None     # the FAULT's Hold request while unanswered: (last sent t, tries)
        self.fault_hold_answer = None   # how it was answered: "heartbeat" or the COMMAND_ACK result
        self.last_setpoint_t = None     # when the loop last streamed a setpoint to this vehicle

    def _go(self, t, state, reason=""):
        self.state, self.t_state, self.reason = state, t, reason
        self.events.append((t, state, reason))

    def receive(self, msg, t: float) -> None:
        if msg.get_srcSystem() != self.target:
            return
        typ = msg.get_type()
        if typ == "HEARTBEAT":
            self.hb = (t, msg.custom_mode, bool(msg.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED))
            if self.state == STOPPING and msg.custom_mode == HOLD_MODE:
                self.pending = None
                self._go(t, HOLD, "")             # the vehicle's own heartbeat says it holds
            elif self.fault_hold and msg.custom_mode == HOLD_MODE:
                self.fault_hold, self.fault_hold_answer = None, "heartbeat"
        elif typ == "LOCAL_POSITION_NED":
            vals = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
            if not all(math.isfinite(v) for v in vals):
                # a valid CRC does not make a number: never let a NaN reach the law (row 19)
                self.rejected_nonfinite += 1
                return
            stamp = msg.time_boot_ms / 1000.0
            if self.pos is not None and stamp > self.pos[3]:
                self.pos_prev = self.pos
            self.pos = (t, vals[:3], vals[3:], stamp)
            self._track_offset(t - stamp, t)
        elif typ == "PARAM_VALUE":
            self._param_value(msg, t)
        elif typ == "COMMAND_ACK" and self.fault_hold and msg.command == mav.MAV_CMD_DO_SET_MODE:
            # answered, whatever the answer: a refusal is the vehicle's to make (FAULT stays FAULT)
            if msg.result == mav.MAV_RESULT_TEMPORARILY_REJECTED:
                self.rejections += 1
                self.fault_hold = (-math.inf, self.fault_hold[1])
            else:
                self.fault_hold, self.fault_hold_answer = None, int(msg.result)
        elif typ == "COMMAND_ACK" and self.pending and msg.command == self.pending[0]:
            if msg.result == mav.MAV_RESULT_ACCEPTED:
                self.pending = None
                if self.state == ARMING:
                    self._go(t, SWITCHING)
                elif self.state == SWITCHING:
                    self._go(t, FLYING)
                elif self.state == STOPPING:
                    self._go(t, HOLD)             # accepted; the 1 Hz heartbeat would say so later
            elif msg.result == mav.MAV_RESULT_TEMPORARILY_REJECTED:
                self.rejections += 1
                self.pending = (self.pending[0], -math.inf, self.pending[2])   # retry next cycle
            else:
                self._go(t, FAULT, f"command {msg.command} refused with result {msg.result}")

    def _param_value(self, msg, t: float) -> None:
        name = msg.param_id.decode(errors="replace") if isinstance(msg.param_id, bytes) else msg.param_id
        name = name.rstrip("\x00")
        if name not in self.params_wanted or name in self.params:
            return
        value = msg.param_value
        if msg.param_type in (mav.MAV_PARAM_TYPE_INT32, mav.MAV_PARAM_TYPE_UINT32):
            value = struct.unpack("<i", struct.pack("<f", value))[0]    # PX4 packs ints bytewise
        lo, hi = self.params_wanted[name]
        if not (math.isfinite(value) and lo <= value <= hi):
            self._go(t, FAULT, f"vehicle reports {name} = {value}: expected a value in [{lo}, {hi}]")
            return
        self.params[name] = value

    def _ask_params(self, t: float) -> list:
        """PARAM_REQUEST_READ for every wanted parameter not yet reported, every 0.5 s, 5 times."""
        out = []
        for name in self.params_wanted:
            if name in self.params:
                continue
            last, n = self._param_asks.get(name, (-math.inf, 0))
            if t - last < 0.5:
                continue
            if n >= 5:
                self._go(t, FAULT, f"vehicle did not report {name} after 5 requests")
                return []
            self._param_asks[name] = (t, n + 1)
            out.append(self.mav.param_request_read_encode(self.target, 1, name.encode(), -1))
        return out

    def _track_offset(self, d: float, t: float) -> None:
        if self._bucket_t is None or t - self._bucket_t >= 1.0:
            self._offset_buckets = [self._offset_buckets[1], math.inf]
            self._bucket_t = t
        self._offset_buckets[1] = min(self._offset_buckets[1], d)
        self.clock_offset = min(self._offset_buckets)

    def sample_age(self, t: float) -> float:
        """How old the newest sample is at our time t, from its vehicle stamp (0 .. stale_s)."""
        return min(max(t - (self.pos[3] + self.clock_offset), 0.0), self.stale_s)

    def state_at(self, t: float) -> tuple:
        """Position and velocity extrapolated from the newest sample to our time t, with the
        sample's age from the vehicle's own stamp (a 100 Hz stream read by an unsynchronised
        20 ms loop is 0-10 ms old, and the sliding-mode law loses accuracy with every millisecond
        of it); the acceleration is the velocity's last difference.  Returns (p, v, age_s)."""
        _, p, v, stamp = self.pos
        age = self.sample_age(t)
        if self.pos_prev is None or age == 0.0:
            return p, v, age
        dt = stamp - self.pos_prev[3]
        a = [(v[k] - self.pos_prev[2][k]) / dt for k in range(3)]
        return (tuple(p[k] + v[k] * age + 0.5 * a[k] * age * age for k in range(3)),
                tuple(v[k] + a[k] * age for k in range(3)), age)

    def _command(self, t, cmd, *params) -> list:
        p = list(params) + [0.0] * (7 - len(params))
        tries = self.pending[2] + 1 if self.pending and self.pending[0] == cmd else 1
        if tries > 5:
            self._go(t, FAULT, f"command {cmd} not accepted after 5 tries")
            return []
        self.pending = (cmd, t, tries)
        return [self.mav.command_long_encode(self.target, 1, cmd, 0, *p)]

    def step(self, t: float, setpoint_msg) -> list:
        """Called by the loop every period with this period's setpoint message; returns what to send."""
        out = []
        if self.state == FAULT:
            return self._ask_hold_again(t)
        if self.state == WAIT:
            if self.hb is not None:
                out.append(self.mav.command_long_encode(self.target, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                        mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 1e6 / self.rate_hz,
                                                        0, 0, 0, 0, 0))
                self._go(t, STREAM)
            return out
        loss_s = self.params.get(OF_LOSS_PARAM)
        if (loss_s is not None and self.state in (SWITCHING, FLYING) and self.last_setpoint_t is not None
                and t - self.last_setpoint_t > loss_s):
            return self._fault_hold(t, f"setpoint stream stopped for {t - self.last_setpoint_t:.2f} s (this controller "
                                       f"stalled), longer than the vehicle's {OF_LOSS_PARAM} {loss_s:g} s: it has "
                                       "left OFFBOARD")
        # telemetry freshness and mode, once flying
        if self.pos is None or t - self.pos[0] > self.stale_s:
            if self.state in (FLYING, SWITCHING) or (self.pos is not None and self.state != STREAM):
                return self._fault_hold(t, "vehicle telemetry stale")
        if self.state == FLYING and self.hb and self.hb[1] != OFFBOARD_MODE and t - self.t_state > 2.0:
            return self._fault_hold(t, f"vehicle left OFFBOARD (custom mode 0x{self.hb[1]:08x})")
        out.append(setpoint_msg)            # the stream comes from the loop, every period
        self.last_setpoint_t = t
        if self.state == STREAM:
            out += self._ask_params(t)
            if self.state == FAULT:
                return out
            if t - self.t_state >= self.prestream_s and len(self.params) == len(self.params_wanted):
                self._go(t, ARMING)
        if self.state == ARMING and (self.pending is None or t - self.pending[1] > 0.5):
            out += self._command(t, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        elif self.state == SWITCHING and (self.pending is None or t - self.pending[1] > 0.5):
            out += self._command(t, mav.MAV_CMD_DO_SET_MODE, float(mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), 6.0, 0.0)
        return out

    def stop(self, t: float) -> list:
        """The controller is stopping: ask a vehicle it armed or flies to Hold.  Called every
        period; the request is re-sent every 0.1 s, five times at most, until the vehicle
        accepts it (COMMAND_ACK) or its heartbeat reports Hold (state HOLD).  A vehicle never
        armed by us is left alone; a FAULT's unanswered Hold request goes on being re-sent."""
        if self.state == FAULT:
            return self._ask_hold_again(t)
        if self.state in (ARMING, SWITCHING, FLYING):
            self._go(t, STOPPING, "controller stopping: Hold requested")
            self.pending = None
        if self.state != STOPPING or (self.pending and t - self.pending[1] < 0.1):
            return []
        tries = self.pending[2] + 1 if self.pending else 1
        if tries > 5:
            return []
        self.pending = (mav.MAV_CMD_DO_SET_MODE, t, tries)
        return [self._hold()]

    @property
    def hold_unanswered(self) -> bool:
        """A Hold request is out that has had neither an answer nor all its tries."""
        return self.state == STOPPING or (self.fault_hold is not None and self.fault_hold[1] < 5)

    def fault(self, t: float, reason: str) -> list:
        """A FAULT the loop decided (not this vehicle's link): what to send.  A vehicle we may have
        armed or fly is asked to Hold, as on stale telemetry; one still waiting or pre-streaming
        only stops hearing from us."""
        if self.state == FAULT:
            return []
        if self.state in (WAIT, STREAM):
            self._go(t, FAULT, reason)
            return []
        return self._fault_hold(t, reason)

    def _fault_hold(self, t: float, reason: str) -> list:
        self._go(t, FAULT, reason)
        self.pending = None
        self.fault_hold = (t, 1)
        return [self._hold()]

    def _ask_hold_again(self, t: float) -> list:
        if self.fault_hold is None or self.fault_hold[1] >= 5 or t - self.fault_hold[0] < 0.1:
            return []
        self.fault_hold = (t, self.fault_hold[1] + 1)
        return [self._hold()]

    def _hold(self):
        return self.mav.command_long_encode(self.target, 1, mav.MAV_CMD_DO_SET_MODE, 0,
                                            float(mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), 4.0, 3.0, 0, 0, 0, 0)

    # setpoint messages
    def position_setpoint(self, p_ned, yaw=0.0):
        return self.mav.set_position_target_local_ned_encode(0, self.target, 1, mav.MAV_FRAME_LOCAL_NED, 0b100111111000,
                                                             *p_ned, 0, 0, 0, 0, 0, 0, yaw, 0)

    def attitude_setpoint(self, roll, pitch, yaw, thrust):
        q = quat_from_euler(roll, pitch, yaw)
        return self.mav.set_attitude_target_encode(0, self.target, 1, 7, list(q), 0.0, 0.0, 0.0,
                                                   min(max(thrust, 0.0), 1.0))
