"""Open-centre valve map: the openings that give the planned piston speeds when part of each
pump's flow escapes through the centre bypass.  Pure: no I/O.

On an open-centre valve block each section's centre-bypass passage stays open over part of the
spool's stroke, and the bypass line runs through all the sections on a pump in series to tank.
Pump flow then splits between the bypass and the meter-in edges at the pump's pressure, which a
loaded cylinder raises: the heavier the load, the more of the flow escapes, and the further the
spool must travel for a given speed.  This is the path by which knowing the load (paper 003's
identified gravity, inertia and centripetal forces) can set the spool.

For each planned row (piston speeds v and forces F of the three sections) the steady state is
solved: per pump,
    pump flow(openings, bypass flow) = bypass flow(pp, bypass areas) + meter-in flows(pp),
each section passing A v through its meter-in edge at the pump pressure pp into a chamber at its
load pressure: F over the inlet area plus the back pressure of the meter-out edge, which the same
spool opens (so a throttled section also throttles its outlet).  When the pump is short of flow,
the most loaded section on it sets pp and its opening is the unknown (the pressure follows from
its meter-in, the other sections' openings from the pressure; the balance rises with it: less
bypass area, a lower pump pressure).  When the pump has flow to spare (another section's demand
strokes it), pp rises above every load and is itself the unknown (the balance falls as it
rises).  Either way one bisection.  The boom's confluence section couples the pumps, so the two
are solved in turn a few times (damped Gauss-Seidel).  Every orifice follows the datasheet's law
(turbulent, linear inside the laminar band); an opening so narrow that its section would need more
than the relief setting counts as too small.  No compressibility, no leakage, no friction, no
pump regulator lag: a steady-state map, the controller's own copy of the datasheet, not the
simulator's model (tests/integration/test_open_centre_plant.py holds one against the other).
Pump 1 feeds boom and bucket, pump 2 the arm and, when the boom rises, the boom-2 section; no
arm-2 section (the configured machine has none).

Written in the subset numba compiles; it runs once per planned row when the controller is built,
not in the control cycle.
"""
from __future__ import annotations

import math

import numpy as np

from drivers.jit import njit

# the parameter vector (load_ff.open_centre_params)
N_PARAMS = 37
A_HEAD, A_ROD, A_IN, OUT_HEAD, OUT_ROD, CLOSED_EXT, CLOSED_RET = 0, 3, 6, 9, 12, 15, 18
BP_MAX, BP_EXP, A_NEG, Q_MAX, Q_MIN, P_LIMIT, NEG_FLOW, BOOM_CONF = 21, 22, 23, 24, 25, 26, 27, 28
K_OR, P_TANK, OVERLAP, INV_N, P_RELIEF, MIN_DRIVE, MODEL, P_LAM2 = 29, 30, 31, 32, 33, 34, 35, 36
_BISECT = 32            # halvings: 2e-10 of an opening, 8e-3 Pa of [p_tank, relief]
_SWEEPS = 20            # Gauss-Seidel sweeps over the two pumps
_O_MIN = 1e-4           # smallest opening the solver considers
_RELAX = 0.5            # damping of pump 2's pressure between sweeps
_O_TOL = 1e-6           # sweeps stop when no opening moves more than this
_V_MIN = 1e-5           # planned piston speed (m/s) below which a section counts as at rest


@njit(cache=True)
def bypass_area(o: float, closed: float, prm) -> float:
    """One section's centre-bypass area at opening o (0 = spool in neutral)."""
    s = prm[OVERLAP] + (1.0 - prm[OVERLAP]) * o ** prm[INV_N] if o > 0.0 else 0.0
    return prm[BP_MAX] * max(1.0 - s / closed, 1e-3) ** prm[BP_EXP]


