"""Load feed-forward for the valve-controlled cylinders (paper 003, Eqs. 3, 6, 9, carried into the
valve command).

Paper 003 compensates the cylinder driving force fR = f - fe (Eq. 9), the load force predicted
from the identified gravity, inertia and centripetal terms.  A valve does not take a force; it
takes a spool position, and what a load force changes is which flow path sets the speed.  On this
machine the pumps are positive-flow (displacement follows the spool opening), so the speed the
pump fills for is A_in v = q_max opening: the conventional velocity feed-forward (mode
`velocity`).  An *overrunning* load (gravity driving the motion: boom down, arm in from the
stretched pose) can drive the piston through the meter-out edge faster than the pump fills,
A_out v = k a_out(opening) sqrt(|F| / A_out - p_tank); the link then moves at the faster of the
two, so the opening that gives speed v is the smaller of the two openings (mode `model`, with F
from the identified model; a load pressure under 1 MPa cannot drive the motion and leaves the
pump branch).  The spool: u_ff = sign(v) (1 - overlap) opening^(1/n) for an area ~ travel^n.
F = (M(q) q_dd + c(q, q_d) + G(q)) / E for the planned motion, E the force arm (dl/dq).  The
valve and pump values are the controller's own copy of the datasheet.  Pure: no I/O.
With `open_centre.enabled` the opening comes instead from the open-centre map
(control/open_centre.py): part of the pump's flow escapes through the centre bypass, more the
higher the load pressure, so the load sets the opening of a resisting motion too.
The openings depend only on the planned row (speed and force), so they are computed for the whole
plan when the controller is built (`opening_table`); the cycle only turns them into spools.
"""
from __future__ import annotations

import math

import numpy as np

JOINTS = ("boom", "arm", "bucket")


class LoadFeedForward:
    def __init__(self, ff: dict, machine: dict, model=None):
        """ff: controller.load_ff; machine: the geometry section (cylinder areas); model: an
        ident.dynamics.FrontModel (mode `model`)."""
        self.mode = ff["mode"]
        self.model = model
        cyl = machine["cylinders"]
        self.a_head = tuple(cyl[j]["count"] * math.pi / 4 * cyl[j]["bore_m"] ** 2 for j in JOINTS)
        self.a_rod = tuple(cyl[j]["count"] * math.pi / 4 * (cyl[j]["bore_m"] ** 2 - cyl[j]["rod_m"] ** 2) for j in JOINTS)
        self.out_head = tuple(ff["meter_out_head_max_m2"][j] for j in JOINTS)
        self.out_rod = tuple(ff["meter_out_rod_max_m2"][j] for j in JOINTS)
        self.pumps = tuple(ff["pumps_extending"][j] for j in JOINTS)
        self.q_max = ff["pump_q_max_m3_s"]
        self.k = ff["orifice_k"]
        self.p_tank = ff["tank_pressure_pa"]
        self.inv_n = 1.0 / ff["area_exponent"]
        # per-axis share of the mapped opening that is fed forward: the map knows each section's
        # pumps, not how a parallel circuit shares them with the other links (a low-pressure arm
        # takes pump 2 from a lifting boom), so the straight line's gains are found with the rest
        self.gain = tuple(ff["gain"][j] for j in JOINTS)
        self.min_drive_pa = 1.0e6       # overrunning load pressure below which the pump still pushes
        # pump 2 strokes for the arm's opening plus boom-2's (boom up); a lightly loaded arm takes
        # that flow first, so this share of boom-2's opening is credited to the arm
        self.share_pump2 = ff["share_pump2"]
        oc = ff["open_centre"]
        self.open_centre = oc["enabled"]
        self.oc_params = open_centre_params(ff, oc, self.a_head, self.a_rod, self.min_drive_pa) if self.open_centre else None

    def forces(self, q, qd, qdd, jac) -> list:
        """Piston forces (N, + pushes the piston out) the planned motion needs."""
        if self.model is None:
            return [0.0, 0.0, 0.0]
        tau = self.model.joint_torques(q, qd, qdd)
        return [tau[j] / jac[j] for j in range(3)]

    def opening(self, j: int, v: float, force: float) -> float:
        """Valve opening (0..1 of its area) for piston speed v under piston force `force`, in the
        map without a centre bypass."""
        return valve_opening(v, force, self.a_head[j], self.a_rod[j], self.out_head[j], self.out_rod[j], self.pumps[j],
                             self.q_max, self.k, self.p_tank, self.min_drive_pa, self.mode == "model")

    def opening_table(self, speeds, forces) -> np.ndarray:
        """Openings (rows x 3) of a plan: speeds and forces, rows x 3 (forces of mode model, else 0)."""
        V = np.asarray(speeds, dtype=float).reshape(-1, 3)
        F = np.asarray(forces, dtype=float).reshape(-1, 3)
        if self.mode == "off":
            return np.zeros_like(V)
        if self.open_centre:
            from firmware_py.control import open_centre as oc
            prm = self.oc_params.copy()
            prm[oc.MODEL] = 1.0 if self.mode == "model" else 0.0
            return oc.solve_rows(V, F if self.mode == "model" else np.zeros_like(V), prm)
        return np.array([[self.opening(j, V[r, j], F[r, j]) for j in range(3)] for r in range(V.shape[0])]).reshape(-1, 3)

    def spools(self, v, opening, overlap) -> list:
        """The three spool commands past the overlap for planned speeds v and the row's openings,
        with pump 2's sharing between boom-2 and the arm (share_pump2)."""
        if self.mode == "off":
            return [0.0, 0.0, 0.0]
        out = [spool_past_overlap(self.gain[j], overlap[j], opening[j], self.inv_n, v[j]) if v[j] != 0.0 else 0.0
               for j in range(3)]
        if self.share_pump2 > 0.0 and out[0] > 0.0 and v[1] != 0.0:
            n = 1.0 / self.inv_n
            boom_opening = (out[0] / (1.0 - overlap[0])) ** n          # what pump 2 strokes for
            o = max(0.0, opening[1] - self.share_pump2 * boom_opening)
            out[1] = spool_past_overlap(self.gain[1], overlap[1], o, self.inv_n, v[1])
        return out


