"""The conventional PID baseline and the load feed-forward, against values worked out by hand
from their defining equations (firmware_py/control/pid.py, load_ff.py)."""
import math

import pytest

from firmware_py.control.load_ff import LoadFeedForward
from firmware_py.control.pid import Pid, PidGains

MACHINE = {"cylinders": {"boom": {"count": 2, "bore_m": 0.12, "rod_m": 0.085},
                         "arm": {"count": 1, "bore_m": 0.14, "rod_m": 0.10},
                         "bucket": {"count": 1, "bore_m": 0.12, "rod_m": 0.085}}}
FF = {"mode": "model", "meter_out_head_max_m2": {"boom": 0.3e-4, "arm": 3.0e-4, "bucket": 2.5e-4},
      "meter_out_rod_max_m2": {"boom": 1.6e-4, "arm": 1.5e-4, "bucket": 2.5e-4},
      "pumps_extending": {"boom": 2, "arm": 1, "bucket": 1}, "pump_q_max_m3_s": 3.83e-3, "orifice_k": 0.0313,
      "tank_pressure_pa": 0.3e6, "area_exponent": 1.5, "gain": {"boom": 1.0, "arm": 1.0, "bucket": 1.0},
      "share_pump2": 0.0,
      "open_centre": {"enabled": False}}


def spool(ff, j, v, force, overlap):
    """One axis's spool through the table path the controller uses (opening_table, spools)."""
    vv, ff_force = [0.0] * 3, [0.0] * 3
    vv[j], ff_force[j] = v, force
    return ff.spools(vv, ff.opening_table([vv], [ff_force])[0], (overlap,) * 3)[j]


def test_pid_step_by_hand():
    p = Pid((PidGains(6.0, 4.0, 0.5),), 0.01)
    u1 = p.update([0.01], [0.2])
    assert u1[0] == pytest.approx(6.0 * 0.01 + 4.0 * 0.0001 + 0.5 * 0.2)
    p.applied([0.0], total=[1.0])              # saturated: the integral holds
    u2 = p.update([0.01], [0.0])
    assert u2[0] == pytest.approx(6.0 * 0.01 + 4.0 * 0.0001)
    p.applied([0.0], total=[0.3])
    u3 = p.update([0.01], [0.0])
    assert u3[0] == pytest.approx(6.0 * 0.01 + 4.0 * 0.0002)


def test_resisting_load_takes_the_pump_map():
    ff = LoadFeedForward(FF, MACHINE)
    a_head_arm = math.pi / 4 * 0.14 ** 2
    # arm in at 0.1 m/s against a load: the pump's share, A v / q_max, whatever the force
    assert ff.opening(1, 0.1, 20e3) == pytest.approx(a_head_arm * 0.1 / 3.83e-3)
    assert ff.opening(1, 0.1, 5e3) == pytest.approx(a_head_arm * 0.1 / 3.83e-3)
    # boom up: both pumps
    a_head_boom = 2 * math.pi / 4 * 0.12 ** 2
    assert ff.opening(0, 0.05, 50e3) == pytest.approx(a_head_boom * 0.05 / (2 * 3.83e-3))


def test_overrunning_load_is_sized_by_the_meter_out_edge():
    ff = LoadFeedForward(FF, MACHINE)
    a_head = 2 * math.pi / 4 * 0.12 ** 2
    # boom down (retracting) while gravity pushes the pistons in with 120 kN: the head side holds
    # p = F / A_head; the head meter-out must pass A_head |v| at that pressure
    F, v = 120e3, -0.03
    p_out = F / a_head
    want = a_head * 0.03 / (0.0313 * 0.3e-4 * math.sqrt(p_out - 0.3e6))
    pump = 2 * math.pi / 4 * (0.12 ** 2 - 0.085 ** 2) * 0.03 / 3.83e-3
    # the link runs at the faster of pump filling and load driving: the smaller opening gives v
    assert ff.opening(0, v, F) == pytest.approx(min(1.0, min(want, pump)))
    # a weak overrunning load (under 1 MPa on the holding side) leaves the pump branch
    assert ff.opening(0, v, 0.5e6 * a_head) == pytest.approx(pump)
    # the bucket's wide head notch: 30 kN pushing it in drives 0.05 m/s through a smaller
    # opening than the pump would need, and that opening is the one
    ah_k, ar_k = math.pi / 4 * 0.12 ** 2, math.pi / 4 * (0.12 ** 2 - 0.085 ** 2)
    out_k = ah_k * 0.05 / (0.0313 * 2.5e-4 * math.sqrt(30e3 / ah_k - 0.3e6))
    assert out_k < ar_k * 0.05 / 3.83e-3
    assert ff.opening(2, -0.05, 30e3) == pytest.approx(out_k)
    # the spool: past the overlap, opening^(1/n), sign of v
    o = ff.opening(0, v, F)
    assert spool(ff, 0, v, F, 0.3) == pytest.approx(-(0.7 * o ** (1 / 1.5)))


