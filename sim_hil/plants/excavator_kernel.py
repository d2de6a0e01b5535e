"""The excavator plant's right-hand side and its RK4 stepping, compiled with numba.

The model is the one described in sim_hil/plants/excavator.py (that module builds the
parameters from the configuration and is the plant's public face); this module holds the
arithmetic, over a flat float64 parameter vector `pv` (layout: LAYOUT below) and float64
state arrays, in the subset of Python that numba compiles.  Why: in plain Python one
evaluation costs ~28 us and RK4 at 2 kHz needs 8,000 a simulated second, which held the plant
at ~4x real time (issue 9 asks for 20x).  Compiled, the whole tick's integration is one call.

Without numba (or with NUMBA_DISABLE_JIT=1) the same functions run as Python, slowly, with the
same results (drivers/jit.py).  The pin geometry is drivers/geometry.py's own scalar functions, compiled here.
"""
from __future__ import annotations

import math

import numpy as np

from drivers import geometry as _geo
from drivers.jit import njit

N_STATES = 30
Q0, DQ0, SWING, DSWING, P0, S0, DS0, PILOT0, PUMP_P0, PUMP_Q0 = 0, 3, 6, 7, 8, 14, 17, 20, 26, 28
GRAVITY_M_S2 = 9.81
# extras written by evaluate() for the ground truth: cylinder velocity[3], force[3],
# meter flow (head, rod)[3x2], pump bypass flow[2], soil force (x, y)[2]
N_EXTRAS = 16
X_VEL, X_FORCE, X_FLOW, X_BYPASS, X_SOIL = 0, 3, 6, 12, 14

# (name, length) of each entry of the parameter vector, in order
LAYOUT = (
    ("mass", 3), ("com", 6), ("izz", 3), ("link_len", 3), ("area_head", 3), ("area_rod", 3), ("stroke", 3),
    ("dead_vol", 3), ("beta", 1), ("p_tank", 1), ("k_orifice", 1), ("p_cr2", 1), ("q_max", 1), ("q_min", 1),
    ("tau_reg", 1), ("power_limit", 1), ("v_pump", 1), ("a_negacon", 1), ("positive_flow", 1),
    ("p_main_relief", 1), ("p_port_relief", 1), ("k_relief", 1), ("k_leak", 1), ("overlap", 1),
    ("bypass_closed_ext", 3), ("bypass_closed_ret", 3), ("bypass_exp", 1), ("a_in", 3), ("a_out_head", 3),
    ("a_out_rod", 3), ("a_bypass", 1), ("a_makeup", 1), ("area_exp", 1), ("arm_conf", 1), ("arm_prio_inv2", 1),
    ("boom_conf", 1), ("i_th", 1), ("i_full", 1), ("p_eppr_max", 1), ("tau_eppr", 1), ("p_crack", 1),
    ("p_full", 1), ("wn", 1), ("zeta", 1), ("fc", 3), ("fs", 3), ("fv", 3), ("v_stribeck", 1), ("v_tanh", 1),
    ("k_stop", 1), ("c_stop", 1), ("swing_inertia", 1), ("swing_damping", 1),
    ("ground_contact", 1), ("ground_point_m", 2), ("ground_normal", 2), ("ground_k", 1), ("ground_c", 1),
    ("ground_mu", 1), ("ground_v_eps", 1),
    # geometry (drivers.geometry.FrontGeometry)
    ("boom_length", 1), ("arm_length", 1), ("bucket_length", 1), ("boom_base", 2), ("boom_rod_radius", 1),
    ("boom_rod_angle", 1), ("arm_c_radius", 1), ("arm_c_angle", 1), ("arm_d_radius", 1), ("arm_d_angle", 1),
    ("bucket_base", 2), ("guide_pivot", 2), ("guide_link", 1), ("connect_link", 1), ("bucket_n_radius", 1),
    ("bucket_n_angle", 1), ("upper_branch", 1), ("cyl_min", 3),
)
INDEX = {}
_n = 0
for _name, _len in LAYOUT:
    INDEX[_name] = _n
    _n += _len
