"""The control law against values computed by hand from the paper's equations."""
import math

import pytest

from firmware_py.control.compensators import LagCompensator, PressureDamping, deadzone_comp
from firmware_py.control.tdcsa import AxisGains, Tdc, TdcsaIss, TdcsaPdss, make_law, sat


def test_gains_from_eq_30():
    g = AxisGains.from_config({"mbar_s2_m": 0.02, "omega_rad_s": 5.0, "zeta": 0.8, "kw": 0.1, "phi": 0.05})
    assert (g.kv, g.kp) == (pytest.approx(8.0), pytest.approx(25.0))   # Kv = 2 zeta w, Kp = w^2


def test_sat_eq_14():
    assert (sat(0.4), sat(3.0), sat(-7.0)) == (0.4, 1.0, -1.0)


def test_tdcsa_iss_two_steps_by_hand():
    g = AxisGains(mbar=0.02, kv=8.0, kp=25.0, kw=0.1, phi=0.05)
    law = TdcsaIss((g,), period_s=0.01)
    # step 1: e = 0.01, e_dot = 0.02, l_dd_ref = 0.3, l_dd(t-L) = 0.1, u(t-L) = 0
    # s(0) = e_dot + Kv e + Kp*0 - (e_dot(0) + Kv e(0)) = 0   (Eq. 11: the surface starts at zero)
    # u = 0.02*(0.3 + 8*0.02 + 25*0.01) + 0 - 0.02*0.1 + 0.1*sat(0/0.05) = 0.0142 - 0.002 = 0.0122
    u1 = law.update([0.01], [0.02], [0.3], [0.1])[0]
    assert u1 == pytest.approx(0.0122)
    assert law.s[0] == pytest.approx(0.0)
    law.applied([u1])
    # step 2: e = 0.012, e_dot = 0.01, l_dd_ref = 0.2, l_dd(t-L) = 0.5, u(t-L) = 0.0122
    # int e = 0.01 * 0.01 = 1e-4
    # s = 0.01 + 8*0.012 + 25*1e-4 - (0.02 + 8*0.01) = 0.1085 - 0.1 = 0.0085
    # u = 0.02*(0.2 + 8*0.01 + 25*0.012) + 0.0122 - 0.02*0.5 + 0.1*(0.0085/0.05)
    #   = 0.0116 + 0.0122 - 0.01 + 0.017 = 0.0308
    u2 = law.update([0.012], [0.01], [0.2], [0.5])[0]
    assert law.s[0] == pytest.approx(0.0085)
    assert u2 == pytest.approx(0.0308)


def test_tdcsa_iss_integral_stands_still_while_the_command_saturates():
    """Conditional integration: after a saturated command the integral keeps its value for the
    next step; after an unsaturated one it integrates again."""
    g = AxisGains(mbar=0.0, kv=0.0, kp=100.0, kw=1.0, phi=1.0)
    law = TdcsaIss((g,), period_s=0.01)
    law.update([0.1], [0.0], [0.0], [0.0])          # start: s(0) = 0; integral 0.1 * 0.01 = 1e-3 after it
    law.applied([1.0], total=[1.0])                  # this command reached the valve saturated
    # step 2: s = Kp * int e - s0 = 100 * 1e-3 = 0.1; the integral does not take this step's e
    law.update([0.1], [0.0], [0.0], [0.0])
    assert law.s[0] == pytest.approx(0.1)
    law.applied([0.5], total=[0.5])
    # step 3: still 1e-3 -> s = 0.1; the step's e is taken again afterwards
    law.update([0.1], [0.0], [0.0], [0.0])
    assert law.s[0] == pytest.approx(0.1)
    law.applied([0.5], total=[0.5])
    # step 4: 1e-3 + 0.1 * 0.01 = 2e-3 -> s = 0.2
    law.update([0.1], [0.0], [0.0], [0.0])
    assert law.s[0] == pytest.approx(0.2)


def test_switching_saturates_outside_the_boundary_layer():
    g = AxisGains(mbar=0.0, kv=1.0, kp=0.0, kw=0.2, phi=0.01)
    law = TdcsaIss((g,), 0.01)
    law.update([0.0], [0.0], [0.0], [0.0])
    u = law.update([1.0], [0.0], [0.0], [0.0])[0]   # s = Kv*e = 1 >> phi -> Kw sgn(s)
    assert u == pytest.approx(0.2)


def test_deadzone_and_lag_compensators():
    assert deadzone_comp(0.5, 0.3, 0.02) == pytest.approx(0.3)
    assert deadzone_comp(-0.5, 0.3, 0.02) == pytest.approx(-0.3)
    assert deadzone_comp(0.01, 0.3, 0.02) == pytest.approx(0.15)
    lag = LagCompensator(0.2, release_speed_m_s=0.005, decay_s=0.1, period_s=0.01)
    lag.start(-1.0)
    assert lag.update(0.0) == pytest.approx(-0.2)          # held while the link has not moved
    assert lag.update(0.001) == pytest.approx(-0.2)
    v = lag.update(-0.01)                                   # moving: decays from now on
    assert v == pytest.approx(-0.2 * math.exp(-0.1))
    assert lag.update(0.0) == pytest.approx(-0.2 * math.exp(-0.2))   # stays released


