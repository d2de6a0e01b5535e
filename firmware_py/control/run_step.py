"""The excavator controller's RUN step, compiled: everything `ExcavatorController._run` computes
between the decoded inputs and the six coil currents, in one numba function over flat arrays.

Why: in the interpreter that step costs 45 us (p50) of a 110 us cycle, and five times that when
the VM's neighbours have evicted the caches during the 10 ms sleep; the issue's budget for the
whole cycle is 100 us at p99.  Compiled it is a few microseconds.

What it is: the same arithmetic, in the same order, as the pure classes it stands for (TDC /
TDCSA-PDSS / TDCSA-ISS of control/tdcsa.py, the PID of control/pid.py, the compensators of
control/compensators.py, the spool of control/load_ff.py, the pin geometry of
drivers/geometry.py), so its outputs are bit-identical to theirs; `controller.compiled_step:
false` runs the classes instead, and tests/integration/test_run_step.py runs both side by side
on whole straight-line, PID and identification runs and compares every output to the last bit.
The spool and the geometry are those modules' own scalar functions, compiled here, not
copies; the valve map's openings depend only on the planned row, so they come in a table built
with the controller.  The state machine, the reference and the fault decisions stay in Python:
the kernel returns a code and the controller acts on it.

Layout: P (parameters, packed from the controller's configured objects by `pack_params`, again
after a reload), S (state: the fixed part, then the u(t-L) and piston-speed histories, `L` rows
of three each), T (the piston reference table, rows k x axis x (l, l_dot, l_ddot)), O (the
feed-forward's valve openings per row, load_ff.LoadFeedForward.opening_table), X (this cycle's
inputs), Y (this cycle's outputs and the values the log shows).  Pure: no I/O, no clock.
"""
from __future__ import annotations

import math

import numpy as np

from drivers import geometry as _geo
from drivers.jit import njit
from firmware_py.control import compensators as _comp
from firmware_py.control import load_ff as _ff
from firmware_py.control import tdcsa as _tdcsa

LAW_KIND = {"tdc": 0, "tdcsa_pdss": 1, "tdcsa_iss": 2, "pid": 3}
FF_MODE = {"off": 0, "velocity": 1, "model": 2}
# return codes
OK, NEUTRAL, NON_FINITE, STUCK, NO_CLOSURE = 0, 1, 2, 3, 4


def _layout(fields) -> tuple[dict, int]:
    index, n = {}, 0
    for name, length in fields:
        index[name] = n
        n += length
    return index, n


P_FIELDS = (
    ("law", 1), ("mbar", 3), ("kv", 3), ("kp", 3), ("kw", 3), ("phi", 3), ("pid_kp", 3), ("pid_ki", 3), ("pid_kd", 3),
    ("period", 1), ("tde_cycles", 1), ("accel_alpha", 1), ("deadzone", 3), ("dz_band", 1),
    ("lag_mag", 3), ("lag_release", 3), ("lag_decay", 3), ("lag_margin", 1), ("first_dir", 3),
    ("dpf_ratio", 3), ("dpf_gain", 3), ("dpf_a", 1),
    ("ff_mode", 1), ("ff_inv_n", 1), ("ff_gain", 3), ("ff_share2", 1),
    ("crack_ma", 1), ("full_ma", 1), ("max_ma", 1), ("stuck_cycles", 1),
    ("boom_base", 2), ("boom_rod_radius", 1), ("boom_rod_angle", 1), ("arm_c_radius", 1), ("arm_c_angle", 1),
    ("arm_d_radius", 1), ("arm_d_angle", 1), ("arm_length", 1), ("boom_length", 1), ("bucket_length", 1),
    ("bucket_n_radius", 1), ("bucket_n_angle", 1), ("guide_pivot", 2), ("guide_link", 1), ("connect_link", 1),
    ("bucket_base", 2), ("upper_branch", 1), ("cyl_min", 3),
)
S_FIELDS = (
    ("started", 1), ("u_head", 1), ("ld_head", 1), ("s", 3), ("integral", 3), ("s0", 3), ("saturated", 3),
    ("accel", 3), ("lag_dir", 3), ("lag_level", 3), ("lag_released", 3), ("dpf_last", 3), ("dpf_hp", 3),
    ("has_u_last", 1), ("u_last", 3), ("angle_last", 3), ("frozen", 3), ("du_sum", 3), ("du_cycles", 1),
)
X_FIELDS = (("q", 3), ("rate", 3), ("pressure", 8), ("kk", 1), ("kf", 1), ("neutral", 1))
Y_FIELDS = (("stuck_axis", 1), ("u", 3), ("u_t", 3), ("comp1", 3), ("comp2", 3), ("ff", 3), ("dpf", 3), ("l", 3),
            ("ld", 3), ("e", 3), ("currents", 6), ("tip", 2), ("s", 3), ("accel", 3))