def test_without_a_model_only_the_pump_branch_is_known():
    ff = LoadFeedForward(dict(FF, mode="velocity"), MACHINE)
    a_rod = 2 * math.pi / 4 * (0.12 ** 2 - 0.085 ** 2)
    assert ff.opening(0, -0.03, 120e3) == pytest.approx(a_rod * 0.03 / 3.83e-3)
    assert spool(LoadFeedForward(dict(FF, mode="off"), MACHINE), 0, -0.03, 120e3, 0.3) == 0.0
    assert spool(ff, 0, 0.0, 120e3, 0.3) == 0.0


def test_per_axis_gain_scales_the_spool_past_the_overlap():
    ff = LoadFeedForward(dict(FF, mode="velocity", gain={"boom": 2.0, "arm": 0.5, "bucket": 0.0}), MACHINE)
    a_head_boom = 2 * math.pi / 4 * 0.12 ** 2
    o = a_head_boom * 0.05 / (2 * 3.83e-3)            # boom up on both pumps, by hand
    assert spool(ff, 0, 0.05, 0.0, 0.3) == pytest.approx(2.0 * 0.7 * o ** (1 / 1.5))
    a_head_arm = math.pi / 4 * 0.14 ** 2
    assert spool(ff, 1, 0.1, 0.0, 0.25) == pytest.approx(0.5 * 0.75 * (a_head_arm * 0.1 / 3.83e-3) ** (1 / 1.5))
    assert spool(ff, 2, -0.05, 0.0, 0.3) == 0.0


def test_pump2_sharing_credits_boom2_opening_to_the_arm():
    ff = LoadFeedForward(dict(FF, mode="velocity", share_pump2=1.0), MACHINE)
    a_head_boom, a_head_arm = 2 * math.pi / 4 * 0.12 ** 2, math.pi / 4 * 0.14 ** 2
    ov = (0.3, 0.3, 0.3)
    # boom up at 0.05 m/s on both pumps: opening A v / (2 q_max); pump 2 strokes for it as well,
    # and the lightly loaded arm takes that flow, so the arm's own opening shrinks by as much
    o_boom = a_head_boom * 0.05 / (2 * 3.83e-3)
    o_arm = a_head_arm * 0.1 / 3.83e-3 - o_boom
    want_arm = 0.7 * o_arm ** (1 / 1.5)
    got = ff.spools([0.05, 0.1, 0.0], ff.opening_table([[0.05, 0.1, 0.0]], [[0.0] * 3])[0], ov)
    assert got[0] == pytest.approx(0.7 * o_boom ** (1 / 1.5))
    assert got[1] == pytest.approx(want_arm)
    assert got[2] == 0.0
    # boom down: no confluence, nothing is credited
    got = ff.spools([-0.05, 0.1, 0.0], ff.opening_table([[-0.05, 0.1, 0.0]], [[0.0] * 3])[0], ov)
    assert got[1] == pytest.approx(0.7 * (a_head_arm * 0.1 / 3.83e-3) ** (1 / 1.5))
    # the arm's demand smaller than the boom's confluence opening: the arm's feed-forward is zero
    got = ff.spools([0.2, 0.01, 0.0], ff.opening_table([[0.2, 0.01, 0.0]], [[0.0] * 3])[0], ov)
    assert got[1] == 0.0
    # off (share 0): each axis alone
    plain = LoadFeedForward(dict(FF, mode="velocity"), MACHINE)
    assert plain.spools([0.05, 0.1, 0.0], plain.opening_table([[0.05, 0.1, 0.0]], [[0.0] * 3])[0], ov) == [spool(plain, j, v, 0.0, 0.3) for j, v in enumerate((0.05, 0.1, 0.0))]