@njit(cache=True)
def orifice(dp: float, prm) -> float:
    """Flow per unit k*area at pressure drop dp: turbulent, sqrt(dp), above the laminar band,
    linear through zero inside it: dp / (dp^2 + p_lam^2)^(1/4)."""
    return dp / (dp * dp + prm[P_LAM2]) ** 0.25


@njit(cache=True)
def orifice_drop(y: float, prm) -> float:
    """The pressure drop at which orifice() gives y >= 0: dp^4 = y^4 (dp^2 + p_lam^2), a quadratic
    in dp^2."""
    y4 = y * y * y * y
    return math.sqrt(0.5 * (y4 + math.sqrt(y4 * y4 + 4.0 * y4 * prm[P_LAM2])))


@njit(cache=True)
def _load_pressure(j: int, o: float, p_static, back, prm) -> float:
    """Section j's inlet chamber pressure at opening o: the load plus the meter-out edge's back
    pressure (back[j] is the outlet flow per k*area), never below zero (make-up from tank)."""
    return max(0.0, p_static[j] + back[j] * orifice_drop(back[j + 3] / o, prm))


@njit(cache=True)
def _conf(j: int, ext, prm) -> float:
    """Boom-2's area scale when section j is the rising boom, else 0."""
    return prm[BOOM_CONF] if (j == 0 and ext[0]) else 0.0


@njit(cache=True)
def _opening_at(j: int, pp_main: float, pp_conf: float, conf: float, q_need, p_static, back, prm) -> float:
    """The opening that passes section j's flow from its pump(s) (1 if it cannot):
    k a o (g(pp - p_in(o)) + conf g(pp_conf - p_in(o))) = q, which rises with o."""
    kq = q_need[j] / (prm[K_OR] * prm[A_IN + j])
    lo, hi = _O_MIN, 1.0
    for _ in range(_BISECT):
        mid = 0.5 * (lo + hi)
        p_in = _load_pressure(j, mid, p_static, back, prm)
        g = orifice(max(pp_main - p_in, 0.0), prm)
        if conf > 0.0:
            g += conf * orifice(max(pp_conf - p_in, 0.0), prm)
        if mid * g < kq:
            lo = mid
        else:
            hi = mid
    return hi


@njit(cache=True)
def _on_pump(pump: int, j: int, ext, prm) -> float:
    """The share (area scale) of section j's meter-in on this pump, 0 if it has none there."""
    if pump == 0:
        return 0.0 if j == 1 else 1.0
    return 1.0 if j == 1 else _conf(j, ext, prm)


@njit(cache=True)
def _balance(pump: int, x: float, o, p_static, back, ext, moving, prm) -> float:
    """Pump flow minus bypass and meter-in flows with this pump at pressure x and the sections'
    openings o."""
    k, pt = prm[K_OR], prm[P_TANK]
    inv_bp = 1.0 / (prm[A_NEG] * prm[A_NEG])
    flow_in = 0.0
    demand = 0.0
    for j in range(3):
        scale = _on_pump(pump, j, ext, prm)
        if scale <= 0.0:
            continue
        closed = prm[CLOSED_EXT + j] if ext[j] else prm[CLOSED_RET + j]
        oj = o[j] if moving[j] else 0.0
        if oj > 0.0:
            p_in = _load_pressure(j, oj, p_static, back, prm)
            if x > p_in:
                flow_in += k * prm[A_IN + j] * oj * scale * orifice(x - p_in, prm)
        demand += oj * scale
        bp = bypass_area(oj, closed, prm)
        inv_bp += 1.0 / (bp * bp)
    q_bp = k / math.sqrt(inv_bp) * orifice(x - pt, prm) if x > pt else 0.0
    q_max, q_min = prm[Q_MAX], prm[Q_MIN]
    if prm[NEG_FLOW] > 0.5:
        r = q_bp / q_min
        q = q_max - (q_max - q_min) * (0.0 if r < 0.0 else (1.0 if r > 1.0 else r))
    else:
        q = q_min + (q_max - q_min) * min(demand, 1.0)
    q = max(min(q, prm[P_LIMIT] / max(x, 1e5)), q_min)
    return q - q_bp - flow_in