N_PARAMS = _n

# compile-time constants for the kernels (numba freezes module globals)
I_MASS, I_COM, I_IZZ, I_LINK = INDEX["mass"], INDEX["com"], INDEX["izz"], INDEX["link_len"]
I_AH, I_AR, I_STROKE, I_DEAD = INDEX["area_head"], INDEX["area_rod"], INDEX["stroke"], INDEX["dead_vol"]
I_BETA, I_PT, I_KOR, I_PCR2 = INDEX["beta"], INDEX["p_tank"], INDEX["k_orifice"], INDEX["p_cr2"]
I_QMAX, I_QMIN, I_TAUREG, I_PLIM = INDEX["q_max"], INDEX["q_min"], INDEX["tau_reg"], INDEX["power_limit"]
I_VPUMP, I_NEGACON, I_POSFLOW = INDEX["v_pump"], INDEX["a_negacon"], INDEX["positive_flow"]
I_MAINREL, I_PORTREL, I_KREL, I_KLEAK = INDEX["p_main_relief"], INDEX["p_port_relief"], INDEX["k_relief"], INDEX["k_leak"]
I_OVERLAP, I_BPEXT, I_BPRET, I_BPEXP = INDEX["overlap"], INDEX["bypass_closed_ext"], INDEX["bypass_closed_ret"], INDEX["bypass_exp"]
I_AIN, I_AOH, I_AOR = INDEX["a_in"], INDEX["a_out_head"], INDEX["a_out_rod"]
I_ABP, I_AMU, I_AEXP = INDEX["a_bypass"], INDEX["a_makeup"], INDEX["area_exp"]
I_ARMCONF, I_ARMPRIO, I_BOOMCONF = INDEX["arm_conf"], INDEX["arm_prio_inv2"], INDEX["boom_conf"]
I_ITH, I_IFULL, I_PEPPR, I_TAUEPPR = INDEX["i_th"], INDEX["i_full"], INDEX["p_eppr_max"], INDEX["tau_eppr"]
I_PCRACK, I_PFULL, I_WN, I_ZETA = INDEX["p_crack"], INDEX["p_full"], INDEX["wn"], INDEX["zeta"]
I_FC, I_FS, I_FV, I_VSTR, I_VTANH = INDEX["fc"], INDEX["fs"], INDEX["fv"], INDEX["v_stribeck"], INDEX["v_tanh"]
I_KSTOP, I_CSTOP, I_SWI, I_SWD = INDEX["k_stop"], INDEX["c_stop"], INDEX["swing_inertia"], INDEX["swing_damping"]
I_GC, I_GP, I_GN, I_GK, I_GCD, I_GMU, I_GVE = (INDEX["ground_contact"], INDEX["ground_point_m"], INDEX["ground_normal"],
                                              INDEX["ground_k"], INDEX["ground_c"], INDEX["ground_mu"], INDEX["ground_v_eps"])
I_L1, I_L2, I_L3 = INDEX["boom_length"], INDEX["arm_length"], INDEX["bucket_length"]
I_BBASE, I_BRR, I_BRA = INDEX["boom_base"], INDEX["boom_rod_radius"], INDEX["boom_rod_angle"]
I_ACR, I_ACA, I_ADR, I_ADA = INDEX["arm_c_radius"], INDEX["arm_c_angle"], INDEX["arm_d_radius"], INDEX["arm_d_angle"]
I_KBASE, I_KPIV, I_KGL, I_KCL = INDEX["bucket_base"], INDEX["guide_pivot"], INDEX["guide_link"], INDEX["connect_link"]
I_KNR, I_KNA, I_KUP, I_CMIN = INDEX["bucket_n_radius"], INDEX["bucket_n_angle"], INDEX["upper_branch"], INDEX["cyl_min"]


