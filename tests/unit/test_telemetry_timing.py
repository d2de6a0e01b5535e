"""The offboard client's view of when each LOCAL_POSITION_NED was measured: the vehicle's clock
mapped to ours (the smallest arrival - stamp), the sample's age at the loop's cycle, and the state
extrapolated over that age; and the virtual vehicle's stamps, which must name the time of the
state they carry.  Reference values by hand."""
import pytest
from pymavlink.dialects.v20 import common as mav

from firmware_py.aerial.offboard import OffboardClient
from sim_hil.multicopter.sim import MulticopterSim
from drivers import aerial_config
from tests.conftest import ROOT


def _sample(stamp_ms, p, v, sysid=1):
    """A LOCAL_POSITION_NED as the client receives it: packed by a vehicle, parsed back."""
    tx = mav.MAVLink(None, srcSystem=sysid, srcComponent=1)
    rx = mav.MAVLink(None)
    data = tx.local_position_ned_encode(stamp_ms, *p, *v).pack(tx)
    return rx.parse_buffer(data)[0]


def test_clock_offset_is_the_smallest_arrival_minus_stamp_and_the_state_is_extrapolated():
    c = OffboardClient(1, stale_s=0.2)
    # values a float32 field holds exactly
    c.receive(_sample(1000, (1.0, 2.0, -2.0), (0.5, 0.0, 0.0)), 1.0003)        # 0.3 ms in transit
    c.receive(_sample(1010, (1.25, 2.0, -2.0), (0.625, -0.125, 0.0)), 1.0102)  # 0.2 ms: the smaller
    assert c.clock_offset == pytest.approx(0.0002, abs=1e-12)
    p, v, age = c.state_at(1.0152)
    # age = 1.0152 - (1.010 + 0.0002) = 5 ms; a = dv / 10 ms = (12.5, -12.5, 0) m/s^2
    assert age == pytest.approx(0.005, abs=1e-12)
    assert p == pytest.approx((1.25 + 0.625 * 0.005 + 0.5 * 12.5 * 0.005 ** 2,
                               2.0 - 0.125 * 0.005 - 0.5 * 12.5 * 0.005 ** 2, -2.0), abs=1e-9)
    assert v == pytest.approx((0.625 + 12.5 * 0.005, -0.125 - 12.5 * 0.005, 0.0), abs=1e-9)


def test_a_fresh_sample_is_used_as_it_is_and_a_stale_one_is_extrapolated_no_further_than_stale_s():
    c = OffboardClient(1, stale_s=0.05)
    c.receive(_sample(2000, (0.0, 0.0, -2.0), (1.0, 0.0, 0.0)), 2.0)
    assert c.state_at(2.0) == ((0.0, 0.0, -2.0), (1.0, 0.0, 0.0), 0.0)
    c.receive(_sample(2010, (0.01, 0.0, -2.0), (1.0, 0.0, 0.0)), 2.010)
    p, v, age = c.state_at(3.0)                  # a second later: clamped to the 50 ms stale bound
    assert age == pytest.approx(0.05) and p[0] == pytest.approx(0.01 + 0.05)


def test_the_offset_follows_a_clock_that_steps_within_two_seconds():
    """A vehicle that reboots restarts time_boot_ms: the old minimum must not stay forever."""
    c = OffboardClient(1, stale_s=0.2)
    for k in range(100):                          # 1 s at 100 Hz, vehicle clock = ours - 5 s
        t = 10.0 + k * 0.01
        c.receive(_sample(int(round((t - 5.0) * 1000)), (0.0, 0.0, -2.0), (0.0, 0.0, 0.0)), t)
    assert c.clock_offset == pytest.approx(5.0, abs=1e-9)
    for k in range(300):                          # rebooted: vehicle clock = ours - 11 s
        t = 11.0 + k * 0.01
        c.receive(_sample(int(round((t - 11.0) * 1000)) + 1, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0)), t)
    assert c.clock_offset == pytest.approx(11.0 - 0.001, abs=1e-9)


def test_the_virtual_vehicle_stamps_telemetry_with_the_time_of_the_state_it_carries():
    """tick() integrates [t, t + 4 ms]; the LOCAL_POSITION_NED it emits describes the state at
    t + 4 ms and must say so (whole milliseconds, never one early from floating point)."""
    cfg = aerial_config.load(ROOT / "config" / "aerial.yaml")
    sim = MulticopterSim(cfg, signing_timestamp=0)
    stamps = []
    for _ in range(300):
        t_before = sim.t
        for i, msgs in sim.tick():
            for m in msgs:
                if i == 0 and m.get_type() == "LOCAL_POSITION_NED":
                    stamps.append((t_before, m.time_boot_ms))
    assert len(stamps) >= 35                       # PX4's default 30 Hz over 1.2 s
    for t_before, ms in stamps:
        assert ms == round((t_before + sim.period_s) * 1000), (t_before, ms)


def _nav(**over):
    from sim_hil.multicopter.estimator import NavError
    import random
    spec = {"velocity_drift_m_s": 0.0, "velocity_drift_tau_s": 1.0, "position_pull_tau_s": 5.0,
            "position_white_m": 0.0, "velocity_white_m_s": 0.0, **over}
    return NavError(random.Random(11), spec)


def test_navigation_error_zero_is_the_truth_and_white_noise_has_its_sigma():
    n = _nav()
    for _ in range(100):
        n.step(0.004)
        assert n.p == (0.0, 0.0, 0.0) and n.v == (0.0, 0.0, 0.0)
    n = _nav(position_white_m=0.002, velocity_white_m_s=0.01)
    xs, vs = [], []
    for _ in range(20000):
        n.step(0.004)
        xs.append(n.p[0])
        vs.append(n.v[1])
    sd = lambda a: (sum(x * x for x in a) / len(a)) ** 0.5     # noqa: E731 (zero-mean by construction)
    assert sd(xs) == pytest.approx(0.002, rel=0.03) and sd(vs) == pytest.approx(0.01, rel=0.03)


def test_navigation_velocity_drift_is_gauss_markov_with_its_sigma_and_correlation_time():
    """Stationary sigma of the velocity error = sigma_v; its lag-tau autocorrelation = e^-1."""
    n = _nav(velocity_drift_m_s=0.02, velocity_drift_tau_s=0.5)
    dt, vs = 0.004, []
    for _ in range(500):              # settle
        n.step(dt)
    for _ in range(300000):           # 1200 s, 2400 correlation times
        n.step(dt)
        vs.append(n.v[0])
    var = sum(v * v for v in vs) / len(vs)
    lag = int(0.5 / dt)
    rho = sum(vs[i] * vs[i + lag] for i in range(len(vs) - lag)) / (len(vs) - lag) / var
    assert var ** 0.5 == pytest.approx(0.02, rel=0.08)
    assert rho == pytest.approx(2.718281828 ** -1, abs=0.06)