def open_centre_params(ff: dict, oc: dict, a_head, a_rod, min_drive_pa: float) -> np.ndarray:
    """The open-centre map's parameter vector (control/open_centre.py's layout)."""
    from firmware_py.control import open_centre as m
    P = np.zeros(m.N_PARAMS)
    for j, name in enumerate(JOINTS):
        P[m.A_HEAD + j], P[m.A_ROD + j] = a_head[j], a_rod[j]
        P[m.A_IN + j] = oc["meter_in_max_m2"][name]
        P[m.OUT_HEAD + j], P[m.OUT_ROD + j] = ff["meter_out_head_max_m2"][name], ff["meter_out_rod_max_m2"][name]
        P[m.CLOSED_EXT + j] = oc["bypass_closed_frac"][name]["extend"]
        P[m.CLOSED_RET + j] = oc["bypass_closed_frac"][name]["retract"]
    P[m.BP_MAX], P[m.BP_EXP], P[m.A_NEG] = oc["bypass_max_m2"], oc["bypass_exponent"], oc["negacon_area_m2"]
    P[m.Q_MAX], P[m.Q_MIN], P[m.P_LIMIT] = ff["pump_q_max_m3_s"], oc["pump_q_min_m3_s"], oc["pump_power_limit_w"]
    P[m.NEG_FLOW] = 1.0 if oc["pump_control"] == "negative_flow" else 0.0
    P[m.BOOM_CONF] = oc["boom_confluence_frac"] if ff["pumps_extending"]["boom"] == 2 else 0.0
    P[m.K_OR], P[m.P_TANK] = ff["orifice_k"], ff["tank_pressure_pa"]
    P[m.OVERLAP], P[m.INV_N] = oc["overlap_frac"], 1.0 / ff["area_exponent"]
    P[m.P_RELIEF], P[m.MIN_DRIVE] = oc["relief_pa"], min_drive_pa
    P[m.P_LAM2] = oc["laminar_band_pa"] ** 2
    return P


# ---- the valve map as plain scalar functions ------------------------------------------------
# valve_opening fills the opening table when the controller is built; spool_past_overlap runs
# every cycle, in the subset numba compiles: the compiled RUN step (firmware_py/control/run_step.py)
# compiles this same function, so the spool shaping is written once.

def valve_opening(v: float, force: float, a_head: float, a_rod: float, out_head_max: float, out_rod_max: float,
                  pumps: float, q_max: float, k: float, p_tank: float, min_drive_pa: float, model: bool) -> float:
    """Valve opening (0..1 of its area) for piston speed v (m/s, + extends) under piston force
    `force` (N, + pushes out): the pump branch, or with `model` the meter-out edge of an
    overrunning load when that needs less opening."""
    if v == 0.0:
        return 0.0
    if v > 0.0:
        pump = a_head * v / (q_max * pumps)
        over = force < 0.0 and model
        a_out, out_max, load = a_rod, out_rod_max, -force
    else:
        pump = a_rod * -v / q_max
        over = force > 0.0 and model
        a_out, out_max, load = a_head, out_head_max, force
    meter_out = 0.0
    if over:
        # only a load that can drive the motion by itself sets it; a weaker one leaves the
        # pump pushing, and the pump branch stands
        dp = load / a_out - p_tank
        if dp >= min_drive_pa:
            meter_out = a_out * abs(v) / (k * out_max * math.sqrt(dp))
    return min(1.0, min(pump, meter_out) if meter_out > 0.0 else pump)


def spool_past_overlap(gain: float, overlap: float, opening: float, inv_n: float, v: float) -> float:
    """u_ff = sign(v) gain (1 - overlap) opening^(1/n)."""
    return math.copysign(gain * (1.0 - overlap) * opening ** inv_n, v)
