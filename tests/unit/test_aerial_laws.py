"""The aerial position laws against hand-computed values of the paper's equations
(Wu, Wang et al. 2026: Eqs. 8-11, 12-15, 19-21)."""
import math

import pytest

from firmware_py.aerial.laws import NtsmDcc, NtsmGains, PidGains, TdePid, force_to_attitude, sig

G1 = NtsmGains(mbar=(0.16, 0.16, 0.36), alpha=(2.0, 2.0, 2.0), beta=(1.2, 1.2, 1.2), gamma=(0.6, 0.6, 0.6),
               sigma1=(1.6, 1.6, 4.0), sigma2=(6.4, 6.4, 8.0))


def test_sig():
    assert sig(-4.0, 0.5) == pytest.approx(-2.0) and sig(9.0, 0.5) == pytest.approx(3.0) and sig(0.0, 0.3) == 0.0


def test_deviation_coupling_eqs_8_to_11():
    law = NtsmDcc([G1, G1], 0.02, phi=1.0)
    e = [[0.3, 0.0, 0.0], [0.1, 0.0, 0.0]]
    # e_s1 = e1 - (e1 + e2)/2 = 0.1, e_s2 = -0.1;  e_c = e + phi e_s
    ec = law.coupled(e)
    assert ec[0][0] == pytest.approx(0.4) and ec[1][0] == pytest.approx(0.0)
    # (I + phi Psi)^-1 undoes it
    back = law.inverse_coupling(ec)
    assert back[0][0] == pytest.approx(0.3) and back[1][0] == pytest.approx(0.1)


def test_ntsm_force_eq_14_one_vehicle_by_hand():
    """n = 1: Psi = 0, so e_c = e.  x axis: e = 0.1, e' = 0.2, p_d'' = 0.5, f(t-L) = 2 N, p''(t-L) = 0
    (first samples).  s = 0.1 + 2 * 0.2^1.2 = 0.1 + 2 * 0.144956 = 0.389912
    inner = 0.2^0.8 + 1.6 s + 6.4 s^0.6 = 0.275946 + 0.623859 + 6.4 * 0.568303 = 4.536943
    f = 0.16 * (0.5 + inner / (2 * 1.2)) + 2 = 0.16 * 2.390393 + 2 = 2.382463"""
    law = NtsmDcc([G1], 0.02, phi=1.0, hover_force=[(2.0, 0.0, -36.0)])
    f = law.update([(0.0, 0.0, -2.0)], [(0.0, 0.0, 0.0)], [(0.1, 0.0, -2.0)], [(0.2, 0.0, 0.0)], [(0.5, 0.0, 0.0)])
    assert law.s[0][0] == pytest.approx(0.1 + 2 * 0.2 ** 1.2)
    assert f[0][0] == pytest.approx(2.382463, rel=1e-6)
    assert f[0][2] == pytest.approx(-36.0)          # z: no error, no reference acceleration -> f(t-L)


def test_tde_acceleration_is_the_second_difference_eq_15():
    g = PidGains(mbar=(1.0, 1.0, 1.0), kp=(0.0,) * 3, ki=(0.0,) * 3, kd=(0.0,) * 3)
    law = TdePid([g], 0.02, hover_force=[(0.0, 0.0, 0.0)])
    ps = [(0.0, 0.0, 0.0), (0.01, 0.0, 0.0), (0.03, 0.0, 0.0)]   # second difference 0.01 / 0.02^2 = 25
    for p in ps:
        f = law.update([p], [(0.0, 0.0, 0.0)], [p], [(0.0, 0.0, 0.0)], [(0.0, 0.0, 0.0)])
        law.applied(f)
    assert f[0][0] == pytest.approx(-25.0)         # f = f(t-L) - mbar p''(t-L) = 0 - 25


def test_force_to_attitude_eq_21_in_ned():
    m, g = 3.75, 9.81
    assert force_to_attitude((0.0, 0.0, -m * g), 0.0) == pytest.approx((0.0, 0.0, m * g))
    roll, pitch, f = force_to_attitude((5.0, 0.0, -m * g), 0.0)      # push north: nose down
    assert roll == pytest.approx(0.0) and pitch == pytest.approx(-math.atan2(5.0, m * g))
    roll, pitch, f = force_to_attitude((0.0, 5.0, -m * g), 0.0)      # push east: right wing down
    assert roll == pytest.approx(math.asin(5.0 / math.hypot(5.0, m * g))) and pitch == pytest.approx(0.0)


def test_ntsm_gains_refuse_out_of_range_exponents():
    with pytest.raises(ValueError, match="beta"):
        NtsmGains.from_config({"mbar": [1, 1, 1], "alpha": [1, 1, 1], "beta": [2.5, 1.2, 1.2], "gamma": [0.6] * 3,
                               "sigma1": [1] * 3, "sigma2": [1] * 3})