def pack(fields: dict) -> np.ndarray:
    """The parameter vector from {name: float or sequence} (every LAYOUT name, no other)."""
    missing = {n for n, _ in LAYOUT} ^ set(fields)
    if missing:
        raise KeyError(f"plant parameter vector: missing or unknown entries {sorted(missing)}")
    pv = np.empty(N_PARAMS)
    for name, length in LAYOUT:
        v = fields[name]
        vals = [float(v)] if length == 1 else [float(a) for a in v]
        if len(vals) != length:
            raise ValueError(f"plant parameter {name}: {len(vals)} values, {length} expected")
        pv[INDEX[name]:INDEX[name] + length] = vals
    return pv


_boom_cyl = njit(cache=True)(_geo.boom_cylinder)
_arm_cyl = njit(cache=True)(_geo.arm_cylinder)
_bucket_cyl = njit(cache=True)(_geo.bucket_cylinder)


@njit(cache=True)
def cylinders(q1, q2, q3, pv):
    """Cylinder lengths and d length / d angle, as FrontGeometry.cylinders."""
    lb, jb = _boom_cyl(pv[I_BBASE], pv[I_BBASE + 1], pv[I_BRR], pv[I_BRA], q1)
    la, ja = _arm_cyl(pv[I_ACR], pv[I_ACA], pv[I_ADR], pv[I_ADA], q2)
    lk, jk = _bucket_cyl(pv[I_L2], pv[I_KNR], pv[I_KNA], pv[I_KPIV], pv[I_KPIV + 1], pv[I_KGL], pv[I_KCL],
                         pv[I_KBASE], pv[I_KBASE + 1], pv[I_KUP] > 0.5, q3)
    return lb, la, lk, jb, ja, jk


@njit(cache=True)
def rigid_body(q1, q2, q3, dq1, dq2, dq3, pv):
    """Mass matrix M (6 unique entries) and bias h = Coriolis/centripetal + gravity, joint space."""
    l1, l2 = pv[I_LINK], pv[I_LINK + 1]
    a1, a2, a3 = q1, q1 + q2, q1 + q2 + q3
    w1, w2, w3 = dq1, dq1 + dq2, dq1 + dq2 + dq3
    c1, s1, c2, s2, c3, s3 = math.cos(a1), math.sin(a1), math.cos(a2), math.sin(a2), math.cos(a3), math.sin(a3)
    P1x, P1y = l1 * c1, l1 * s1
    P2x, P2y = l2 * c2, l2 * s2
    cx1, cy1, cx2, cy2, cx3, cy3 = pv[I_COM], pv[I_COM + 1], pv[I_COM + 2], pv[I_COM + 3], pv[I_COM + 4], pv[I_COM + 5]
    r1x, r1y = cx1 * c1 - cy1 * s1, cx1 * s1 + cy1 * c1
    r2x, r2y = cx2 * c2 - cy2 * s2, cx2 * s2 + cy2 * c2
    r3x, r3y = cx3 * c3 - cy3 * s3, cx3 * s3 + cy3 * c3
    m1, m2, m3 = pv[I_MASS], pv[I_MASS + 1], pv[I_MASS + 2]
    i1, i2, i3 = pv[I_IZZ], pv[I_IZZ + 1], pv[I_IZZ + 2]
    # d_{k,i}: world vector from joint k to the centre of mass of link i
    d11x, d11y = r1x, r1y
    d12x, d12y = P1x + r2x, P1y + r2y
    d22x, d22y = r2x, r2y
    d13x, d13y = P1x + P2x + r3x, P1y + P2y + r3y
    d23x, d23y = P2x + r3x, P2y + r3y
    d33x, d33y = r3x, r3y
    M11 = m1 * (d11x * d11x + d11y * d11y) + i1 + m2 * (d12x * d12x + d12y * d12y) + i2 \
        + m3 * (d13x * d13x + d13y * d13y) + i3
    M12 = m2 * (d12x * d22x + d12y * d22y) + i2 + m3 * (d13x * d23x + d13y * d23y) + i3
    M13 = m3 * (d13x * d33x + d13y * d33y) + i3
    M22 = m2 * (d22x * d22x + d22y * d22y) + i2 + m3 * (d23x * d23x + d23y * d23y) + i3
    M23 = m3 * (d23x * d33x + d23y * d33y) + i3
    M33 = m3 * (d33x * d33x + d33y * d33y) + i3
    # centripetal accelerations of each centre of mass
    b1x, b1y = -w1 * w1 * r1x, -w1 * w1 * r1y
    b2x, b2y = -w1 * w1 * P1x - w2 * w2 * r2x, -w1 * w1 * P1y - w2 * w2 * r2y
    b3x = -w1 * w1 * P1x - w2 * w2 * P2x - w3 * w3 * r3x
    b3y = -w1 * w1 * P1y - w2 * w2 * P2y - w3 * w3 * r3y
    g = GRAVITY_M_S2
    # column k of Jv_i is rot90(d_{k,i}) = (-dy, dx); bias h_k = sum_i m_i Jv_ik . (b_i + g y^)
    h1 = m1 * (-d11y * b1x + d11x * (b1y + g)) + m2 * (-d12y * b2x + d12x * (b2y + g)) \
        + m3 * (-d13y * b3x + d13x * (b3y + g))
    h2 = m2 * (-d22y * b2x + d22x * (b2y + g)) + m3 * (-d23y * b3x + d23x * (b3y + g))
    h3 = m3 * (-d33y * b3x + d33x * (b3y + g))
    return M11, M12, M13, M22, M23, M33, h1, h2, h3


