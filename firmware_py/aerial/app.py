"""The collaborative controller's application, transport-free: one instance drives n vehicles.

Every 20 ms `cycle(t)` returns the MAVLink messages to send per vehicle: position setpoints at
the start of the trajectory while the offboard clients bring the vehicles up, then — once all
are FLYING and `takeoff_s` has passed — the law's forces as attitude + thrust setpoints.
`receive(i, msg, t)` feeds vehicle i's telemetry.  Used by the lockstep rig and the real-time
service alike, so both run the same code between the link and the law.
"""
from __future__ import annotations

import math

from drivers.mavlink_link import SeqLoss, parse_datagram
from drivers.mavlink_signing import is_signature_reject, signing_key
from firmware_py.aerial.laws import NtsmDcc, NtsmGains, PidGains, TdePid, force_to_attitude
from firmware_py.aerial.offboard import FLYING, OF_LOSS_PARAM, OffboardClient

G = 9.81
# the vehicle parameters the attitude lead is read from (from_vehicle), and the values accepted:
# PX4's attitude P gain in 1/s, so the lead 1/P lies in [0.02, 1] s
LEAD_PARAMS = ("MC_ROLL_P", "MC_PITCH_P")
LEAD_PARAM_RANGE = (1.0, 50.0)


def reference(t: float, offset) -> tuple:
    """x = 2 cos(0.4 t) - 2, y = 2 sin(0.4 t), altitude 2 m (NED z = -2), yaw 0; plus the vehicle's offset."""
    w = 0.4
    p = (2 * math.cos(w * t) - 2 + offset[0], 2 * math.sin(w * t) + offset[1], -2.0 + offset[2])
    v = (-2 * w * math.sin(w * t), 2 * w * math.cos(w * t), 0.0)
    a = (-2 * w * w * math.cos(w * t), -2 * w * w * math.sin(w * t), 0.0)
    return p, v, a


def make_law(ctl: dict, name: str, masses: list, dcc: bool):
    hover = [(0.0, 0.0, -m * G) for m in masses]
    L = ctl["period_s"]
    if name == "ntsm":
        return NtsmDcc([NtsmGains.from_config(g) for g in ctl["ntsm"]], L, phi=ctl["dcc_phi"] if dcc else 0.0,
                       hover_force=hover)
    if name == "pid":
        return TdePid([PidGains.from_config(g) for g in ctl["pid"]], L, hover_force=hover, form=ctl["pid_form"])
    raise ValueError(f"law {name!r}: expected ntsm or pid")


# foreign_source: a datagram from an address other than the vehicle's (the service checks it
# before parsing: anything else on this machine could write to the controller's port)
RX_DROP_KINDS = ("bad_data", "signature_refused", "unknown_id", "other_system", "foreign_source")


def _drop_kind(msg, target_sysid: int) -> str:
    typ = msg.get_type()
    if typ == "BAD_DATA":
        return "signature_refused" if is_signature_reject(msg) else "bad_data"
    if typ.startswith("UNKNOWN_"):
        return "unknown_id"
    if msg.get_srcSystem() != target_sysid:
        return "other_system"
    return ""


# What the time-delay estimates make of a missed cycle (the loop's process, or the whole machine,
# stalled).  The force sums the estimates (f(t) = ... + f(t-L) - mbar p''(t-L)), so each noisy
# second difference must be used exactly once, or its noise stays in the force:
#   none        as before 2026-12-16: Eq. 15's spacing is always L, so a gap's worth of motion is
#               divided by L^2 (0.5 s stall: ~300 m/s^2, the vehicles tilted 42-77 deg)
#   restart     2026-12-16: the estimates restart and the last one is used twice more: one missed
#               cycle moved the TDE-PID 5-9 cm off for seconds, a 71 ms machine stall 36-62 cm
#   cycle_times 2026-12-17: the samples' times are the cycles' (the states are extrapolated to
#               them), so the second difference and the attitude lead take the real spacing; a
#               cycle with no usable sample (under half a period after the last, or samples over
#               a period old: the vehicles' side stalled too) holds the disturbance estimate
#               (laws._Tde): 0.7 cm after one missed cycle, 1.5 cm after a 71 ms machine stall
AFTER_GAP = ("cycle_times", "restart", "none")