PI, N_P = _layout(P_FIELDS)
SI, N_S_FIXED = _layout(S_FIELDS)
XI, N_X = _layout(X_FIELDS)
YI, N_Y = _layout(Y_FIELDS)

# compile-time constants (numba freezes module globals)
P_LAW, P_MBAR, P_KV, P_KP, P_KW, P_PHI = PI["law"], PI["mbar"], PI["kv"], PI["kp"], PI["kw"], PI["phi"]
P_PKP, P_PKI, P_PKD, P_T, P_NL, P_ALPHA = PI["pid_kp"], PI["pid_ki"], PI["pid_kd"], PI["period"], PI["tde_cycles"], PI["accel_alpha"]
P_DZ, P_DZB, P_LMAG, P_LREL, P_LDEC, P_LMARG, P_FDIR = (PI["deadzone"], PI["dz_band"], PI["lag_mag"], PI["lag_release"],
                                                      PI["lag_decay"], PI["lag_margin"], PI["first_dir"])
P_DRAT, P_DGAIN, P_DA = PI["dpf_ratio"], PI["dpf_gain"], PI["dpf_a"]
P_FFM, P_FINV, P_FG, P_FSH = PI["ff_mode"], PI["ff_inv_n"], PI["ff_gain"], PI["ff_share2"]
P_CRACK, P_FULL, P_MAXMA, P_STUCK = PI["crack_ma"], PI["full_ma"], PI["max_ma"], PI["stuck_cycles"]
P_BBASE, P_BRR, P_BRA, P_ACR, P_ACA, P_ADR, P_ADA = (PI["boom_base"], PI["boom_rod_radius"], PI["boom_rod_angle"],
                                                    PI["arm_c_radius"], PI["arm_c_angle"], PI["arm_d_radius"], PI["arm_d_angle"])
P_L2, P_L1, P_L3, P_KNR, P_KNA, P_KPIV, P_KGL, P_KCL, P_KBASE, P_KUP, P_CMIN = (
    PI["arm_length"], PI["boom_length"], PI["bucket_length"], PI["bucket_n_radius"], PI["bucket_n_angle"],
    PI["guide_pivot"], PI["guide_link"], PI["connect_link"], PI["bucket_base"], PI["upper_branch"], PI["cyl_min"])
S_STARTED, S_UHEAD, S_LDHEAD, S_S, S_INT, S_S0, S_SAT = (SI["started"], SI["u_head"], SI["ld_head"], SI["s"],
                                                         SI["integral"], SI["s0"], SI["saturated"])
S_ACC, S_LDIR, S_LLEV, S_LREL, S_DLAST, S_DHP = (SI["accel"], SI["lag_dir"], SI["lag_level"], SI["lag_released"],
                                                 SI["dpf_last"], SI["dpf_hp"])
S_HASU, S_ULAST, S_ALAST, S_FROZ, S_DU, S_DUN = (SI["has_u_last"], SI["u_last"], SI["angle_last"], SI["frozen"],
                                                 SI["du_sum"], SI["du_cycles"])