def test_lag_compensator_pressure_release():
    lag = LagCompensator(0.2, release_speed_m_s=0.005, decay_s=0.1, period_s=0.01)
    lag.start(1.0)
    assert lag.update(0.0, supply_ready=False) == pytest.approx(0.2)
    assert lag.update(0.0, supply_ready=True) == pytest.approx(0.2 * math.exp(-0.1))   # pump caught up


def test_tdc_eq_6_two_steps_by_hand():
    g = AxisGains(mbar=0.02, kv=8.0, kp=25.0, kw=0.1, phi=0.05)   # Kw, phi unused by TDC
    law = Tdc((g,), period_s=0.01)
    # u = 0.02*(0.3 + 8*0.02 + 25*0.01) + 0 - 0.02*0.1 = 0.0122
    u1 = law.update([0.01], [0.02], [0.3], [0.1])[0]
    assert u1 == pytest.approx(0.0122)
    law.applied([0.0100])                      # what reached the valve (e.g. clamped)
    # u = 0.02*(0.2 + 8*0.01 + 25*0.012) + 0.0100 - 0.02*0.5 = 0.0116 + 0.01 - 0.01 = 0.0116
    u2 = law.update([0.012], [0.01], [0.2], [0.5])[0]
    assert u2 == pytest.approx(0.0116)


def test_tdcsa_pdss_eq_9_two_steps_by_hand():
    g = AxisGains(mbar=0.02, kv=8.0, kp=25.0, kw=0.1, phi=0.05)
    law = TdcsaPdss((g,), period_s=0.01)
    # s = e_dot + lambda e with lambda = Kv = 8: 0.02 + 0.08 = 0.1 > phi -> sat = 1
    # u = 0.0142 + 0 - 0.002 + 0.1*1 = 0.1122
    u1 = law.update([0.01], [0.02], [0.3], [0.1])[0]
    assert law.s[0] == pytest.approx(0.1)
    assert u1 == pytest.approx(0.1122)
    law.applied([u1])
    # s = -0.03 + 8*0.002 = -0.014 -> sat = -0.28;  u = 0.02*(0.2 + 8*-0.03 + 25*0.002) + 0.1122
    #   - 0.02*0.5 + 0.1*(-0.28) = 0.0002 + 0.1122 - 0.01 - 0.028 = 0.0744
    u2 = law.update([0.002], [-0.03], [0.2], [0.5])[0]
    assert law.s[0] == pytest.approx(-0.014)
    assert u2 == pytest.approx(0.0744)


def test_pdss_keeps_a_constant_error_the_iss_integrates_away():
    """Eq. 22 vs Eq. 21: at a constant error with e_dot = 0 the PD surface is constant, while
    the integral surface keeps growing, so only the ISS law keeps pushing."""
    g = AxisGains(mbar=0.0, kv=2.0, kp=4.0, kw=0.1, phi=10.0)
    pd, iss = TdcsaPdss((g,), 0.01), TdcsaIss((g,), 0.01)
    for law in (pd, iss):
        law.update([0.0], [0.0], [0.0], [0.0])
    for _ in range(100):   # 1 s of e = 0.05
        pd.update([0.05], [0.0], [0.0], [0.0])
        iss.update([0.05], [0.0], [0.0], [0.0])
    s_pd, s_iss = pd.s[0], iss.s[0]
    assert s_pd == pytest.approx(2.0 * 0.05)
    # s = Kv e + Kp int e - s0 = 0.1 + 4 * (99 * 0.01 * 0.05) - 0 = 0.298
    assert s_iss == pytest.approx(0.1 + 4.0 * 0.99 * 0.05)


def test_make_law_names():
    g = (AxisGains(0.01, 1.0, 1.0, 0.0, 1.0),)
    assert [type(make_law(n, g, 0.01)) for n in ("tdc", "tdcsa_pdss", "tdcsa_iss")] == [Tdc, TdcsaPdss, TdcsaIss]


def test_pressure_damping_high_passes_the_load_pressure_by_hand():
    T, fc = 0.01, 1.0
    tau = 1.0 / (2 * math.pi * fc)
    a = tau / (tau + T)                                   # first-order high-pass, backward Euler
    dpf = PressureDamping((0.5, 0.5, 0.5), T)
    dpf.configure((0.04, 0.0, 0.02), fc)
    p = [10e6, 4e6, 2e6, 2e6, 6e6, 1e6, 20e6, 5e6]
    dpf.reset(p)
    assert dpf.update(p) == [0.0, 0.0, 0.0]              # a standing load is not fed back
    # boom head +1 MPa, bucket rod +2 MPa (its load pressure falls by 0.5 x 2 = 1 MPa)
    q = list(p)
    q[0] += 1e6
    q[5] += 2e6
    out = dpf.update(q)
    assert out[0] == pytest.approx(-0.04 * a * 1.0)      # rising head pressure: open towards retract
    assert out[1] == 0.0
    assert out[2] == pytest.approx(+0.02 * a * 1.0)
    out = dpf.update(q)                                  # held: decays by a per period
    assert out[0] == pytest.approx(-0.04 * a * a)
    assert out[2] == pytest.approx(0.02 * a * a)