@njit(cache=True)
def tip(q1, q2, q3, pv):
    a12 = q1 + q2
    phi = a12 + q3
    x = pv[I_L1] * math.cos(q1) + pv[I_L2] * math.cos(a12)
    y = pv[I_L1] * math.sin(q1) + pv[I_L2] * math.sin(a12)
    return x + pv[I_L3] * math.cos(phi), y + pv[I_L3] * math.sin(phi)


@njit(cache=True)
def contact_torques(q1, q2, q3, dq1, dq2, dq3, pv):
    """Soil force on the teeth (world, N) and its joint torques (N m): a spring-damper on the
    penetration depth that never pulls, and tanh-regularised Coulomb friction along the surface."""
    tx, ty = tip(q1, q2, q3, pv)
    nx, ny = pv[I_GN], pv[I_GN + 1]
    depth = (pv[I_GP] - tx) * nx + (pv[I_GP + 1] - ty) * ny
    if depth <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    # tip velocity: each joint rotates everything distal to it (planar, z x r)
    ax, ay = pv[I_L1] * math.cos(q1), pv[I_L1] * math.sin(q1)       # arm pin
    bx = ax + pv[I_L2] * math.cos(q1 + q2)                          # bucket pin
    by = ay + pv[I_L2] * math.sin(q1 + q2)
    r0x, r0y, r1x, r1y, r2x, r2y = tx, ty, tx - ax, ty - ay, tx - bx, ty - by   # tip from each joint
    vx = -(dq1 * r0y + dq2 * r1y + dq3 * r2y)
    vy = dq1 * r0x + dq2 * r1x + dq3 * r2x
    vn = vx * nx + vy * ny
    fn = pv[I_GK] * depth - pv[I_GCD] * vn
    if fn <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    tgx, tgy = ny, -nx                     # along the surface
    vt = vx * tgx + vy * tgy
    ft = -pv[I_GMU] * fn * math.tanh(vt / pv[I_GVE])
    fx, fy = fn * nx + ft * tgx, fn * ny + ft * tgy
    return fx, fy, -r0y * fx + r0x * fy, -r1y * fx + r1x * fy, -r2y * fx + r2x * fy


@njit(cache=True)
def _clamp01(v):
    return 0.0 if v < 0.0 else (1.0 if v > 1.0 else v)