X_Q, X_RATE, X_P, X_KK, X_KF, X_NEUTRAL = XI["q"], XI["rate"], XI["pressure"], XI["kk"], XI["kf"], XI["neutral"]
Y_STUCK, Y_U, Y_UT, Y_C1, Y_C2, Y_FF, Y_DPF = YI["stuck_axis"], YI["u"], YI["u_t"], YI["comp1"], YI["comp2"], YI["ff"], YI["dpf"]
Y_L, Y_LD, Y_E, Y_CUR, Y_TIP, Y_S, Y_ACC = YI["l"], YI["ld"], YI["e"], YI["currents"], YI["tip"], YI["s"], YI["accel"]
PUMP_OF = (6, 7, 6)          # pressure index of the pump feeding each axis (ExcavatorController._PUMP_OF)

_boom_cyl = njit(cache=True)(_geo.boom_cylinder)
_arm_cyl = njit(cache=True)(_geo.arm_cylinder)
_bucket_cyl = njit(cache=True)(_geo.bucket_cylinder)
_deadzone = njit(cache=True)(_comp.deadzone_comp)
_sat = njit(cache=True)(_tdcsa.sat)
_spool = njit(cache=True)(_ff.spool_past_overlap)


def state_size(tde_cycles: int) -> int:
    return N_S_FIXED + 6 * tde_cycles


def pack_params(app) -> np.ndarray:
    """P from an ExcavatorController's configured objects (its law, compensators, feed-forward,
    geometry and limits): call again after every reconfigure."""
    P = np.zeros(N_P)

    def put(name, values):
        vals = [float(v) for v in values] if isinstance(values, (list, tuple)) else [float(values)]
        P[PI[name]:PI[name] + len(vals)] = vals

    law, g = app.law, app.law.gains
    put("law", LAW_KIND[law.name])
    if law.name == "pid":
        put("pid_kp", [a.kp for a in g])
        put("pid_ki", [a.ki for a in g])
        put("pid_kd", [a.kd for a in g])
    else:
        for name in ("mbar", "kv", "kp", "kw", "phi"):
            put(name, [getattr(a, name) for a in g])
    put("period", app.period_s)
    put("tde_cycles", app.tde_cycles)
    put("accel_alpha", app.accel_alpha)
    put("deadzone", app.deadzone)
    put("dz_band", app.dz_band)
    put("lag_mag", [c.magnitude for c in app.lag])
    put("lag_release", [c.release_speed for c in app.lag])
    put("lag_decay", [c.decay_per_cycle for c in app.lag])
    put("lag_margin", math.nan if app.lag_release_margin_pa is None else app.lag_release_margin_pa)
    put("first_dir", app.first_direction)
    put("dpf_ratio", app.dpf.ratio)
    put("dpf_gain", app.dpf.gain_per_mpa)
    put("dpf_a", app.dpf.a)
    ff = app.load_ff
    put("ff_mode", FF_MODE[ff.mode])
    put("ff_gain", ff.gain)
    put("ff_inv_n", ff.inv_n)
    put("ff_share2", ff.share_pump2)
    put("crack_ma", app.crack_ma)
    put("full_ma", app.full_ma)
    put("max_ma", app.max_ma)
    put("stuck_cycles", app.stuck_cycles)
    geo = app.geo
    for name in ("boom_base", "guide_pivot", "bucket_base"):
        put(name, getattr(geo, name + "_xy_m"))
    for name in ("boom_rod_radius", "arm_c_radius", "arm_d_radius", "arm_length", "boom_length", "bucket_length",
                 "bucket_n_radius", "guide_link", "connect_link"):
        put(name, getattr(geo, name + "_m"))
    for name in ("boom_rod_angle", "arm_c_angle", "arm_d_angle", "bucket_n_angle"):
        put(name, getattr(geo, name + "_rad"))
    put("upper_branch", 1.0 if geo.upper_branch else 0.0)
    put("cyl_min", geo.cyl_min_length_m)
    return P