@njit(cache=True)
def _owned(pump: int, j: int) -> bool:
    """Pump 1 owns the boom and bucket openings, pump 2 the arm's (boom-2 shares the boom's spool)."""
    return (pump == 1) == (j == 1)


@njit(cache=True)
def _follow(pump: int, x: float, skip: int, pp, o, q_need, p_static, back, ext, moving, prm) -> None:
    """Put `pump` at pressure x; the openings of the moving sections it owns (but `skip`) follow."""
    pp[pump] = x
    for j in range(3):
        if moving[j] and _owned(pump, j) and j != skip:
            o[j] = _opening_at(j, pp[0], pp[1], _conf(j, ext, prm), q_need, p_static, back, prm)


@njit(cache=True)
def _set_pressure(pump: int, x: float, pp, o, q_need, p_static, back, ext, moving, prm) -> float:
    """Put `pump` at pressure x; the openings of the sections it owns follow.  Returns the balance."""
    _follow(pump, x, -1, pp, o, q_need, p_static, back, ext, moving, prm)
    return _balance(pump, x, o, p_static, back, ext, moving, prm)


@njit(cache=True)
def _set_lead(pump: int, lead: int, ol: float, pp, o, q_need, p_static, back, ext, moving, prm) -> float:
    """Give `pump`'s lead section opening ol; the pump's pressure follows from the lead's meter-in,
    the other owned sections' openings from that pressure.  Returns the balance."""
    p_in = _load_pressure(lead, ol, p_static, back, prm)
    y = q_need[lead] / (prm[K_OR] * prm[A_IN + lead] * ol)
    conf = _conf(lead, ext, prm)
    if conf > 0.0:                    # boom-2 brings pump 2's share at its pressure
        y -= conf * orifice(max(pp[1] - p_in, 0.0), prm)
    x = p_in + orifice_drop(y, prm) if y > 0.0 else p_in
    o[lead] = ol
    if x > prm[P_RELIEF]:
        # this narrow an edge would need more than the relief setting: the relief takes the
        # rest of the flow, so the opening is too small whatever else the pump does
        pp[pump] = prm[P_RELIEF]
        return -1.0
    _follow(pump, x, lead, pp, o, q_need, p_static, back, ext, moving, prm)
    return _balance(pump, x, o, p_static, back, ext, moving, prm)


@njit(cache=True)
def _solve_pump(pump: int, pp, o, q_need, p_static, back, ext, moving, prm) -> None:
    """This pump's steady state, the other pump's pressure held."""
    lead, p_lead = -1, 0.0
    for j in range(3):
        if moving[j] and _owned(pump, j):
            p_j = _load_pressure(j, max(o[j], _O_MIN), p_static, back, prm)
            if lead < 0 or p_j > p_lead:
                lead, p_lead = j, p_j
    lo = prm[P_TANK]
    if lead >= 0:
        if _set_lead(pump, lead, 1.0, pp, o, q_need, p_static, back, ext, moving, prm) <= 0.0:
            return                                        # wide open and still short
        if _set_lead(pump, lead, _O_MIN, pp, o, q_need, p_static, back, ext, moving, prm) < 0.0:
            # short of flow: the lead's opening sets the pressure
            a, b = _O_MIN, 1.0
            for _ in range(_BISECT):
                mid = 0.5 * (a + b)
                if _set_lead(pump, lead, mid, pp, o, q_need, p_static, back, ext, moving, prm) < 0.0:
                    a = mid
                else:
                    b = mid
            _set_lead(pump, lead, b, pp, o, q_need, p_static, back, ext, moving, prm)
            return
        lo = max(lo, p_lead)
    # flow to spare: the pressure rises above every load until the flows balance
    hi = prm[P_RELIEF]
    if _set_pressure(pump, hi, pp, o, q_need, p_static, back, ext, moving, prm) >= 0.0:
        return
    for _ in range(_BISECT):
        mid = 0.5 * (lo + hi)
        if _set_pressure(pump, mid, pp, o, q_need, p_static, back, ext, moving, prm) > 0.0:
            lo = mid
        else:
            hi = mid
    _set_pressure(pump, hi, pp, o, q_need, p_static, back, ext, moving, prm)


