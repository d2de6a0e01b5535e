"""The excavator controller application: state machine + straight-line TDCSA-ISS.

Pure with respect to time and I/O: `step(inputs)` is called once per control period with
the inputs as the hardware interface decoded them; its notion of time is the cycle count
(t = k T).  Outputs are a function of the configuration and the input sequence alone,
which is what makes log replay bit-exact.
"""
from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from drivers.geometry import FrontGeometry
from firmware_py.control.compensators import LagCompensator, PressureDamping, deadzone_comp
from firmware_py.control import run_step as rs
from firmware_py.control.load_ff import LoadFeedForward
from firmware_py.control.pid import PidGains
from firmware_py.control.tdcsa import AxisGains, make_law
from firmware_py.trajectory.straight_line import StraightLine, joint_table
from firmware_py.trajectory.tasks import task_reference

BOOT, WAIT_SENSORS, READY, RUN, DONE, STOPPING, FAULT = 0, 1, 2, 3, 4, 5, 15
STATE_NAMES = {BOOT: "BOOT", WAIT_SENSORS: "WAIT_SENSORS", READY: "READY", RUN: "RUN", DONE: "DONE",
               STOPPING: "STOPPING", FAULT: "FAULT"}

# fault bits (CTRL_HB.fault_bits)
F_SENSOR_TIMEOUT, F_MASQUERADE, F_NON_FINITE, F_START_POSE, F_OVERRUN, F_STUCK = 1, 2, 4, 8, 16, 32
F_RESTART = 64     # started after an unclean stop of the previous instance (drivers/run_marker.py)
F_VALVE_DRIVER = 128   # the valve driver did not arm, timed out, disarmed, or its status went silent
# Inputs.valve_fb status bits (VALVE_FB_1/2)
FB_CMD_TIMEOUT, FB_NOT_ARMED, FB_E2E_ERROR = 1, 2, 4
VALVE_FB_NAMES = ("VALVE_FB_1", "VALVE_FB_2")

AXES = ("boom", "arm", "bucket")
_ZERO3 = (0.0, 0.0, 0.0)
# coil order on the bus: boom up/down, arm in/out, bucket curl/dump.  + u extends the cylinder,
# which is boom up, arm in and bucket curl on this machine, so axis j drives coils 2j (+) and 2j+1 (-)
REQUIRED = ("ANG_BOOM", "ANG_ARM", "ANG_BUCKET", "ANG_SWING", "PRESS_1", "PRESS_2", "PRESS_3")


@dataclass(slots=True)
class Inputs:
    angle_rad: list          # boom, arm, bucket, swing
    rate_rad_s: list
    pressure_pa: list        # boom head/rod, arm head/rod, bucket head/rod, pump 1, pump 2, pilot
    missed_cycles: dict      # message name -> control cycles since its last accepted frame (None: never)
    masquerade: int = 0      # frames carrying our own ids from another sender, this cycle
    overrun: bool = False    # the loop missed this cycle's deadline
    sample_index: dict | None = None   # message name -> the sensor's sample number of the frame in use
                                       # (from its alive counters; None: never received)
    valve_fb: list | None = None       # per coil group [cycles since its last VALVE_FB frame (0: this
                                       # cycle, None: never), status bits FB_*]; None: no driver feedback


@dataclass(slots=True)
class Outputs:
    currents_ma: list
    energise: bool
    state: int
    fault_bits: int
    diag: dict = field(default_factory=dict)