class AerialApp:
    def __init__(self, cfg: dict, law_name: str = "ntsm", dcc: bool = True, takeoff_s: float = 8.0,
                 signing_timestamp: int = 0, after_gap: str = "cycle_times", loss_timeout_from_vehicle: bool = True):
        ctl = cfg["controller"]
        self.ctl = ctl
        self.n = len(cfg["vehicles"])
        self.signing_key = signing_key(cfg["link"])
        lead = ctl["attitude_lead_s"]
        wanted = {name: LEAD_PARAM_RANGE for name in LEAD_PARAMS} if lead == "from_vehicle" else {}
        if loss_timeout_from_vehicle:
            # the vehicle's offboard-loss timeout, so a stall of ours past it faults at once; PX4
            # allows 0-60 s, and one under two of our periods could not be held by this stream at all.
            # False only to replay a recording made before 2026-12-17, which never asked for it.
            wanted[OF_LOSS_PARAM] = (2 * ctl["period_s"], 60.0)
        self.clients = [OffboardClient(i + 1, stale_s=ctl["telemetry_stale_s"], signing_key=self.signing_key,
                                       signing_timestamp=signing_timestamp, params_wanted=wanted) for i in range(self.n)]
        self.lead_setting = lead
        self.att_prev: list = [None] * self.n      # the last (roll, pitch) before the lead, per vehicle
        self.offsets = [tuple(v["start_ned_m"][:2]) + (0.0,) for v in cfg["vehicles"]]
        self.masses = ctl["nominal_mass_kg"]
        self.law = make_law(ctl, law_name, self.masses, dcc)
        self.takeoff_s = takeoff_s
        self.extrapolate = ctl["extrapolate_telemetry"]
        self.t_exp0 = None
        # cycles the loop missed (a stall of this process): the delayed samples are then not L
        # apart.  after_gap (AFTER_GAP) says what the estimates make of that; the recording names
        # it, so that replay runs each recording as it ran
        if after_gap not in AFTER_GAP:
            raise ValueError(f"after_gap {after_gap!r}: expected one of {', '.join(AFTER_GAP)}")
        self.after_gap = after_gap
        if after_gap == "cycle_times":
            # a cycle that comes less than half a period after the last (the next release after a
            # late wake) or whose samples are over a period old (the vehicles' side stalled too)
            # holds the disturbance estimate (laws._Tde)
            self.law.hold_disturbance_when_no_sample(0.5 * ctl["period_s"])
        self.t_cycle = None
        self.loop_gaps = {"count": 0, "max_s": 0.0}
        self.max_overruns_in_row = ctl["max_overruns_in_row"]
        self.overruns_in_row = 0
        self.rows: list = []
        # what each vehicle's link delivered that was no message for us: counted, never passed on
        self.rx_dropped = [dict.fromkeys(RX_DROP_KINDS, 0) for _ in range(self.n)]
        # frames missing from each vehicle's numbering: lost on the link or in our receive queue
        self.rx_seq = [SeqLoss() for _ in range(self.n)]

    def lead_s(self, i: int) -> tuple:
        """Vehicle i's attitude lead (roll, pitch), s: the configured one, or 1/MC_ROLL_P and
        1/MC_PITCH_P as the vehicle reported them (its attitude loop's time constant)."""
        if self.lead_setting != "from_vehicle":
            return self.lead_setting, self.lead_setting
        prm = self.clients[i].params
        return tuple(1.0 / prm[name] for name in LEAD_PARAMS)

    def leads(self) -> list:
        """Every vehicle's (roll, pitch) lead in s, None for one whose gains have not arrived."""
        return [self.lead_s(i) if self.lead_setting != "from_vehicle" or
                all(p in c.params for p in LEAD_PARAMS) else None for i, c in enumerate(self.clients)]

    def decode(self, i: int, data: bytes) -> list:
        """Vehicle i's datagram parsed by the same MAVLink link that signs what goes to it: an
        authentic frame carrying a later signing timestamp than ours moves ours up to it (the
        MAVLink signing rules), so a controller whose wall clock restarted behind the vehicle's
        record of its stream is back in step after the first frame it hears.  Garbage and CRC
        errors, frames refused by signing, ids our dialect does not know and messages from
        another system id are counted per kind (`rx_dropped`) and not returned."""
        out, dropped, target = [], self.rx_dropped[i], self.clients[i].target
        msgs, left_over = parse_datagram(self.clients[i].mav, data)
        if left_over:                 # a partial frame at the datagram's end
            dropped["bad_data"] += 1
        for m in msgs:
            kind = _drop_kind(m, target)
            if kind:
                dropped[kind] += 1
            else:
                self.rx_seq[i].see(m)
                out.append(m)
        return out

    @property
    def rx_seq_lost(self) -> list:
        return [s.lost for s in self.rx_seq]

    def receive(self, i: int, msg, t: float) -> None:
        self.clients[i].receive(msg, t)

    @property
    def faulted(self) -> bool:
        return any(c.state == "FAULT" for c in self.clients)

    def cycle(self, t: float, overrun: bool = False) -> list:
        """overrun: the loop's previous cycle missed its deadline (drivers/timing.TimingStats);
        max_overruns_in_row of them in a row FAULT every vehicle (reliability row 11)."""
        clients, n = self.clients, self.n
        self.overruns_in_row = self.overruns_in_row + 1 if overrun else 0
        if self.overruns_in_row >= self.max_overruns_in_row:
            # the law is not run again; a client already in FAULT goes on asking for Hold until answered
            self.t_cycle = t
            why = f"{self.max_overruns_in_row} loop overruns in a row"
            return [c.step(t, None) if c.state == "FAULT" else c.fault(t, why) for c in clients]
        period = self.ctl["period_s"]
        # the time since the last cycle: the spacing of this cycle's samples from the last's
        dt = period if self.t_cycle is None or self.after_gap != "cycle_times" else t - self.t_cycle
        if self.t_cycle is not None and t - self.t_cycle > 1.5 * period:
            if self.after_gap == "restart":
                self.law.restart_estimates()
                self.att_prev = [None] * n
            self.loop_gaps["count"] += 1
            self.loop_gaps["max_s"] = max(self.loop_gaps["max_s"], t - self.t_cycle)
            # the trajectory's clock runs on: the vehicles kept moving through the stall on their
            # last setpoint, so freezing it (tried) left them further from the reference (0.9 s
            # stall: 1.44 m against 0.79 m)
        self.t_cycle = t
        ready = all(c.state == FLYING and c.pos for c in clients)
        if ready and self.t_exp0 is None:
            # the trajectory's clock is vehicle 1's: it starts when that vehicle's own time reads
            # takeoff_s (or at once, for vehicles up longer), so a lockstep run and a run over the
            # network with the same simulator seed meet the same gusts at the same point of it
            t_start = self.takeoff_s + clients[0].clock_offset
            if t >= t_start:
                self.t_exp0 = t_start if t - t_start < self.ctl["period_s"] else t
        if self.t_exp0 is None:
            sps = [c.position_setpoint(reference(0.0, self.offsets[i])[0]) for i, c in enumerate(clients)]
        else:
            te = t - self.t_exp0
            refs = [reference(te, self.offsets[i]) for i in range(n)]
            if self.extrapolate:
                # every vehicle's state brought to this cycle's time, so each sample's time is the
                # cycle's: Eq. 15's second difference is taken over the cycles' real spacing (L,
                # unless the loop missed cycles; "none" and "restart" assume L throughout)
                est = [c.state_at(t) for c in clients]
                p_law, v_law = [x[0] for x in est], [x[1] for x in est]
                stamps = ([t if x[2] <= period else math.nan for x in est] if self.after_gap == "cycle_times"
                          else None)
                ages = [x[2] for x in est]
            else:
                p_law, v_law = [c.pos[1] for c in clients], [c.pos[2] for c in clients]
                stamps = [c.pos[3] for c in clients]
                ages = [c.sample_age(t) for c in clients]
            forces = self.law.update(p_law, v_law, [r[0] for r in refs], [r[1] for r in refs], [r[2] for r in refs], stamps)
            applied, sps = [], []
            lim = math.radians(self.ctl["tilt_max_deg"])
            hover = self.ctl["hover_thrust"]
            for i, f in enumerate(forces):
                roll, pitch, fmag = force_to_attitude(f, 0.0)
                roll, pitch = max(-lim, min(lim, roll)), max(-lim, min(lim, pitch))
                thrust = min(max(hover * fmag / (self.masses[i] * G), 0.05), 1.0)
                # what is applied is what the time-delay estimate must see (Eq. 7): the clamped
                # thrust along the clamped attitude's thrust axis (body -z, Eq. 19 at yaw 0)
                f_app = thrust * self.masses[i] * G / hover
                cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
                applied.append((-f_app * cr * sp, f_app * sr, -f_app * cr * cp))
                sps.append(clients[i].attitude_setpoint(*self._lead(i, roll, pitch, lim, dt), 0.0, thrust))
            self.law.applied(applied)       # the force before the lead: what the vehicle will settle to
            # the record is what was measured, against the reference at the time it was measured
            self.rows.append({"t_s": te, "p": [c.pos[1] for c in clients],
                              "p_d": [reference(te - ages[i], self.offsets[i])[0] for i in range(n)], "age_s": ages})
        return [c.step(t, sps[i]) for i, c in enumerate(clients)]

    def _lead(self, i: int, roll: float, pitch: float, lim: float, dt: float) -> tuple:
        """The attitude sent: roll + (lead / dt) (roll - roll a cycle ago), pitch likewise, within
        the tilt limit.  PX4's attitude loop answers a step of its setpoint like a first-order lag of
        time constant 1/MC_ROLL_P; this lead cancels that lag for the slow part of the command, so
        the tilt (and with it the horizontal force) arrives when the law asked for it."""
        prev, self.att_prev[i] = self.att_prev[i], (roll, pitch)
        lead = self.lead_s(i)
        if prev is None or (lead[0] == 0.0 and lead[1] == 0.0):
            return roll, pitch
        # dt: the time since prev (the period, or a gap); a cycle right after a late one (the next
        # release) differentiates over half a period at least, so noise is not blown up
        dt = max(dt, 0.5 * self.ctl["period_s"])
        r = roll + lead[0] / dt * (roll - prev[0])
        p = pitch + lead[1] / dt * (pitch - prev[1])
        return max(-lim, min(lim, r)), max(-lim, min(lim, p))