def load() -> None:
    """Load the compiled step (from numba's cache, or compile it) with a call on placeholder
    arrays that returns at once (a bucket linkage that cannot close).  The first call costs
    0.1-0.2 s here and seconds in the emulated guest; a process calls this before it opens its
    bus, so frames do not pile up unread in the socket meanwhile."""
    P = np.zeros(N_P)
    P[P_NL], P[P_T] = 1.0, 0.01
    P[P_BBASE] = P[P_ACR] = P[P_KPIV] = 1.0          # no zero-length cylinder on the way
    run_step(P, np.zeros(state_size(1)), np.zeros((1, 3, 3)), np.zeros((1, 3)), np.zeros(N_X), np.empty(N_Y))


def reset_law(S: np.ndarray, tde_cycles: int) -> None:
    """The law's reset(): u(t-L) history, sliding variables, integral, surface offset, start flag."""
    S[S_STARTED] = 0.0
    S[S_UHEAD] = 0.0
    for name in ("s", "integral", "s0", "saturated"):
        S[SI[name]:SI[name] + 3] = 0.0
    S[N_S_FIXED:N_S_FIXED + 3 * tde_cycles] = 0.0


def begin_run(P: np.ndarray, S: np.ndarray, ld: list, pressure_pa: list) -> None:
    """ExcavatorController._begin_run's state part: law reset, lag compensators armed in the
    first direction, the piston-speed history filled with the measured speeds, the pressure
    damping's reference taken, the acceleration estimate zeroed."""
    n = int(P[P_NL])
    reset_law(S, n)
    for j in range(3):
        d = P[P_FDIR + j]
        S[S_LDIR + j] = 1.0 if d > 0 else (-1.0 if d < 0 else 0.0)
        S[S_LLEV + j] = P[P_LMAG + j]
        S[S_LREL + j] = 0.0
        S[S_DLAST + j] = (pressure_pa[2 * j] - P[P_DRAT + j] * pressure_pa[2 * j + 1]) * 1e-6
        S[S_DHP + j] = 0.0
        S[S_ACC + j] = 0.0
    base = N_S_FIXED + 3 * n
    for r in range(n):
        S[base + 3 * r:base + 3 * r + 3] = ld
    S[S_LDHEAD] = 0.0