@njit(cache=True)
def _orifice(k, pcr2, area, dp):
    """Turbulent orifice, regularised so its slope at dp = 0 is finite."""
    return k * area * dp / (dp * dp + pcr2) ** 0.25


@njit(cache=True)
def evaluate(x, u, pv, dx, ex):
    """dx/dt into dx for state x under coil currents u (A); extras into ex (N_EXTRAS) if its
    length is N_EXTRAS (pass an empty array to skip them)."""
    want = ex.shape[0] == N_EXTRAS
    k = pv[I_KOR]
    pcr2 = pv[I_PCR2]
    pt = pv[I_PT]
    beta = pv[I_BETA]
    q1, q2, q3, dq1, dq2, dq3 = x[0], x[1], x[2], x[3], x[4], x[5]
    lb, la, lk, jb, ja, jk = cylinders(q1, q2, q3, pv)
    pump_p1, pump_p2 = x[PUMP_P0], x[PUMP_P0 + 1]
    for i in range(N_STATES):
        dx[i] = 0.0

    # EPPR: current -> pilot pressure, first order
    i_th = pv[I_ITH]
    span_i = pv[I_IFULL] - i_th
    for c in range(6):
        target = pv[I_PEPPR] * _clamp01((u[c] - i_th) / span_i)
        dx[PILOT0 + c] = (target - x[PILOT0 + c]) / pv[I_TAUEPPR]

    p_crack = pv[I_PCRACK]
    span_p = pv[I_PFULL] - p_crack
    wn = pv[I_WN]
    wn2, two_zw = wn * wn, 2.0 * pv[I_ZETA] * wn
    ov = pv[I_OVERLAP]
    inv_open = 1.0 / (1.0 - ov)
    supply0 = supply1 = 0.0           # meter-in flow drawn from each pump line
    bpinv0 = bpinv1 = 0.0             # sum of 1/A^2 of the series centre-bypass orifices
    demand0 = demand1 = 0.0           # summed spool openings on each pump (positive flow control)
    f0 = f1 = f2 = 0.0
    a_exp = pv[I_AEXP]
    for j in range(3):
        if j == 0:
            lj, jj = lb, jb
        elif j == 1:
            lj, jj = la, ja
        else:
            lj, jj = lk, jk
        y = lj - pv[I_CMIN + j]
        v = jj * x[DQ0 + j]
        # spool: pilot difference -> commanded position, second order
        s_cmd = _clamp01((x[PILOT0 + 2 * j] - p_crack) / span_p) - _clamp01((x[PILOT0 + 2 * j + 1] - p_crack) / span_p)
        s, ds = x[S0 + j], x[DS0 + j]
        dx[S0 + j] = ds
        dx[DS0 + j] = wn2 * (s_cmd - s) - two_zw * ds
        s_abs = -s if s < 0.0 else s
        s_abs = 1.0 if s_abs > 1.0 else s_abs
        travel = _clamp01((s_abs - ov) * inv_open)     # spool travel past the overlap, 0..1
        opening = travel ** a_exp
        closed = pv[I_BPEXT + j] if s > 0.0 else pv[I_BPRET + j]
        bp = pv[I_ABP] * max(1.0 - s_abs / closed, 1e-3) ** pv[I_BPEXP]
        pa, pb = x[P0 + 2 * j], x[P0 + 2 * j + 1]
        # feeding pump(s): boom, bucket on pump 1 (index 0), arm on pump 2; confluence sections
        # (boom-2 on pump 2 for boom up, arm-2 on pump 1) add the other pump's flow.  Boom
        # priority: the arm-2 section is fed through a fixed orifice in pump 1's parallel line,
        # so a lightly loaded arm cannot take all of pump 1 away from a boom that lifts
        if j == 0:
            n_feeds = 2 if (s > 0.0 and pv[I_BOOMCONF] > 0.0) else 1
        elif j == 1:
            n_feeds = 2 if pv[I_ARMCONF] > 0.0 else 1
        else:
            n_feeds = 1
        qa = qb = 0.0
        for f in range(n_feeds):
            if f == 0:
                pump = 1 if j == 1 else 0
                scale = 1.0
            else:
                pump = 1 if j == 0 else 0
                scale = pv[I_BOOMCONF] if j == 0 else pv[I_ARMCONF]
            prio = j == 1 and f == 1
            pp = pump_p2 if pump == 1 else pump_p1
            if pump == 1:
                bpinv1 += 1.0 / (bp * bp)
            else:
                bpinv0 += 1.0 / (bp * bp)
            a_in = pv[I_AIN + j] * opening * scale
            if prio and pv[I_ARMPRIO] > 0.0 and a_in > 0.0:
                a_in = 1.0 / math.sqrt(1.0 / (a_in * a_in) + pv[I_ARMPRIO])   # in series
            if s > 0.0:
                q_in = _orifice(k, pcr2, a_in, pp - pa) if pp > pa else 0.0   # load check
                qa += q_in
            else:
                q_in = _orifice(k, pcr2, a_in, pp - pb) if pp > pb else 0.0
                qb += q_in
            if pump == 1:
                supply1 += q_in
                demand1 += opening * scale
            else:
                supply0 += q_in
                demand0 += opening * scale
        if s > 0.0:
            qb -= _orifice(k, pcr2, pv[I_AOR + j] * opening, pb - pt)     # extending: rod side to tank
        else:
            qa -= _orifice(k, pcr2, pv[I_AOH + j] * opening, pa - pt)     # retracting: head side to tank
        # anti-cavitation make-up, port reliefs, cross-piston leakage
        if pa < pt:
            qa += _orifice(k, pcr2, pv[I_AMU], pt - pa)
        if pb < pt:
            qb += _orifice(k, pcr2, pv[I_AMU], pt - pb)
        p_port = pv[I_PORTREL]
        if pa > p_port:
            qa -= pv[I_KREL] * (pa - p_port)
        if pb > p_port:
            qb -= pv[I_KREL] * (pb - p_port)
        leak = pv[I_KLEAK] * (pa - pb)
        qa -= leak
        qb += leak
        ah, ar = pv[I_AH + j], pv[I_AR + j]
        stroke = pv[I_STROKE + j]
        vol_a = pv[I_DEAD + j] + ah * max(y, 0.0)
        vol_b = pv[I_DEAD + j] + ar * max(stroke - y, 0.0)
        dpa = beta / vol_a * (qa - ah * v)
        dpb = beta / vol_b * (qb + ar * v)
        dx[P0 + 2 * j] = 0.0 if (pa <= 0.0 and dpa < 0.0) else dpa
        dx[P0 + 2 * j + 1] = 0.0 if (pb <= 0.0 and dpb < 0.0) else dpb
        # piston force: pressures - friction (Stribeck + tanh Coulomb + viscous) + end stops
        fc, fs = pv[I_FC + j], pv[I_FS + j]
        fric = (fc + (fs - fc) * math.exp(-(v / pv[I_VSTR]) ** 2)) * math.tanh(v / pv[I_VTANH]) + pv[I_FV + j] * v
        force = pa * ah - pb * ar - fric
        if y < 0.0:
            force += max(0.0, -pv[I_KSTOP] * y - pv[I_CSTOP] * v)
        elif y > stroke:
            force -= max(0.0, pv[I_KSTOP] * (y - stroke) + pv[I_CSTOP] * v)
        if j == 0:
            f0 = force
        elif j == 1:
            f1 = force
        else:
            f2 = force
        if want:
            ex[X_VEL + j] = v
            ex[X_FORCE + j] = force
            ex[X_FLOW + 2 * j] = qa
            ex[X_FLOW + 2 * j + 1] = qb

    # pumps: series centre bypass + negacon orifice, regulator, main relief
    for pump in range(2):
        pp = x[PUMP_P0 + pump]
        bpinv = bpinv1 if pump == 1 else bpinv0
        a_neg = pv[I_NEGACON]
        a_eff = 1.0 / math.sqrt(bpinv + 1.0 / (a_neg * a_neg))
        q_bp = _orifice(k, pcr2, a_eff, pp - pt) if pp > pt else 0.0
        q_rel = pv[I_KREL] * (pp - pv[I_MAINREL]) if pp > pv[I_MAINREL] else 0.0
        q_pump = x[PUMP_Q0 + pump]
        q_max, q_min = pv[I_QMAX], pv[I_QMIN]
        if pv[I_POSFLOW] > 0.5:
            # positive flow control: displacement follows the summed spool demand on this pump
            demand = demand1 if pump == 1 else demand0
            target = q_min + (q_max - q_min) * min(demand, 1.0)
        else:
            # negative flow control: displacement rises as the centre-bypass flow falls
            target = q_max - (q_max - q_min) * _clamp01(q_bp / q_min)
        target = min(target, pv[I_PLIM] / max(pp, 1e5))
        target = max(target, q_min)
        dx[PUMP_Q0 + pump] = (target - q_pump) / pv[I_TAUREG]
        supply = supply1 if pump == 1 else supply0
        dpp = beta / pv[I_VPUMP] * (q_pump - q_bp - supply - q_rel)
        dx[PUMP_P0 + pump] = 0.0 if (pp <= pt and dpp < 0.0) else dpp
        if want:
            ex[X_BYPASS + pump] = q_bp

    # rigid body: M qdd = J^T F - h
    M11, M12, M13, M22, M23, M33, h1, h2, h3 = rigid_body(q1, q2, q3, dq1, dq2, dq3, pv)
    t1, t2, t3 = f0 * jb - h1, f1 * ja - h2, f2 * jk - h3
    if pv[I_GC] > 0.5:
        fx, fy, s1, s2, s3 = contact_torques(q1, q2, q3, dq1, dq2, dq3, pv)
        t1, t2, t3 = t1 + s1, t2 + s2, t3 + s3
        if want:
            ex[X_SOIL], ex[X_SOIL + 1] = fx, fy
    # solve the symmetric 3x3 system (Cramer)
    A11, A12, A13 = M22 * M33 - M23 * M23, M13 * M23 - M12 * M33, M12 * M23 - M13 * M22
    A22, A23, A33 = M11 * M33 - M13 * M13, M12 * M13 - M11 * M23, M11 * M22 - M12 * M12
    det = M11 * A11 + M12 * A12 + M13 * A13
    dx[0], dx[1], dx[2] = dq1, dq2, dq3
    dx[3] = (A11 * t1 + A12 * t2 + A13 * t3) / det
    dx[4] = (A12 * t1 + A22 * t2 + A23 * t3) / det
    dx[5] = (A13 * t1 + A23 * t2 + A33 * t3) / det
    dx[SWING] = x[DSWING]
    dx[DSWING] = -pv[I_SWD] * x[DSWING] / pv[I_SWI]


@njit(cache=True)
def rk4(x, u, pv, h, steps):
    """`steps` classical Runge-Kutta steps of h from x (u held: zero-order hold); returns the
    new state (x is not changed)."""
    n = x.shape[0]
    none = np.empty(0)
    k1, k2, k3, k4, xt = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    xc = x.copy()
    hh, h6 = 0.5 * h, h / 6.0
    for _ in range(steps):
        evaluate(xc, u, pv, k1, none)
        for i in range(n):
            xt[i] = xc[i] + hh * k1[i]
        evaluate(xt, u, pv, k2, none)
        for i in range(n):
            xt[i] = xc[i] + hh * k2[i]
        evaluate(xt, u, pv, k3, none)
        for i in range(n):
            xt[i] = xc[i] + h * k3[i]
        evaluate(xt, u, pv, k4, none)
        for i in range(n):
            xc[i] = xc[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
    return xc