@njit(cache=True)
def solve_row(v, f, prm, o) -> None:
    """Openings (0..1 of each meter-in area) into o for piston speeds v (m/s, + extends) under
    piston forces f (N, + pushes out)."""
    k, pt = prm[K_OR], prm[P_TANK]
    q_need = np.zeros(3)
    p_static = np.zeros(3)       # the load over the inlet area, with tank pressure at the outlet
    back = np.zeros(6)           # outlet/inlet area ratio; outlet flow per k * meter-out area
    f_res = np.zeros(3)          # the force the inlet chamber works against
    a_out_side = np.zeros(3)
    out_max = np.zeros(3)
    ext = np.zeros(3, dtype=np.bool_)
    moving = np.zeros(3, dtype=np.bool_)
    pp = np.full(2, pt)
    for j in range(3):
        o[j] = 0.0
        if abs(v[j]) < _V_MIN:
            continue
        moving[j] = True
        ext[j] = v[j] > 0.0
        if ext[j]:
            a_in, a_out_side[j], out_max[j], f_res[j] = prm[A_HEAD + j], prm[A_ROD + j], prm[OUT_ROD + j], f[j]
        else:
            a_in, a_out_side[j], out_max[j], f_res[j] = prm[A_ROD + j], prm[A_HEAD + j], prm[OUT_HEAD + j], -f[j]
        q_need[j] = a_in * abs(v[j])
        p_static[j] = (f_res[j] + pt * a_out_side[j]) / a_in
        back[j] = a_out_side[j] / a_in
        back[j + 3] = a_out_side[j] * abs(v[j]) / (k * out_max[j])
        o[j] = min(1.0, q_need[j] / prm[Q_MAX])          # first guess: the whole pump reaches it
    if not (moving[0] or moving[1] or moving[2]):
        return
    last = np.empty(3)
    for sweep in range(_SWEEPS):
        last[:] = o
        if moving[0] or moving[2]:
            _solve_pump(0, pp, o, q_need, p_static, back, ext, moving, prm)
        if moving[1] or (moving[0] and ext[0] and prm[BOOM_CONF] > 0.0):
            p1 = pp[1]
            _solve_pump(1, pp, o, q_need, p_static, back, ext, moving, prm)
            if sweep > 0:
                # the boom and pump 2's pressure pull against each other through boom-2: a
                # damped step converges where the plain one overshoots back and forth
                pp[1] = p1 + _RELAX * (pp[1] - p1)
        if sweep > 0 and max(abs(o[0] - last[0]), abs(o[1] - last[1]), abs(o[2] - last[2])) < _O_TOL:
            break
    if prm[MODEL] > 0.5:
        # an overrunning load drives the piston through the meter-out edge by itself: the link
        # moves at the faster of the two, so the smaller opening sets the speed
        for j in range(3):
            if moving[j] and f_res[j] < 0.0:
                dp = -f_res[j] / a_out_side[j] - pt
                if dp >= prm[MIN_DRIVE]:
                    o[j] = min(o[j], back[j + 3] / orifice(dp, prm))


@njit(cache=True)
def solve_rows(V, F, prm) -> np.ndarray:
    """solve_row over a plan: V, F (rows x 3) -> openings (rows x 3)."""
    n = V.shape[0]
    out = np.zeros((n, 3))
    o = np.zeros(3)
    for r in range(n):
        solve_row(V[r], F[r], prm, o)
        for j in range(3):
            out[r, j] = o[j]
    return out
