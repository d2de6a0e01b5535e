"""21 t excavator working device: rigid 3-link front + valve-controlled asymmetric cylinders.

A pure plant, dx/dt = f(x, u, p): state lives outside, parameters are a frozen object.  The
arithmetic is compiled (numba) in sim_hil/plants/excavator_kernel.py over a flat parameter
vector; this module builds the parameters from the configuration and gives the plant a plain
Python face (lists in, lists out) for the simulator, the tests and the accuracy check.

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
from dataclasses import dataclass, field

import numpy as np

from drivers.geometry import FrontGeometry
from sim_hil.plants import excavator_kernel as kernel
from sim_hil.plants.excavator_kernel import (DQ0, DSWING, N_STATES, P0, PILOT0, PUMP_P0, PUMP_Q0, Q0,
                                             S0, DS0, SWING)

JOINTS = ("boom", "arm", "bucket")
# the state layout lives with the kernel; the simulator and the tests read it from here
__all__ = ["DQ0", "DSWING", "N_STATES", "P0", "PILOT0", "PUMP_P0", "PUMP_Q0", "Q0", "S0", "DS0", "SWING", "JOINTS",
           "Params", "contact_force", "rigid_body", "derivatives", "rk4", "ground_truth", "holding_state"]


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
    pv: np.ndarray = field(default=None, compare=False, repr=False)   # the kernel's parameter vector

    def __post_init__(self):
        object.__setattr__(self, "pv", _param_vector(self))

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


def _param_vector(p: Params) -> np.ndarray:
    g = p.geo
    flat = {name: getattr(p, name) for name, _ in kernel.LAYOUT if hasattr(p, name) and name != "pv"}
    flat["com"] = [c for xy in p.com for c in xy]
    flat["positive_flow"] = 1.0 if p.positive_flow else 0.0
    flat["ground_contact"] = 1.0 if p.ground_contact else 0.0
    flat.update(boom_length=g.boom_length_m, arm_length=g.arm_length_m, bucket_length=g.bucket_length_m,
                boom_base=g.boom_base_xy_m, boom_rod_radius=g.boom_rod_radius_m, boom_rod_angle=g.boom_rod_angle_rad,
                arm_c_radius=g.arm_c_radius_m, arm_c_angle=g.arm_c_angle_rad, arm_d_radius=g.arm_d_radius_m,
                arm_d_angle=g.arm_d_angle_rad, bucket_base=g.bucket_base_xy_m, guide_pivot=g.guide_pivot_xy_m,
                guide_link=g.guide_link_m, connect_link=g.connect_link_m, bucket_n_radius=g.bucket_n_radius_m,
                bucket_n_angle=g.bucket_n_angle_rad, upper_branch=1.0 if g.upper_branch else 0.0,
                cyl_min=g.cyl_min_length_m)
    return kernel.pack(flat)


_NO_EXTRAS = np.empty(0)


def contact_force(q1, q2, q3, dq1, dq2, dq3, p: Params):
    """Soil force on the teeth (world frame, N) and the joint torques it makes (N m)."""
    fx, fy, t1, t2, t3 = kernel.contact_torques(q1, q2, q3, dq1, dq2, dq3, p.pv)
    return (fx, fy), (t1, t2, t3)


def rigid_body(q1, q2, q3, dq1, dq2, dq3, p: Params):
    """Mass matrix M (6 unique entries) and bias h = Coriolis/centripetal + gravity, joint space."""
    r = kernel.rigid_body(q1, q2, q3, dq1, dq2, dq3, p.pv)
    return r[:6], r[6:]


def derivatives(x: list, u, p: Params) -> list:
    """dx/dt for state x under coil currents u (A)."""
    dx = np.empty(N_STATES)
    kernel.evaluate(np.asarray(x, dtype=float), np.asarray(u, dtype=float), p.pv, dx, _NO_EXTRAS)
    return dx.tolist()


def rk4(x: list, u, p: Params, h: float, steps: int = 1) -> list:
    """`steps` RK4 steps of h (u held), in one compiled call."""
    return kernel.rk4(np.asarray(x, dtype=float), np.asarray(u, dtype=float), p.pv, h, steps).tolist()


def ground_truth(x: list, u, p: Params) -> dict:
    """Quantities the sensors don't see but the simulator logs."""
    ex = np.zeros(kernel.N_EXTRAS)
    kernel.evaluate(np.asarray(x, dtype=float), np.asarray(u, dtype=float), p.pv, np.empty(N_STATES), ex)
    e = ex.tolist()
    flow = e[kernel.X_FLOW:kernel.X_FLOW + 6]
    extras = {"cyl_velocity_m_s": e[kernel.X_VEL:kernel.X_VEL + 3], "cyl_force_n": e[kernel.X_FORCE:kernel.X_FORCE + 3],
              "meter_flow_m3_s": [(flow[2 * j], flow[2 * j + 1]) for j in range(3)],
              "pump_bypass_m3_s": e[kernel.X_BYPASS:kernel.X_BYPASS + 2],
              "soil_force_n": e[kernel.X_SOIL:kernel.X_SOIL + 2]}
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