@njit(cache=True)
def run_step(P, S, T, O, X, Y):
    """One RUN cycle; returns a code (OK, NEUTRAL, NON_FINITE, STUCK with Y[stuck_axis], or
    NO_CLOSURE when the bucket linkage cannot close at the measured angle)."""
    q0, q1, q2 = X[X_Q], X[X_Q + 1], X[X_Q + 2]
    lb, jb = _boom_cyl(P[P_BBASE], P[P_BBASE + 1], P[P_BRR], P[P_BRA], q0)
    la, ja = _arm_cyl(P[P_ACR], P[P_ACA], P[P_ADR], P[P_ADA], q1)
    lk, jk = _bucket_cyl(P[P_L2], P[P_KNR], P[P_KNA], P[P_KPIV], P[P_KPIV + 1], P[P_KGL], P[P_KCL],
                         P[P_KBASE], P[P_KBASE + 1], P[P_KUP] > 0.5, q2)
    if lk != lk:
        return NO_CLOSURE
    Y[Y_L] = lb - P[P_CMIN]
    Y[Y_L + 1] = la - P[P_CMIN + 1]
    Y[Y_L + 2] = lk - P[P_CMIN + 2]
    Y[Y_LD] = jb * X[X_RATE]
    Y[Y_LD + 1] = ja * X[X_RATE + 1]
    Y[Y_LD + 2] = jk * X[X_RATE + 2]
    # l_dd(t - L): backward difference of the piston speed over L, first-order low-pass
    n = int(P[P_NL])
    T_s = P[P_T]
    span = n * T_s
    a = P[P_ALPHA]
    ld_base = N_S_FIXED + 3 * n
    head = int(S[S_LDHEAD])
    for j in range(3):
        S[S_ACC + j] += a * ((Y[Y_LD + j] - S[ld_base + 3 * head + j]) / span - S[S_ACC + j])
        S[ld_base + 3 * head + j] = Y[Y_LD + j]     # the oldest entry becomes the newest
    S[S_LDHEAD] = (head + 1) % n
    kk = int(X[X_KK])
    if X[X_NEUTRAL] > 0.5:
        # a reference hold with the valves in neutral: the law restarts from the measured state
        S[S_STARTED] = 0.0
        S[S_UHEAD] = 0.0
        for j in range(3):
            S[S_S + j] = 0.0
            S[S_INT + j] = 0.0
            S[S_S0 + j] = 0.0
            S[S_SAT + j] = 0.0
        for i in range(3 * n):
            S[N_S_FIXED + i] = 0.0
        return NEUTRAL
    for j in range(3):
        Y[Y_E + j] = T[kk, j, 0] - Y[Y_L + j]
    # ---- the law (tdcsa.py / pid.py) ----
    law = int(P[P_LAW])
    uh = int(S[S_UHEAD])
    u_base = N_S_FIXED + 3 * uh           # u(t - L): the oldest applied command
    if law == 3:
        for i in range(3):
            e, e_dot = Y[Y_E + i], T[kk, i, 1] - Y[Y_LD + i]
            if S[S_SAT + i] < 0.5:
                S[S_INT + i] += e * T_s
            S[S_S + i] = S[S_INT + i]
            Y[Y_UT + i] = P[P_PKP + i] * e + P[P_PKI + i] * S[S_INT + i] + P[P_PKD + i] * e_dot
    else:
        if S[S_STARTED] < 0.5:
            if law == 2:
                for i in range(3):
                    S[S_S0 + i] = (T[kk, i, 1] - Y[Y_LD + i]) + P[P_KV + i] * Y[Y_E + i]
            S[S_STARTED] = 1.0
        for i in range(3):
            e, e_dot = Y[Y_E + i], T[kk, i, 1] - Y[Y_LD + i]
            mbar, kv, kp = P[P_MBAR + i], P[P_KV + i], P[P_KP + i]
            if law == 0:
                s = 0.0
                sw = 0.0
            else:
                if law == 1:
                    s = e_dot + kv * e
                else:
                    s = e_dot + kv * e + kp * S[S_INT + i] - S[S_S0 + i]
                sw = P[P_KW + i] * _sat(s / P[P_PHI + i])
            S[S_S + i] = s
            Y[Y_UT + i] = mbar * (T[kk, i, 2] + kv * e_dot + kp * e) + S[u_base + i] - mbar * S[S_ACC + i] + sw
        if law == 2:
            for i in range(3):
                if S[S_SAT + i] < 0.5:
                    S[S_INT + i] += Y[Y_E + i] * T_s
    # ---- compensators (compensators.py) ----
    margin = P[P_LMARG]
    for j in range(3):
        Y[Y_C1 + j] = _deadzone(T[kk, j, 1], P[P_DZ + j], P[P_DZB])
        ready = False
        if margin == margin:
            load = X[X_P + 2 * j] if P[P_FDIR + j] > 0 else X[X_P + 2 * j + 1]
            ready = X[X_P + PUMP_OF[j]] > load + margin
        if S[S_LREL + j] < 0.5 and (ready or abs(Y[Y_LD + j]) > P[P_LREL + j]):
            S[S_LREL + j] = 1.0
        if S[S_LREL + j] > 0.5:
            S[S_LLEV + j] *= P[P_LDEC + j]
        Y[Y_C2 + j] = S[S_LDIR + j] * S[S_LLEV + j]
    # ---- the flow / load feed-forward (load_ff.LoadFeedForward.spools; O holds the openings) ----
    kf = int(X[X_KF])
    for j in range(3):
        Y[Y_FF + j] = 0.0
    if int(P[P_FFM]) != 0:
        for j in range(3):
            v = T[kf, j, 1]
            if v != 0.0:
                Y[Y_FF + j] = _spool(P[P_FG + j], P[P_DZ + j], O[kf, j], P[P_FINV], v)
        v1 = T[kf, 1, 1]
        if P[P_FSH] > 0.0 and Y[Y_FF] > 0.0 and v1 != 0.0:
            nexp = 1.0 / P[P_FINV]
            boom_opening = (Y[Y_FF] / (1.0 - P[P_DZ])) ** nexp
            o = max(0.0, O[kf, 1] - P[P_FSH] * boom_opening)
            Y[Y_FF + 1] = _spool(P[P_FG + 1], P[P_DZ + 1], o, P[P_FINV], v1)
    # ---- pressure damping (compensators.PressureDamping.update) ----
    da = P[P_DA]
    for j in range(3):
        x = (X[X_P + 2 * j] - P[P_DRAT + j] * X[X_P + 2 * j + 1]) * 1e-6
        S[S_DHP + j] = da * (S[S_DHP + j] + x - S[S_DLAST + j])
        Y[Y_DPF + j] = -P[P_DGAIN + j] * S[S_DHP + j]
        S[S_DLAST + j] = x
    # ---- the command ----
    finite = True
    for j in range(3):
        v = Y[Y_UT + j] + Y[Y_C1 + j] + Y[Y_C2 + j] + Y[Y_FF + j] + Y[Y_DPF + j]
        v = -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)
        Y[Y_U + j] = v
        if not math.isfinite(v):
            finite = False
    if not finite:
        return NON_FINITE
    # what the time-delay estimate sees is the law's own share of what reached the valve
    for j in range(3):
        S[S_SAT + j] = 1.0 if abs(Y[Y_U + j]) >= 1.0 else 0.0
    if law != 3:
        for j in range(3):
            S[u_base + j] = Y[Y_U + j] - Y[Y_C1 + j] - Y[Y_C2 + j] - Y[Y_FF + j] - Y[Y_DPF + j]
        S[S_UHEAD] = (uh + 1) % n
    has_u = S[S_HASU] > 0.5
    if has_u:
        for j in range(3):
            S[S_DU + j] += abs(Y[Y_U + j] - S[S_ULAST + j])
        S[S_DUN] += 1.0
    # plausibility: a resolver that reads bit-identical angles while its valve is open past the
    # overlap and the reference moves is stuck (angle_last is NaN before the first RUN cycle)
    for j in range(3):
        moving = has_u and abs(S[S_ULAST + j]) > P[P_DZ + j] + 0.05 and abs(T[kk, j, 1]) > 0.005
        same = X[X_Q + j] == S[S_ALAST + j]
        S[S_FROZ + j] = S[S_FROZ + j] + 1.0 if (moving and same) else 0.0
        S[S_ALAST + j] = X[X_Q + j]
        if S[S_FROZ + j] >= P[P_STUCK]:
            Y[Y_STUCK] = j
            return STUCK
    S[S_HASU] = 1.0
    span_ma = P[P_FULL] - P[P_CRACK]
    for j in range(3):
        S[S_ULAST + j] = Y[Y_U + j]
        uj = Y[Y_U + j]
        Y[Y_CUR + 2 * j] = 0.0
        Y[Y_CUR + 2 * j + 1] = 0.0
        if uj > 1e-6:
            Y[Y_CUR + 2 * j] = min(P[P_CRACK] + uj * span_ma, P[P_MAXMA])
        elif uj < -1e-6:
            Y[Y_CUR + 2 * j + 1] = min(P[P_CRACK] - uj * span_ma, P[P_MAXMA])
    for j in range(3):                      # the law's and the estimate's values, for the log
        Y[Y_S + j] = S[S_S + j]
        Y[Y_ACC + j] = S[S_ACC + j]
    # the tooth tip (FrontGeometry.tip)
    a12 = q0 + q1
    phi = a12 + q2
    Y[Y_TIP] = P[P_L1] * math.cos(q0) + P[P_L2] * math.cos(a12) + P[P_L3] * math.cos(phi)
    Y[Y_TIP + 1] = P[P_L1] * math.sin(q0) + P[P_L2] * math.sin(a12) + P[P_L3] * math.sin(phi)
    return OK