class ExcavatorController:
    def __init__(self, cfg: dict, reference=None):
        """reference: the task (default: trajectory.task, the straight line unless set); anything with
        start_x_m/start_y_m, duration_s, tip(t), tracking_error_m(t, x, y) and piston_table()."""
        c = cfg["controller"]
        self.period_s = c["period_s"]
        self.geo = FrontGeometry.from_config(cfg["machine"])
        if reference is None:
            reference = task_reference(cfg)
        self.line = reference if reference is not None else StraightLine(self.geo, cfg["trajectory"])
        self.hold_after_s = cfg["trajectory"]["hold_after_s"]
        # the hold after the task repeats the table's last entry (at rest, two periods past the
        # end, where the derivatives are exactly zero), so a long hold costs no memory
        self.table = self.line.piston_table(self.period_s, extra_s=min(self.hold_after_s, 2 * self.period_s))
        # TDE delay L: whole control periods, at least one (tde_delay_s = 0: one period)
        self.tde_cycles = max(1, int(round(c["tde_delay_s"] / self.period_s)))
        self.law = make_law(c["law"], self._law_gains(c), self.period_s, self.tde_cycles)
        # load feed-forward: the piston forces of the planned motion, once, from the model
        ff = c["load_ff"]
        model = None
        if ff["mode"] == "model":
            from firmware_py.ident.dynamics import FrontModel
            model = FrontModel(cfg["machine"], ff["gravity_groups"])
        self.load_ff = LoadFeedForward(ff, cfg["machine"], model)
        # preview: the pump's swash plate follows its command with a lag, so the flow feed-forward
        # reads the planned speed that far ahead (the plan is known; a measured error is not)
        self.ff_lead_cycles = int(round(ff["lead_s"] / self.period_s))
        self.ff_force = None
        if model is not None:
            self.ff_force = []
            for q, qd, qdd in joint_table(self.line.joints, self.line.duration_s, self.period_s,
                                          extra_s=min(self.hold_after_s, 2 * self.period_s)):
                jac = self.geo.piston_displacements(*q)[1]
                self.ff_force.append(self.load_ff.forces(q, qd, qdd, jac))
        # the feed-forward's valve openings for every planned row (they depend only on the row)
        speeds = [[r[j][1] for j in range(3)] for r in self.table]
        self.ff_open = self.load_ff.opening_table(speeds, self.ff_force if self.ff_force is not None
                                                  else np.zeros((len(self.table), 3)))
        self._ff_open_rows = self.ff_open.tolist()
        cyl = cfg["machine"]["cylinders"]
        self.dpf = PressureDamping(tuple(1.0 - (cyl[a]["rod_m"] / cyl[a]["bore_m"]) ** 2 for a in AXES), self.period_s)
        self.lag = tuple(LagCompensator(c[a]["lag_comp"], c["lag_comp_release_m_s"], c["lag_comp_decay_s"],
                                        self.period_s) for a in AXES)
        ramp_k = min(len(self.table) - 1, max(1, int(round(cfg["trajectory"]["ramp_s"] / self.period_s))))
        self.first_direction = tuple(self.table[ramp_k][j][0] - self.table[0][j][0] for j in range(3))
        self.ready_hold_cycles = int(round(c["ready_hold_s"] / self.period_s))
        self._gains_and_limits(c)
        self.state = BOOT
        self.fault_bits = 0
        self.reason = "boot"
        self.k = 0                # cycles since boot
        self.k_state = 0          # cycles in the current state
        self.k_run = 0
        self.overruns_in_row = 0
        self.driver_armed = [False, False]   # the newest status of each coil group said armed
        self.ld_hist = deque([[0.0, 0.0, 0.0]], maxlen=1)
        self.accel = [0.0, 0.0, 0.0]
        self.u_last = None            # spool command of the previous RUN cycle
        self.angle_last = [None, None, None]
        self.frozen_cycles = [0, 0, 0]   # cycles a resolver read exactly the same while its valve was open
        self.du_sum = [0.0, 0.0, 0.0]
        self.du_cycles = 0
        self.transitions: list = []   # (cycle, state, reason)
        # the compiled RUN step (control/run_step.py): its parameters, state and tables as arrays
        self.compiled = c["compiled_step"]
        if self.compiled:
            self._S = np.zeros(rs.state_size(self.tde_cycles))
            self._S[rs.S_ALAST:rs.S_ALAST + 3] = math.nan      # angle_last: none yet
            self._T = np.array(self.table, dtype=float)
            self._O = np.ascontiguousarray(self.ff_open, dtype=float)
            if self._O.shape != (len(self.table), 3):
                raise ValueError(f"feed-forward opening table {self._O.shape} does not match the reference ({len(self.table)} rows)")
            self._X = np.zeros(rs.N_X)
            self._P = rs.pack_params(self)
            # load the compiled code now, not in the first RUN cycle (0.1-0.2 s: a string of overruns)
            rs.load()

    # live-reloadable part of the configuration (gains and limits; SIGHUP, between two cycles)
    LIVE_KEYS = ("boom", "arm", "bucket", "pid", "deadzone_band", "stuck_sensor_s", "lag_comp_release_m_s", "lag_comp_decay_s",
                 "lag_comp_release", "lag_comp_pressure_margin_pa", "accel_filter_hz", "max_current_ma",
                 "spool_map", "start_tolerance_m", "sensor_timeout_cycles", "max_overruns_in_row", "ready_hold_s",
                 "exit_on_done", "valve_fb_timeout_s", "valve_arm_timeout_s")

    @staticmethod
    def _law_gains(c: dict) -> tuple:
        if c["law"] == "pid":
            return tuple(PidGains.from_config(c["pid"][a]) for a in AXES)
        return tuple(AxisGains.from_config(c[a]) for a in AXES)

    def _gains_and_limits(self, c: dict) -> None:
        self.law.gains = self._law_gains(c)
        self.deadzone = tuple(c[a]["deadzone"] for a in AXES)
        self.dz_band = c["deadzone_band"]
        for lag, a in zip(self.lag, AXES):
            lag.magnitude = c[a]["lag_comp"]
            lag.release_speed = c["lag_comp_release_m_s"]
            lag.decay_per_cycle = math.exp(-self.period_s / c["lag_comp_decay_s"])
        self.dpf.configure(tuple(c[a]["pressure_damping"] for a in AXES), c["pressure_damping_hz"])
        self.lag_release_margin_pa = c["lag_comp_pressure_margin_pa"] if c["lag_comp_release"] == "pressure" else None
        fc = c["accel_filter_hz"]
        self.accel_alpha = self.period_s / (self.period_s + 1.0 / (2.0 * math.pi * fc))
        sm = c["spool_map"]
        self.crack_ma, self.full_ma = sm["crack_current_ma"], sm["full_stroke_current_ma"]
        self.max_ma = c["max_current_ma"]
        self.timeout_cycles = c["sensor_timeout_cycles"]
        self.start_tol_m = c["start_tolerance_m"]
        self.max_overruns_in_row = c["max_overruns_in_row"]
        self.stuck_cycles = max(1, int(round(c["stuck_sensor_s"] / self.period_s)))
        self.fb_timeout_cycles = max(1, int(round(c["valve_fb_timeout_s"] / self.period_s)))
        self.arm_timeout_cycles = max(1, int(round(c["valve_arm_timeout_s"] / self.period_s)))

    def reconfigure(self, c: dict) -> None:
        """New gains and limits (an already validated `controller` section), effective this cycle;
        the law's state (u(t-L), the integral) carries over."""
        self._gains_and_limits(c)
        if self.compiled:
            self._P = rs.pack_params(self)

    # ---- helpers ------------------------------------------------------------------------
    def _enter(self, state: int, reason: str) -> None:
        self.state, self.reason, self.k_state = state, reason, 0
        self.transitions.append((self.k, state, reason))

    def fault(self, bits: int, reason: str) -> None:
        """Latch FAULT: outputs safe until a restart; never cleared by the loop itself."""
        self.fault_bits |= bits
        if self.state != FAULT:
            self._enter(FAULT, reason)

    def stop(self, reason: str) -> None:
        if self.state not in (FAULT, STOPPING):
            self._enter(STOPPING, reason)

    def spool_to_currents(self, u: list) -> list:
        """Spool command per axis in [-1, 1] -> six EPPR currents (mA); 0 mA on the idle coil."""
        out = [0.0] * 6
        span = self.full_ma - self.crack_ma
        for j in range(3):
            uj = u[j]
            if uj > 1e-6:
                out[2 * j] = min(self.crack_ma + uj * span, self.max_ma)
            elif uj < -1e-6:
                out[2 * j + 1] = min(self.crack_ma - uj * span, self.max_ma)
        return out

    def neutral(self, t_run: float) -> bool:
        f = getattr(self.line, "neutral", None)
        return bool(f and f(t_run))

    def chatter(self) -> list:
        """Mean |change of the spool command| per cycle over RUN, per axis: how hard the valves work."""
        if self.compiled:
            S = self._S
            return [float(S[rs.S_DU + j]) / max(int(S[rs.S_DUN]), 1) for j in range(3)]
        return [d / max(self.du_cycles, 1) for d in self.du_sum]

    def _sensors_live(self, inp: Inputs) -> str:
        """'' if every required message is fresh, else the name of the first stale one."""
        for name, m in inp.missed_cycles.items():   # the message set's sensor frames
            if m is None or m > self.timeout_cycles:
                return name
        return ""

    def _safe(self, energise: bool) -> Outputs:
        return Outputs([0.0] * 6, energise, self.state, self.fault_bits)

    def rehearse(self) -> None:
        """The compiled RUN step on copies of its state and last inputs: warms the kernel and its
        tables before the cycle, changes nothing (realtime.prewarm_us)."""
        if self.compiled and self.state == RUN:
            rs.run_step(self._P, self._S.copy(), self._T, self._O, self._X.copy(), np.empty(rs.N_Y))

    # ---- one control period -------------------------------------------------------------
    def step(self, inp: Inputs) -> Outputs:
        self.k += 1
        self.k_state += 1
        if inp.masquerade:
            self.fault(F_MASQUERADE, "a frame with our own id came from another sender")
        if inp.overrun:
            self.overruns_in_row += 1
            if self.overruns_in_row >= self.max_overruns_in_row:
                self.fault(F_OVERRUN, f"{self.overruns_in_row} loop overruns in a row")
        else:
            self.overruns_in_row = 0
        st = self.state
        if st in (FAULT, STOPPING, DONE):
            return self._safe(False)
        stale = self._sensors_live(inp)
        if st == BOOT:
            self._enter(WAIT_SENSORS, "waiting for sensor frames")
            return self._safe(False)
        if st == WAIT_SENSORS:
            if not stale:
                self._enter(READY, "all sensors live")
            return self._safe(False)
        if stale:
            missed = inp.missed_cycles.get(stale)
            self.fault(F_SENSOR_TIMEOUT, f"{stale} missing for {missed} cycles (limit {self.timeout_cycles})")
            return self._safe(False)
        fb = inp.valve_fb
        if st == READY:
            if fb is not None:
                for g in (0, 1):
                    if fb[g][0] == 0:
                        self.driver_armed[g] = not fb[g][1] & (FB_CMD_TIMEOUT | FB_NOT_ARMED)
            if self.k_state >= self.ready_hold_cycles:
                if fb is not None and not all(self.driver_armed):
                    # READY's neutral, energised commands arm the driver; its status says so within
                    # one status period.  Until then nothing would move, so the run does not start
                    if self.k_state >= self.ready_hold_cycles + self.arm_timeout_cycles:
                        g = self.driver_armed.index(False)
                        self.fault(F_VALVE_DRIVER, f"valve driver group {g + 1} not armed "
                                   f"{self.arm_timeout_cycles * self.period_s:.2f} s after the ready hold "
                                   f"({self._fb_text(fb[g])})")
                        return self._safe(False)
                    return self._safe(True)
                tx, ty = self.geo.tip(*inp.angle_rad[:3])
                off = math.hypot(tx - self.line.start_x_m, ty - self.line.start_y_m)
                if off > self.start_tol_m:
                    self.fault(F_START_POSE, f"tip {off:.3f} m from the line start (tolerance {self.start_tol_m} m)")
                    return self._safe(False)
                self._begin_run(inp)
            else:
                return self._safe(True)   # neutral + energise arms the valve driver
        if fb is not None:
            why = self._driver_lost(fb)
            if why:
                self.fault(F_VALVE_DRIVER, why)
                return self._safe(False)
        return self._run(inp)

    @staticmethod
    def _fb_text(g_fb: list) -> str:
        age, bits = g_fb
        if age is None:
            return "no status frame received"
        set_bits = [n for b, n in ((FB_CMD_TIMEOUT, "cmd_timeout"), (FB_NOT_ARMED, "not_armed"),
                                   (FB_E2E_ERROR, "e2e_error")) if bits & b]
        return "status: " + (", ".join(set_bits) if set_bits else "armed")

    def _driver_lost(self, fb: list) -> str:
        """'' while both coil groups' status is fresh and armed in RUN, else why not.  A driver that
        timed out has zeroed its coils and disarmed itself; it re-arms only on a neutral command,
        which RUN never sends, so the run cannot go on.  The reaction is FAULT, latched, not a
        re-arm: a machine must not start moving again by itself after its driver dropped out."""
        for g in (0, 1):
            age, bits = fb[g]
            name = VALVE_FB_NAMES[g]
            if age is None or age > self.fb_timeout_cycles:
                return f"{name} (valve driver group {g + 1}) missing for {age} cycles (limit {self.fb_timeout_cycles})"
            if age == 0 and bits & FB_CMD_TIMEOUT:
                return (f"valve driver group {g + 1} reports a command timeout ({name}.cmd_timeout): "
                        f"it zeroed its coils and disarmed")
            if age == 0 and bits & FB_NOT_ARMED:
                return f"valve driver group {g + 1} reports not armed ({name}.not_armed) in RUN"
        return ""

    # pump feeding each axis (index into the pressure list) and its chamber pressures
    _PUMP_OF = (6, 7, 6)

    def _supply_ready(self, j: int, p: list) -> bool:
        """Pump pressure above the chamber that must be filled for the first motion, plus margin."""
        if self.lag_release_margin_pa is None:
            return False
        d = self.first_direction[j]
        load = p[2 * j] if d > 0 else p[2 * j + 1]
        return p[self._PUMP_OF[j]] > load + self.lag_release_margin_pa

    def _begin_run(self, inp: Inputs) -> None:
        self._enter(RUN, "straight line started")
        self.k_run = 0
        self.law.reset()
        for j in range(3):
            self.lag[j].start(self.first_direction[j])
        l, jac = self.geo.piston_displacements(*inp.angle_rad[:3])
        ld = [jac[j] * inp.rate_rad_s[j] for j in range(3)]
        self.ld_hist = deque([ld] * self.tde_cycles, maxlen=self.tde_cycles)   # piston speeds, oldest first
        self.dpf.reset(inp.pressure_pa)
        self.accel = [0.0, 0.0, 0.0]
        if self.compiled:
            rs.begin_run(self._P, self._S, ld, inp.pressure_pa)

    def _run(self, inp: Inputs) -> Outputs:
        if self.compiled:
            return self._run_compiled(inp)
        T = self.period_s
        q = inp.angle_rad
        l, jac = self.geo.piston_displacements(q[0], q[1], q[2])
        ld = [jac[j] * inp.rate_rad_s[j] for j in range(3)]
        a = self.accel_alpha
        # l_dd(t - L): backward difference of the piston speed over L, first-order low-pass (see docs/controller.md)
        ld_old, span = self.ld_hist[0], self.tde_cycles * T
        for j in range(3):
            self.accel[j] += a * ((ld[j] - ld_old[j]) / span - self.accel[j])
        self.ld_hist.append(ld)
        kk = min(self.k_run, len(self.table) - 1)
        ref = self.table[kk]
        t_run = self.k_run * T
        if self.neutral(t_run):
            # a reference hold with the valves in neutral (identification poses): coils at 0 mA
            # but the driver stays armed; the law restarts from the measured state afterwards
            self.law.reset()
            self.k_run += 1
            return Outputs([0.0] * 6, True, self.state, self.fault_bits, {"t_run_s": t_run, "neutral": True})
        e = [ref[j][0] - l[j] for j in range(3)]
        e_dot = [ref[j][1] - ld[j] for j in range(3)]
        u_t = self.law.update(e, e_dot, [ref[j][2] for j in range(3)], self.accel)
        comp1 = [deadzone_comp(ref[j][1], self.deadzone[j], self.dz_band) for j in range(3)]
        comp2 = [self.lag[j].update(ld[j], self._supply_ready(j, inp.pressure_pa)) for j in range(3)]
        kf = min(kk + self.ff_lead_cycles, len(self.table) - 1)
        force = self.ff_force[kf] if self.ff_force is not None else (0.0, 0.0, 0.0)
        ff = _ZERO3 if self.load_ff.mode == "off" else \
            self.load_ff.spools([r[1] for r in self.table[kf]], self._ff_open_rows[kf], self.deadzone)
        dpf = self.dpf.update(inp.pressure_pa)
        u = []
        for j in range(3):
            v = u_t[j] + comp1[j] + comp2[j] + ff[j] + dpf[j]
            u.append(-1.0 if v < -1.0 else (1.0 if v > 1.0 else v))
        if not all(math.isfinite(v) for v in u):
            self.fault(F_NON_FINITE, "non-finite control output")
            return self._safe(False)
        # what the time-delay estimate sees is the law's own share of what reached the valve
        self.law.applied([u[j] - comp1[j] - comp2[j] - ff[j] - dpf[j] for j in range(3)], total=u)
        if self.u_last is not None:
            for j in range(3):
                self.du_sum[j] += abs(u[j] - self.u_last[j])
            self.du_cycles += 1
        # plausibility: a resolver that reads bit-identical angles while its valve is open past the
        # overlap and the reference moves is stuck (noise and quantisation move a live one)
        for j in range(3):
            moving = self.u_last is not None and abs(self.u_last[j]) > self.deadzone[j] + 0.05 and abs(ref[j][1]) > 0.005
            same = self.angle_last[j] is not None and q[j] == self.angle_last[j]
            self.frozen_cycles[j] = self.frozen_cycles[j] + 1 if (moving and same) else 0
            self.angle_last[j] = q[j]
            if self.frozen_cycles[j] >= self.stuck_cycles:
                self.fault(F_STUCK, f"{REQUIRED[j]} frozen for {self.frozen_cycles[j]} cycles while its valve was open")
                return self._safe(False)
        self.u_last = u
        currents = self.spool_to_currents(u)
        tx, ty = self.geo.tip(q[0], q[1], q[2])
        rx, ry = self.line.tip(t_run)
        diag = {"t_run_s": t_run, "l_ref_m": [r[0] for r in ref], "l_dot_ref_m_s": [r[1] for r in ref],
                "l_ddot_ref_m_s2": [r[2] for r in ref], "l_m": l, "l_dot_m_s": ld, "l_ddot_est_m_s2": list(self.accel),
                "e_m": e, "s": list(self.law.s), "u_tdcsa": u_t, "u_comp1": comp1, "u_comp2": comp2, "u_ff": ff, "u_dpf": list(dpf),
                "ff_force_n": list(force), "u": u,
                "tip_ref_m": [rx, ry], "tip_meas_m": [tx, ty],
                "tip_normal_error_m": self.line.tracking_error_m(t_run, tx, ty)}
        self.k_run += 1
        if t_run >= self.line.duration_s + self.hold_after_s:
            self._enter(DONE, "straight line finished")
            return self._safe(False)
        return Outputs(currents, True, self.state, self.fault_bits, diag)

    def _run_compiled(self, inp: Inputs) -> Outputs:
        """_run's twin on the compiled step: the same outputs to the last bit, the log's values
        made only when something reads them (after the cycle)."""
        T = self.period_s
        last = len(self.table) - 1
        kk = min(self.k_run, last)
        t_run = self.k_run * T
        kf = min(kk + self.ff_lead_cycles, last)
        neutral = self.neutral(t_run)
        X = self._X
        X[:] = inp.angle_rad[:3] + inp.rate_rad_s[:3] + inp.pressure_pa[:8] + [kk, kf, neutral]
        Y = np.empty(rs.N_Y)
        code = rs.run_step(self._P, self._S, self._T, self._O, X, Y)
        if code == rs.NEUTRAL:
            self.k_run += 1
            return Outputs([0.0] * 6, True, self.state, self.fault_bits, {"t_run_s": t_run, "neutral": True})
        if code == rs.NON_FINITE:
            self.fault(F_NON_FINITE, "non-finite control output")
            return self._safe(False)
        if code == rs.STUCK:
            j = int(Y[rs.Y_STUCK])
            self.fault(F_STUCK, f"{REQUIRED[j]} frozen for {int(self._S[rs.S_FROZ + j])} cycles while its valve was open")
            return self._safe(False)
        if code == rs.NO_CLOSURE:
            raise ValueError(f"bucket linkage cannot close at q3 = {math.degrees(inp.angle_rad[2]):.1f} deg")
        currents = Y[rs.Y_CUR:rs.Y_CUR + 6].tolist()
        diag = _RunDiag(Y, t_run, self.table[kk], self.ff_force[kf] if self.ff_force is not None else _ZERO3, self.line)
        self.k_run += 1
        if t_run >= self.line.duration_s + self.hold_after_s:
            self._enter(DONE, "straight line finished")
            return self._safe(False)
        return Outputs(currents, True, self.state, self.fault_bits, diag)