def test_tde_pid_both_forms_by_hand():
    """One vehicle, x axis, first sample (p''(t-L) = 0): e = 0.1, e' = 0.2, p_d'' = 0.5, f(t-L) = 1 N,
    mbar 0.1, kp 2, ki 0.5, kd 0.3, L = 0.02.
    velocity form: 0.1 * (0.5 + 2 * 0.2 + 0.5 * 0.1 + 0.3 * (0.5 - 0)) + 1 = 1.11
    position form: int e = 0.1 * 0.02 = 0.002; 0.1 * (0.5 + 2 * 0.1 + 0.5 * 0.002 + 0.3 * 0.2) + 1 = 1.0761"""
    g = PidGains(mbar=(0.1,) * 3, kp=(2.0,) * 3, ki=(0.5,) * 3, kd=(0.3,) * 3)
    args = ([(0.0, 0.0, 0.0)], [(0.0, 0.0, 0.0)], [(0.1, 0.0, 0.0)], [(0.2, 0.0, 0.0)], [(0.5, 0.0, 0.0)])
    vel = TdePid([g], 0.02, hover_force=[(1.0, 0.0, 0.0)], form="velocity").update(*args)
    pos = TdePid([g], 0.02, hover_force=[(1.0, 0.0, 0.0)], form="position").update(*args)
    assert vel[0][0] == pytest.approx(1.11, rel=1e-12)
    assert pos[0][0] == pytest.approx(1.0761, rel=1e-12)
    with pytest.raises(ValueError, match="velocity or position"):
        TdePid([g], 0.02, form="pd")


def _hold_altitude(form: str, seconds: float = 30.0) -> float:
    """An independent 1-D plant for the test: a 3.75 kg mass under gravity driven by the law's
    force, integrated exactly over each 20 ms period (force held), starting 1 m below the
    reference; Table 2's z gains of vehicle 1 (mbar 0.1, kp 5, ki 2, kd 0).  Returns the final
    |error| in m (inf once it has blown up)."""
    m, g0, L = 3.75, 9.81, 0.02
    gains = PidGains(mbar=(0.1,) * 3, kp=(5.0,) * 3, ki=(2.0,) * 3, kd=(0.0,) * 3)
    law = TdePid([gains], L, hover_force=[(m * g0, 0.0, 0.0)], form=form)
    p, v = 0.0, 0.0
    for k in range(int(seconds / L)):
        f = law.update([(p, 0.0, 0.0)], [(v, 0.0, 0.0)], [(1.0, 0.0, 0.0)], [(0.0, 0.0, 0.0)], [(0.0, 0.0, 0.0)],
                       stamps=[k * L])
        law.applied(f)
        a = f[0][0] / m - g0
        p, v = p + v * L + 0.5 * a * L * L, v + a * L
        if abs(p) > 1e3:
            return math.inf
    return abs(1.0 - p)


def test_table_2_z_gains_need_the_velocity_form():
    """kd = 0 on z: the position form diverges, PX4's velocity form settles on the reference."""
    assert _hold_altitude("position") > 10.0
    assert _hold_altitude("velocity") < 0.01


def test_a_cycle_without_a_usable_sample_holds_the_disturbance_not_the_acceleration():
    """The force sums the estimates, f = mbar (...) + f(t-L) - mbar p''(t-L), so a cycle without a
    new, usable sample must keep the disturbance f(t-L) - mbar p''(t-L) as it was: holding only
    p''(t-L) against a new f(t-L) would count the last estimate again.  x only, mbar 0.16, by hand."""
    g = NtsmGains(mbar=(0.16, 0.16, 0.36), alpha=(2.0,) * 3, beta=(1.2,) * 3, gamma=(0.6,) * 3,
                  sigma1=(0.0,) * 3, sigma2=(0.0,) * 3)           # no reaching law: f = mbar p_d'' + h

    def step(law, x_m, stamp, f_applied):
        zero = [(0.0, 0.0, 0.0)]
        f = law.update([(x_m, 0.0, 0.0)], [(0.0, 0.0, 0.0)], [(x_m, 0.0, 0.0)], zero, [(1.0, 0.0, 0.0)], [stamp])
        law.applied([(f_applied, 0.0, 0.0)])
        return f[0][0]

    held, plain = NtsmDcc([g], 0.02, phi=0.0), NtsmDcc([g], 0.02, phi=0.0)
    held.hold_disturbance_when_no_sample(0.01)
    for law in (held, plain):
        step(law, 0.0, 0.00, 1.0)
        step(law, 0.001, 0.02, 1.0)
        # p'' = 2 ((0.004 - 0.001) / 0.02 - (0.001 - 0) / 0.02) / 0.04 = 5 m/s^2, f(t-L) = 1 N:
        # f = 0.16 * 1 + 1 - 0.16 * 5 = 0.36 N
        assert step(law, 0.004, 0.04, 2.0) == pytest.approx(0.36)
    # no usable sample (NaN stamp), then one 5 ms after the last (under 0.01 s): the disturbance
    # 1 - 0.8 = 0.2 N stays, f = 0.16 + 0.2; without holding it, 2 - 0.8 + 0.16 = 1.36 N
    assert step(held, 0.005, math.nan, 3.0) == pytest.approx(0.36)
    assert step(held, 0.005, 0.045, 3.0) == pytest.approx(0.36)
    assert step(plain, 0.005, math.nan, 3.0) == pytest.approx(1.36)
    # the next usable sample, 20 ms on: p'' over 0.06 / 0.04 / 0.02 = 2 ((0.009 - 0.004) / 0.02
    # - 0.003 / 0.02) / 0.04 = 5 m/s^2 again, against f(t-L) = 3 N: f = 0.16 + 3 - 0.8 = 2.36 N
    assert step(held, 0.009, 0.06, 3.0) == pytest.approx(2.36)
