"""21 t excavator working device: rigid 3-link front + valve-controlled asymmetric cylinders.

A pure plant, dx/dt = f(x, u, p): state lives outside, parameters are a frozen object.
Plain Python floats on purpose: for 30 states they are faster than small numpy arrays.

State x (SI units, see the STATE_* names):
  q[3], dq[3]            boom/arm/bucket joint angles and rates (drivers.geometry convention)
  swing, dswing          swing angle and rate (not commanded here: the swing brake holds it)
  p[6]                   chamber pressures: boom head/rod, arm head/rod, bucket head/rod
  s[3], ds[3]            main-spool positions, normalised to [-1, 1] (+ extends the cylinder)
  pilot[6]               EPPR pilot pressures: boom up/down, arm in/out, bucket curl/dump
  pump_p[2], pump_q[2]   pump-line pressures and delivered flows (regulator states)
Input u: the six EPPR coil currents (A), same order as pilot[].

Circuit (after Lee & Chang, Appendix A, Fig. 18): pump 1 feeds boom and bucket, pump 2 the
arm; an arm-2 section on pump 1 adds confluence flow to the arm.  Open centre: each pump's
centre-bypass line runs through its sections in series and ends in a negative-flow-control
orifice; the pump strokes up as bypass flow falls (first-order regulator).  That, the pump
line's compressibility and the spool overlap produce the start-up lag the paper compensates.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from drivers.geometry import FrontGeometry

N_STATES = 30
Q0, DQ0, SWING, DSWING, P0, S0, DS0, PILOT0, PUMP_P0, PUMP_Q0 = 0, 3, 6, 7, 8, 14, 17, 20, 26, 28
GRAVITY_M_S2 = 9.81
JOINTS = ("boom", "arm", "bucket")


@dataclass(frozen=True)
class Params:
    geo: FrontGeometry
    mass: tuple
    com: tuple
    izz: tuple
    link_len: tuple
    area_head: tuple
    area_rod: tuple
    stroke: tuple
    dead_vol: tuple
    beta: float
    p_tank: float
    p_pilot_supply: float
    k_orifice: float          # Cd * sqrt(2/rho)
    p_cr2: float              # laminar band squared
    q_max: float
    q_min: float
    tau_reg: float
    power_limit: float
    v_pump: float
    a_negacon: float
    positive_flow: bool
    p_main_relief: float
    p_port_relief: float
    k_relief: float           # relief flow per pascal above cracking
    k_leak: float
    overlap: float
    bypass_closed_ext: tuple
    bypass_closed_ret: tuple
    bypass_exp: float
    a_in: tuple
    a_out_head: tuple
    a_out_rod: tuple
    a_bypass: float
    a_makeup: float
    area_exp: float
    arm_conf: float
    arm_prio_inv2: float         # 1/A^2 of the arm-2 priority orifice (0: none)
    boom_conf: float
    i_th: float
    i_full: float
    p_eppr_max: float
    tau_eppr: float
    p_crack: float
    p_full: float
    wn: float
    zeta: float
    fc: tuple
    fs: tuple
    fv: tuple
    v_stribeck: float
    v_tanh: float
    k_stop: float
    c_stop: float
    swing_inertia: float
    swing_damping: float
    # ground contact at the bucket teeth (half-space below a line through ground_point_m)
    ground_contact: bool = False
    ground_point_m: tuple = (0.0, 0.0)
    ground_normal: tuple = (0.0, 1.0)      # unit, pointing out of the soil
    ground_k: float = 0.0
    ground_c: float = 0.0
    ground_mu: float = 0.0
    ground_v_eps: float = 1e-3

    @staticmethod
    def from_config(cfg: dict) -> "Params":
        m, h, f = cfg["machine"], cfg["hydraulics"], cfg["friction"]
        cyl = m["cylinders"]
        ah = tuple(cyl[j]["count"] * math.pi / 4 * cyl[j]["bore_m"] ** 2 for j in JOINTS)
        ar = tuple(cyl[j]["count"] * math.pi / 4 * (cyl[j]["bore_m"] ** 2 - cyl[j]["rod_m"] ** 2) for j in JOINTS)
        v, pump, e, sp = h["valve"], h["pump"], h["eppr"], h["spool"]
        return Params(
            geo=FrontGeometry.from_config(m),
            mass=tuple(m["links"][j]["mass_kg"] for j in JOINTS),
            com=tuple(tuple(m["links"][j]["com_m"]) for j in JOINTS),
            izz=tuple(m["links"][j]["izz_com_kg_m2"] for j in JOINTS),
            link_len=tuple(m["links"][j]["length_m"] for j in JOINTS),
            area_head=ah, area_rod=ar,
            stroke=tuple(cyl[j]["stroke_m"] for j in JOINTS),
            dead_vol=tuple(h["chamber_dead_volume_m3"][j] for j in JOINTS),
            beta=h["bulk_modulus_pa"], p_tank=h["tank_pressure_pa"], p_pilot_supply=h["pilot_supply_pa"],
            k_orifice=h["orifice_cd"] * math.sqrt(2.0 / h["rho_kg_m3"]),
            p_cr2=h["laminar_band_pa"] ** 2,
            q_max=pump["q_max_m3_s"], q_min=pump["q_min_m3_s"], tau_reg=pump["regulator_tau_s"],
            power_limit=pump["power_limit_w"], v_pump=pump["line_volume_m3"], a_negacon=pump["negacon_area_m2"],
            positive_flow=pump["control"] == "positive_flow",
            p_main_relief=h["main_relief_pa"], p_port_relief=h["port_relief_pa"],
            k_relief=pump["q_max_m3_s"] / h["relief_override_pa"], k_leak=h["leak_coeff_m3_s_pa"],
            overlap=v["overlap_frac"], bypass_closed_ext=tuple(v["bypass_closed_frac"][j]["extend"] for j in JOINTS),
            bypass_closed_ret=tuple(v["bypass_closed_frac"][j]["retract"] for j in JOINTS), bypass_exp=v["bypass_exponent"],
            a_in=tuple(v["meter_in_max_m2"][j] for j in JOINTS),
            a_out_head=tuple(v["meter_out_head_max_m2"][j] for j in JOINTS),
            a_out_rod=tuple(v["meter_out_rod_max_m2"][j] for j in JOINTS),
            a_bypass=v["bypass_max_m2"], a_makeup=v["makeup_m2"], area_exp=v["area_exponent"],
            arm_conf=v["arm_confluence_frac"], boom_conf=v["boom_confluence_frac"],
            arm_prio_inv2=(1.0 / v["arm_confluence_priority_orifice_m2"] ** 2
                           if v["arm_confluence_priority_orifice_m2"] > 0.0 else 0.0),
            i_th=e["threshold_current_a"], i_full=e["full_current_a"], p_eppr_max=e["max_pressure_pa"],
            tau_eppr=e["tau_s"], p_crack=sp["crack_pressure_pa"], p_full=sp["full_pressure_pa"],
            wn=sp["natural_freq_rad_s"], zeta=sp["damping"],
            fc=tuple(f["coulomb_n"][j] for j in JOINTS), fs=tuple(f["static_n"][j] for j in JOINTS),
            fv=tuple(f["viscous_n_s_m"][j] for j in JOINTS),
            v_stribeck=f["stribeck_velocity_m_s"], v_tanh=f["tanh_velocity_m_s"],
            k_stop=cfg["end_stops"]["stiffness_n_m"], c_stop=cfg["end_stops"]["damping_n_s_m"],
            swing_inertia=m["swing"]["inertia_kg_m2"], swing_damping=m["swing"]["brake_damping_n_m_s"],
            **_ground(cfg),
        )


def _ground(cfg: dict) -> dict:
    """The soil surface lies on the task line (trajectory start and incline), shifted along its
    normal by surface_offset_m, so the leveling task scrapes it."""
    g, t = cfg["ground"], cfg["trajectory"]
    a = math.radians(t["incline_deg"])
    nx, ny = -math.sin(a), math.cos(a)
    off = g["surface_offset_m"]
    return {"ground_contact": g["contact"], "ground_point_m": (t["start_tip_m"][0] + off * nx, t["start_tip_m"][1] + off * ny),
            "ground_normal": (nx, ny), "ground_k": g["stiffness_n_m"], "ground_c": g["damping_n_s_m"],
            "ground_mu": g["friction_coeff"], "ground_v_eps": g["friction_velocity_m_s"]}


def contact_force(q1, q2, q3, dq1, dq2, dq3, p: "Params"):
    """Soil force on the teeth (world frame, N) and the joint torques it makes (N m).

    Normal: spring-damper on the penetration depth, never pulling; tangential: Coulomb
    friction (tanh-regularised) opposing the sliding speed, mu times the normal force.
    """
    geo = p.geo
    tx, ty = geo.tip(q1, q2, q3)
    nx, ny = p.ground_normal
    depth = (p.ground_point_m[0] - tx) * nx + (p.ground_point_m[1] - ty) * ny
    if depth <= 0.0:
        return (0.0, 0.0), (0.0, 0.0, 0.0)
    # tip velocity: each joint rotates everything distal to it (planar, z x r)
    ax, ay = geo.boom_length_m * math.cos(q1), geo.boom_length_m * math.sin(q1)   # arm pin
    bx, by = geo.bucket_pin(q1, q2)
    arms = ((tx, ty), (tx - ax, ty - ay), (tx - bx, ty - by))   # tip relative to each joint
    vx = -(dq1 * arms[0][1] + dq2 * arms[1][1] + dq3 * arms[2][1])
    vy = dq1 * arms[0][0] + dq2 * arms[1][0] + dq3 * arms[2][0]
    vn = vx * nx + vy * ny
    fn = p.ground_k * depth - p.ground_c * vn
    if fn <= 0.0:
        return (0.0, 0.0), (0.0, 0.0, 0.0)
    tgx, tgy = ny, -nx                     # along the surface
    vt = vx * tgx + vy * tgy
    ft = -p.ground_mu * fn * math.tanh(vt / p.ground_v_eps)
    fx, fy = fn * nx + ft * tgx, fn * ny + ft * tgy
    tau = tuple(-r[1] * fx + r[0] * fy for r in arms)
    return (fx, fy), tau


def _clamp01(v: float) -> float:
    return 0.0 if v < 0.0 else (1.0 if v > 1.0 else v)


def rigid_body(q1, q2, q3, dq1, dq2, dq3, p: Params):
    """Mass matrix M (6 unique entries) and bias h = Coriolis/centripetal + gravity, joint space."""
    l1, l2, _ = p.link_len
    a1, a2, a3 = q1, q1 + q2, q1 + q2 + q3
    w1, w2, w3 = dq1, dq1 + dq2, dq1 + dq2 + dq3
    c1, s1, c2, s2, c3, s3 = math.cos(a1), math.sin(a1), math.cos(a2), math.sin(a2), math.cos(a3), math.sin(a3)
    P1x, P1y = l1 * c1, l1 * s1
    P2x, P2y = l2 * c2, l2 * s2
    (cx1, cy1), (cx2, cy2), (cx3, cy3) = p.com
    r1x, r1y = cx1 * c1 - cy1 * s1, cx1 * s1 + cy1 * c1
    r2x, r2y = cx2 * c2 - cy2 * s2, cx2 * s2 + cy2 * c2
    r3x, r3y = cx3 * c3 - cy3 * s3, cx3 * s3 + cy3 * c3
    m1, m2, m3 = p.mass
    i1, i2, i3 = p.izz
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
    def col(dx, dy, bx, by):
        return -dy * bx + dx * (by + g)

    h1 = m1 * col(d11x, d11y, b1x, b1y) + m2 * col(d12x, d12y, b2x, b2y) + m3 * col(d13x, d13y, b3x, b3y)
    h2 = m2 * col(d22x, d22y, b2x, b2y) + m3 * col(d23x, d23y, b3x, b3y)
    h3 = m3 * col(d33x, d33y, b3x, b3y)
    return (M11, M12, M13, M22, M23, M33), (h1, h2, h3)


def solve3(M, b):
    """Solve the symmetric 3x3 system M x = b (Cramer)."""
    a, bb, c, d, e, f = M
    A11, A12, A13 = d * f - e * e, c * e - bb * f, bb * e - c * d
    A22, A23, A33 = a * f - c * c, bb * c - a * e, a * d - bb * bb
    det = a * A11 + bb * A12 + c * A13
    x, y, z = b
    return ((A11 * x + A12 * y + A13 * z) / det, (A12 * x + A22 * y + A23 * z) / det,
            (A13 * x + A23 * y + A33 * z) / det)


def derivatives(x: list, u, p: Params) -> list:
    """dx/dt for state x under coil currents u (A).  Also used for ground-truth extras."""
    return _evaluate(x, u, p, None)


def _evaluate(x, u, p: Params, extras):
    k = p.k_orifice
    pcr2 = p.p_cr2
    pt = p.p_tank
    beta = p.beta

    def orifice(area, dp):
        return k * area * dp / (dp * dp + pcr2) ** 0.25

    q1, q2, q3, dq1, dq2, dq3 = x[0], x[1], x[2], x[3], x[4], x[5]
    (lb, la, lk), (jb, ja, jk) = p.geo.cylinders(q1, q2, q3)
    mins = p.geo.cyl_min_length_m
    pos = (lb - mins[0], la - mins[1], lk - mins[2])
    jac = (jb, ja, jk)
    vel = (jb * dq1, ja * dq2, jk * dq3)
    pump_p1, pump_p2 = x[PUMP_P0], x[PUMP_P0 + 1]
    dx = [0.0] * N_STATES

    # EPPR: current -> pilot pressure, first order
    span_i = p.i_full - p.i_th
    for c in range(6):
        target = p.p_eppr_max * _clamp01((u[c] - p.i_th) / span_i)
        dx[PILOT0 + c] = (target - x[PILOT0 + c]) / p.tau_eppr

    span_p = p.p_full - p.p_crack
    wn2, two_zw = p.wn * p.wn, 2.0 * p.zeta * p.wn
    ov, inv_open = p.overlap, 1.0 / (1.0 - p.overlap)
    supply = [0.0, 0.0]              # meter-in flow drawn from each pump line
    bypass_inv2 = [0.0, 0.0]         # sum of 1/A^2 of the series centre-bypass orifices
    forces = [0.0, 0.0, 0.0]
    demand = [0.0, 0.0]              # summed spool openings on each pump (positive flow control)
    for j in range(3):
        # spool: pilot difference -> commanded position, second order
        s_cmd = _clamp01((x[PILOT0 + 2 * j] - p.p_crack) / span_p) - \
            _clamp01((x[PILOT0 + 2 * j + 1] - p.p_crack) / span_p)
        s, ds = x[S0 + j], x[DS0 + j]
        dx[S0 + j] = ds
        dx[DS0 + j] = wn2 * (s_cmd - s) - two_zw * ds
        s_abs = -s if s < 0.0 else s
        s_abs = 1.0 if s_abs > 1.0 else s_abs
        travel = _clamp01((s_abs - ov) * inv_open)     # spool travel past the overlap, 0..1
        opening = travel ** p.area_exp
        closed = p.bypass_closed_ext[j] if s > 0.0 else p.bypass_closed_ret[j]
        bp = p.a_bypass * max(1.0 - s_abs / closed, 1e-3) ** p.bypass_exp
        pa, pb = x[P0 + 2 * j], x[P0 + 2 * j + 1]
        # feeding pump(s): boom, bucket on pump 1 (index 0), arm on pump 2; confluence sections
        # (boom-2 on pump 2 for boom up, arm-2 on pump 1) add the other pump's flow.  Boom
        # priority: the arm-2 section is fed through a fixed orifice in pump 1's parallel line,
        # so a lightly loaded arm cannot take all of pump 1 away from a boom that lifts
        if j == 0:
            feeds = ((0, 1.0, False), (1, p.boom_conf, False)) if s > 0.0 and p.boom_conf > 0.0 else ((0, 1.0, False),)
        elif j == 1:
            feeds = ((1, 1.0, False), (0, p.arm_conf, True)) if p.arm_conf > 0.0 else ((1, 1.0, False),)
        else:
            feeds = ((0, 1.0, False),)
        qa = qb = 0.0
        for pump, scale, prio in feeds:
            pp = pump_p2 if pump == 1 else pump_p1
            bypass_inv2[pump] += 1.0 / (bp * bp)
            a_in = p.a_in[j] * opening * scale
            if prio and p.arm_prio_inv2 > 0.0 and a_in > 0.0:
                a_in = 1.0 / math.sqrt(1.0 / (a_in * a_in) + p.arm_prio_inv2)   # in series
            if s > 0.0:
                q_in = orifice(a_in, pp - pa) if pp > pa else 0.0   # load check
                qa += q_in
            else:
                q_in = orifice(a_in, pp - pb) if pp > pb else 0.0
                qb += q_in
            supply[pump] += q_in
            demand[pump] += opening * scale
        if s > 0.0:
            qb -= orifice(p.a_out_rod[j] * opening, pb - pt)     # extending: rod side to tank
        else:
            qa -= orifice(p.a_out_head[j] * opening, pa - pt)    # retracting: head side to tank
        # anti-cavitation make-up, port reliefs, cross-piston leakage
        if pa < pt:
            qa += orifice(p.a_makeup, pt - pa)
        if pb < pt:
            qb += orifice(p.a_makeup, pt - pb)
        if pa > p.p_port_relief:
            qa -= p.k_relief * (pa - p.p_port_relief)
        if pb > p.p_port_relief:
            qb -= p.k_relief * (pb - p.p_port_relief)
        leak = p.k_leak * (pa - pb)
        qa -= leak
        qb += leak
        ah, ar = p.area_head[j], p.area_rod[j]
        y, v = pos[j], vel[j]
        vol_a = p.dead_vol[j] + ah * max(y, 0.0)
        vol_b = p.dead_vol[j] + ar * max(p.stroke[j] - y, 0.0)
        dpa = beta / vol_a * (qa - ah * v)
        dpb = beta / vol_b * (qb + ar * v)
        dx[P0 + 2 * j] = 0.0 if (pa <= 0.0 and dpa < 0.0) else dpa
        dx[P0 + 2 * j + 1] = 0.0 if (pb <= 0.0 and dpb < 0.0) else dpb
        # piston force: pressures - friction (Stribeck + tanh Coulomb + viscous) + end stops
        fric = (p.fc[j] + (p.fs[j] - p.fc[j]) * math.exp(-(v / p.v_stribeck) ** 2)) * math.tanh(v / p.v_tanh) \
            + p.fv[j] * v
        force = pa * ah - pb * ar - fric
        if y < 0.0:
            force += max(0.0, -p.k_stop * y - p.c_stop * v)
        elif y > p.stroke[j]:
            force -= max(0.0, p.k_stop * (y - p.stroke[j]) + p.c_stop * v)
        forces[j] = force
        if extras is not None:
            extras["cyl_velocity_m_s"][j] = v
            extras["cyl_force_n"][j] = force
            extras["meter_flow_m3_s"][j] = (qa, qb)

    # pumps: series centre bypass + negacon orifice, regulator, main relief
    for pump in range(2):
        pp = x[PUMP_P0 + pump]
        a_eff = 1.0 / math.sqrt(bypass_inv2[pump] + 1.0 / p.a_negacon ** 2)
        q_bp = orifice(a_eff, pp - pt) if pp > pt else 0.0
        q_rel = p.k_relief * (pp - p.p_main_relief) if pp > p.p_main_relief else 0.0
        q_pump = x[PUMP_Q0 + pump]
        if p.positive_flow:
            # positive flow control: displacement follows the summed spool demand on this pump
            target = p.q_min + (p.q_max - p.q_min) * min(demand[pump], 1.0)
        else:
            # negative flow control: displacement rises as the centre-bypass flow falls
            target = p.q_max - (p.q_max - p.q_min) * _clamp01(q_bp / p.q_min)
        target = min(target, p.power_limit / max(pp, 1e5))
        target = max(target, p.q_min)
        dx[PUMP_Q0 + pump] = (target - q_pump) / p.tau_reg
        dpp = beta / p.v_pump * (q_pump - q_bp - supply[pump] - q_rel)
        dx[PUMP_P0 + pump] = 0.0 if (pp <= pt and dpp < 0.0) else dpp
        if extras is not None:
            extras["pump_bypass_m3_s"][pump] = q_bp

    # rigid body: M qdd = J^T F - h
    M, h = rigid_body(q1, q2, q3, dq1, dq2, dq3, p)
    tau = (forces[0] * jac[0] - h[0], forces[1] * jac[1] - h[1], forces[2] * jac[2] - h[2])
    if p.ground_contact:
        f_soil, tau_soil = contact_force(q1, q2, q3, dq1, dq2, dq3, p)
        tau = (tau[0] + tau_soil[0], tau[1] + tau_soil[1], tau[2] + tau_soil[2])
        if extras is not None:
            extras["soil_force_n"] = list(f_soil)
    ddq = solve3(M, tau)
    dx[0], dx[1], dx[2] = dq1, dq2, dq3
    dx[3], dx[4], dx[5] = ddq
    dx[SWING] = x[DSWING]
    dx[DSWING] = -p.swing_damping * x[DSWING] / p.swing_inertia
    return dx


def ground_truth(x: list, u, p: Params) -> dict:
    """Quantities the sensors don't see but the simulator logs."""
    extras = {"cyl_velocity_m_s": [0.0] * 3, "cyl_force_n": [0.0] * 3,
              "meter_flow_m3_s": [None] * 3, "pump_bypass_m3_s": [0.0, 0.0], "soil_force_n": [0.0, 0.0]}
    _evaluate(x, u, p, extras)
    tip_x, tip_y = p.geo.tip(x[0], x[1], x[2])
    (lb, la, lk), _ = p.geo.cylinders(x[0], x[1], x[2])
    return {"tip_x_m": tip_x, "tip_y_m": tip_y,
            "joint_angle_rad": [x[0], x[1], x[2]], "joint_rate_rad_s": [x[3], x[4], x[5]],
            "cyl_length_m": [lb, la, lk], "cyl_velocity_m_s": extras["cyl_velocity_m_s"],
            "cyl_force_n": extras["cyl_force_n"], "chamber_pressure_pa": list(x[P0:P0 + 6]),
            "spool_pos": list(x[S0:S0 + 3]), "pilot_pressure_pa": list(x[PILOT0:PILOT0 + 6]),
            "pump_pressure_pa": list(x[PUMP_P0:PUMP_P0 + 2]), "pump_flow_m3_s": list(x[PUMP_Q0:PUMP_Q0 + 2]),
            "pump_bypass_m3_s": extras["pump_bypass_m3_s"], "soil_force_n": extras["soil_force_n"],
            "coil_current_a": list(u)}


def holding_state(q: tuple, p: Params, p_low_pa: float = 2.0e6) -> list:
    """A state at rest at joint angles q, chamber pressures balancing gravity, valves neutral."""
    M, h = rigid_body(q[0], q[1], q[2], 0.0, 0.0, 0.0, p)
    _, jac = p.geo.cylinders(*q)
    x = [0.0] * N_STATES
    x[0], x[1], x[2] = q
    for j in range(3):
        force = h[j] / jac[j]  # piston force that holds gravity
        ah, ar = p.area_head[j], p.area_rod[j]
        if force >= 0.0:
            pb = p_low_pa
            pa = (force + pb * ar) / ah
        else:
            pa = p_low_pa
            pb = (pa * ah - force) / ar
        x[P0 + 2 * j], x[P0 + 2 * j + 1] = pa, pb
    x[PUMP_P0] = x[PUMP_P0 + 1] = 1.0e6
    x[PUMP_Q0] = x[PUMP_Q0 + 1] = p.q_min
    return x