class _RunDiag(Mapping):
    """The RUN cycle's values for the log (/ctrl/control), as _run's dict has them, built from the
    compiled step's output array on first access, which the live loop makes after the cycle."""
    __slots__ = ("_y", "_t_run", "_ref", "_force", "_line", "_d")

    def __init__(self, y, t_run, ref, force, line):
        self._y, self._t_run, self._ref, self._force, self._line, self._d = y, t_run, ref, force, line, None

    def _dict(self) -> dict:
        if self._d is None:
            y, ref, t_run = self._y.tolist(), self._ref, self._t_run

            def part(i, n=3):
                return y[i:i + n]
            tx, ty = part(rs.Y_TIP, 2)
            rx, ry = self._line.tip(t_run)
            self._d = {"t_run_s": t_run, "l_ref_m": [r[0] for r in ref], "l_dot_ref_m_s": [r[1] for r in ref],
                       "l_ddot_ref_m_s2": [r[2] for r in ref], "l_m": part(rs.Y_L), "l_dot_m_s": part(rs.Y_LD),
                       "l_ddot_est_m_s2": part(rs.Y_ACC), "e_m": part(rs.Y_E), "s": part(rs.Y_S),
                       "u_tdcsa": part(rs.Y_UT), "u_comp1": part(rs.Y_C1), "u_comp2": part(rs.Y_C2),
                       "u_ff": part(rs.Y_FF), "u_dpf": part(rs.Y_DPF), "ff_force_n": list(self._force),
                       "u": part(rs.Y_U), "tip_ref_m": [rx, ry], "tip_meas_m": [tx, ty],
                       "tip_normal_error_m": self._line.tracking_error_m(t_run, tx, ty)}
        return self._d

    def __getitem__(self, key):
        return self._dict()[key]

    def __iter__(self):
        return iter(self._dict())

    def __len__(self) -> int:
        return len(self._dict())
