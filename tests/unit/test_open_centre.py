"""The open-centre valve map (firmware_py/control/open_centre.py) against its defining equations,
worked out here independently: each solution must satisfy the pump's flow balance, the orifice
law through the meter-in edge, and the load; a shut bypass must give back the positive-flow pump's
own share; a heavier load must need a wider spool."""
import math

import numpy as np
import pytest

from firmware_py.control import open_centre as oc
from firmware_py.control.load_ff import LoadFeedForward
from tests.unit.test_load_ff import FF, MACHINE

K, PT, Q_MAX, Q_MIN, P_LAM = 0.0313, 0.3e6, 3.83e-3, 5.0e-4, 0.5e6
A_IN = {"boom": 3.0e-4, "arm": 3.0e-4, "bucket": 2.2e-4}
A_HEAD_ARM = math.pi / 4 * 0.14 ** 2
A_ROD_ARM = math.pi / 4 * (0.14 ** 2 - 0.10 ** 2)


def open_centre(closed=0.9, control="positive_flow", **kw):
    d = {"enabled": True, "meter_in_max_m2": A_IN, "bypass_max_m2": 4.0e-4,
         "bypass_closed_frac": {j: {"extend": closed, "retract": closed} for j in ("boom", "arm", "bucket")},
         "bypass_exponent": 1.0, "negacon_area_m2": 1.0e-4, "overlap_frac": 0.30, "pump_q_min_m3_s": Q_MIN,
         "pump_power_limit_w": 1.0e5, "pump_control": control, "boom_confluence_frac": 1.0, "relief_pa": 34.3e6,
         "laminar_band_pa": P_LAM}
    d.update(kw)
    return d


def g(dp):
    """The orifice law, written out: turbulent above the laminar band, linear through zero."""
    return dp / (dp * dp + P_LAM ** 2) ** 0.25


def arm_alone(v, force, closed=0.9, control="positive_flow", mode="model"):
    ff = LoadFeedForward(dict(FF, mode=mode, open_centre=open_centre(closed, control)), MACHINE)
    return ff.opening_table([[0.0, v, 0.0]], [[0.0, force, 0.0]])[0][1]


def test_orifice_law_and_its_inverse():
    prm = np.zeros(oc.N_PARAMS)
    prm[oc.P_LAM2] = P_LAM ** 2
    for dp in (1e3, 1e5, 0.5e6, 3e6, 20e6):
        assert oc.orifice(dp, prm) == pytest.approx(g(dp), rel=1e-12)
        assert oc.orifice_drop(g(dp), prm) == pytest.approx(dp, rel=1e-9)
    assert oc.orifice(20e6, prm) == pytest.approx(math.sqrt(20e6), rel=1e-3)     # turbulent


def test_a_shut_bypass_gives_the_pumps_own_share():
    # the bypass shut right past the overlap: the pump's whole flow reaches the arm, so the
    # positive-flow pump (q_min + (q_max - q_min) * opening) strokes for exactly A v
    v = 0.1
    q = A_HEAD_ARM * v
    want = (q - Q_MIN) / (Q_MAX - Q_MIN)
    # what still leaks through the shut passage (1e-3 of its area) takes 1-2 % more; the map
    # without a bypass (A v / q_max = 0.40) would be far off
    for force in (20e3, 5e3):
        o = arm_alone(v, force, closed=0.3001)
        assert want < o < 1.03 * want


@pytest.mark.parametrize("control", ["positive_flow", "negative_flow"])
def test_the_solution_satisfies_the_flow_balance(control):
    # arm extending at 0.1 m/s against 40 kN with the bypass open to 0.9 of the stroke
    v, force = 0.1, 40e3
    o = arm_alone(v, force, control=control)
    assert 0.0 < o < 1.0
    s = 0.30 + 0.70 * o ** (1 / 1.5)                          # spool stroke at that opening
    q_arm = A_HEAD_ARM * v
    # the chambers: the rod side passes A_rod v to tank through its edge (same opening)
    p_rod = PT + _drop(A_ROD_ARM * v / (K * 1.5e-4 * o))
    p_head = (force + p_rod * A_ROD_ARM) / A_HEAD_ARM
    # the pump pressure that drives A_head v through the meter-in edge
    pp = p_head + _drop(q_arm / (K * A_IN["arm"] * o))
    # pump 2's bypass line: the arm section's passage in series with the negacon orifice
    bp = 4.0e-4 * (1.0 - s / 0.9)
    a_eff = 1.0 / math.sqrt(1.0 / bp ** 2 + 1.0 / 1.0e-4 ** 2)
    q_bp = K * a_eff * g(pp - PT)
    if control == "positive_flow":
        q_pump = Q_MIN + (Q_MAX - Q_MIN) * o
    else:
        q_pump = Q_MAX - (Q_MAX - Q_MIN) * min(1.0, q_bp / Q_MIN)
    assert q_pump == pytest.approx(q_bp + q_arm, rel=1e-6)


def _drop(y):
    """Solve g(dp) = y for dp by bisection (independent of the module's closed form)."""
    lo, hi = 0.0, 1e9
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if g(mid) < y else (lo, mid)
    return 0.5 * (lo + hi)


def test_a_heavier_load_needs_a_wider_spool():
    # the load's pressure sends more of the pump's flow through the open bypass
    openings = [arm_alone(0.1, f) for f in (0.0, 10e3, 20e3, 40e3)]
    assert openings == sorted(openings) and openings[-1] > 1.3 * openings[0]
    # without the model (mode velocity) the load is taken as zero
    assert arm_alone(0.1, 40e3, mode="velocity") == pytest.approx(openings[0], rel=1e-9)


def test_at_rest_and_both_directions():
    assert arm_alone(0.0, 40e3) == 0.0
    # arm retracting with the load resisting (force pulls out): the rod side lifts it
    assert 0.0 < arm_alone(-0.1, -20e3) < 1.0
    # more speed than the pumps can give: wide open
    assert arm_alone(0.5, 20e3) == 1.0
