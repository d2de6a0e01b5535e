"""Gravity identification (paper 003, Eqs. 4-6) against independent computations: the torques
come from finite differences of the links' potential energy, or from the plant's own holding
pressures, never from the identification code."""
import math

import numpy as np
import pytest

from firmware_py.ident.gravity import (NAMES, CylinderAreas, IdentificationError, RecursiveGravity, identify,
                                       joint_torques, regressor, true_parameters)
from sim_hil.plants import excavator as ex

POSES_DEG = [(30, -60, -80), (10, -100, -40), (45, -40, -120), (-5, -120, -10), (20, -80, 20),
             (35, -130, -60), (0, -50, -100), (25, -110, 10)]


def potential(q, machine):
    L = machine["links"]
    names = ("boom", "arm", "bucket")
    ang = [q[0], q[0] + q[1], q[0] + q[1] + q[2]]
    base = [(0.0, 0.0)]
    for i in range(2):
        base.append((base[-1][0] + L[names[i]]["length_m"] * math.cos(ang[i]),
                     base[-1][1] + L[names[i]]["length_m"] * math.sin(ang[i])))
    v = 0.0
    for i, n in enumerate(names):
        cx, cy = L[n]["com_m"]
        v += L[n]["mass_kg"] * 9.81 * (base[i][1] + cx * math.sin(ang[i]) + cy * math.cos(ang[i]))
    return v


def gravity_torque_fd(q, machine, h=1e-6):
    out = []
    for k in range(3):
        qp, qm = list(q), list(q)
        qp[k] += h
        qm[k] -= h
        out.append((potential(qp, machine) - potential(qm, machine)) / (2 * h))
    return out


def poses():
    return [tuple(math.radians(a) for a in p) for p in POSES_DEG]


def test_regressor_times_true_groups_is_the_gravity_torque(base_cfg):
    th = true_parameters(base_cfg["machine"])
    theta = np.array([th[n] for n in NAMES])
    for q in poses():
        assert regressor(*q) @ theta == pytest.approx(gravity_torque_fd(q, base_cfg["machine"]), rel=1e-6)


def test_torques_from_the_plants_holding_pressures(base_cfg):
    """The plant's own static pressures, through the pin geometry's force arms, give the
    gravity torque (Eq. 6)."""
    p = ex.Params.from_config(base_cfg)
    areas = CylinderAreas.from_config(base_cfg["machine"])
    q = p.geo.inverse(7.6, -1.95, math.radians(-100.0))
    x = ex.holding_state(q, p)
    tau = joint_torques(p.geo, areas, q, tuple(x[ex.P0:ex.P0 + 6]))
    assert tau == pytest.approx(gravity_torque_fd(q, base_cfg["machine"]), rel=1e-4)


def test_batch_identification_recovers_the_groups_and_the_bucket(base_cfg):
    m = base_cfg["machine"]
    samples = [(q, gravity_torque_fd(q, m)) for q in poses()]
    est = identify(samples)
    th = true_parameters(m)
    for n in NAMES:
        assert est.theta[n] == pytest.approx(th[n], rel=1e-5, abs=1e-3)
    rec = est.recover(m)
    cx, cy = m["links"]["bucket"]["com_m"]
    assert rec["bucket"]["l_m_given_mass"] == pytest.approx(math.hypot(cx, cy), rel=1e-5)
    assert rec["bucket"]["phi_deg"] == pytest.approx(math.degrees(math.atan2(cy, cx)), rel=1e-5)


def test_standard_errors_shrink_with_noise(base_cfg):
    m = base_cfg["machine"]
    rng = np.random.default_rng(3)
    samples = [(q, np.array(gravity_torque_fd(q, m)) + rng.normal(0, 500.0, 3)) for q in poses()]
    est = identify(samples)
    th = true_parameters(m)
    for n in NAMES:   # the true value lies within a few standard errors
        assert abs(est.theta[n] - th[n]) < 5 * est.std_error[n] + 1e-9, (n, est.theta[n], th[n], est.std_error[n])


def test_too_few_poses_are_refused(base_cfg):
    m = base_cfg["machine"]
    with pytest.raises(IdentificationError, match="at least 4"):
        identify([(q, gravity_torque_fd(q, m)) for q in poses()[:2]])


def test_poses_that_do_not_excite_every_group_are_refused_with_the_direction(base_cfg):
    m = base_cfg["machine"]
    # the boom moves while the arm and the bucket keep their absolute attitude: their groups
    # (P2, Q2 against P3, Q3) then enter every equation in the same ratio
    qs = [(math.radians(a), math.radians(-80 - a), math.radians(-60)) for a in (0, 10, 20, 30, 40, 50)]
    with pytest.raises(IdentificationError, match="condition number") as exc:
        identify([(q, gravity_torque_fd(q, m)) for q in qs])
    assert "unidentifiable direction" in str(exc.value)


@pytest.mark.parametrize("bad, what", [(70e6, "saturated"), (0.0, "saturated or dead"), (float("nan"), "not finite")])
def test_bad_pressure_readings_are_refused(base_cfg, bad, what):
    p = ex.Params.from_config(base_cfg)
    areas = CylinderAreas.from_config(base_cfg["machine"])
    q = poses()[0]
    press = [5e6, 2e6, bad, 3e6, 4e6, 2e6]
    with pytest.raises(IdentificationError, match=what):
        joint_torques(p.geo, areas, q, tuple(press))


def test_recursive_estimate_follows_a_payload_change(base_cfg):
    import copy
    m0 = base_cfg["machine"]
    m1 = copy.deepcopy(m0)
    m1["links"]["bucket"]["mass_kg"] = 2020.0
    m1["links"]["bucket"]["com_m"] = [0.7485, 0.3243]
    rls = RecursiveGravity(forgetting=0.99)
    # slow sweep at 100 Hz: every joint moving sinusoidally, 20 s before and 10 s after the change
    def q_at(t):
        return (0.3 + 0.25 * math.sin(0.31 * t), -1.4 + 0.5 * math.sin(0.23 * t + 1.0), -0.9 + 0.8 * math.sin(0.37 * t + 2.0))
    for k in range(2000):
        q = q_at(k * 0.01)
        rls.update(q, gravity_torque_fd(q, m0))
    before = true_parameters(m0)
    assert rls.theta[4] == pytest.approx(before["P3"], rel=0.01)
    after = true_parameters(m1)
    for k in range(2000, 3000):
        q = q_at(k * 0.01)
        est = rls.update(q, gravity_torque_fd(q, m1))
    for n in NAMES:
        assert est[n] == pytest.approx(after[n], rel=0.03), n


def _creeping_samples(machine, drag_n_s_m):
    """Torques the cylinders show while each piston creeps at a known speed under a seal drag
    c v (N): the oil carries gravity's share plus the drag, tau = tau_g + c v E.  Force arms
    from the pin geometry, creep speeds varied by pose (0.02-0.2 mm/s, either sign)."""
    from drivers.geometry import FrontGeometry
    geo = FrontGeometry.from_config(machine)
    rng = np.random.default_rng(11)
    out = []
    for q in poses():
        _, arm = geo.piston_displacements(*q)
        v = rng.uniform(0.2e-4, 2e-4, 3) * rng.choice((-1.0, 1.0), 3)
        tau = [g + drag_n_s_m[j] * v[j] * arm[j] for j, g in enumerate(gravity_torque_fd(q, machine))]
        out.append((q, tau, tuple(arm[j] * v[j] for j in range(3))))
    return out


def test_creep_drag_is_identified_with_the_groups(base_cfg):
    m = base_cfg["machine"]
    drag = (2.0e6, 2.5e6, 1.5e6)
    samples = _creeping_samples(m, drag)
    th = true_parameters(m)
    plain = identify([(q, t) for q, t, _ in samples])
    assert max(abs(plain.theta[n] - th[n]) / th[n] for n in NAMES) > 0.03     # the drag biases the plain fit
    est = identify(samples, creep_drag=True)
    for n in NAMES:
        assert est.theta[n] == pytest.approx(th[n], rel=1e-6)
    assert [est.drag_n_s_m[c] for c in ("boom", "arm", "bucket")] == pytest.approx(drag, rel=1e-6)


def test_creep_drag_needs_the_creep_and_skips_a_cylinder_that_never_creeps(base_cfg):
    m = base_cfg["machine"]
    with pytest.raises(IdentificationError, match="creep"):
        identify([(q, gravity_torque_fd(q, m)) for q in poses()], creep_drag=True)
    still = [(q, gravity_torque_fd(q, m), (0.0, 0.0, 0.0)) for q in poses()]
    est = identify(still, creep_drag=True)
    assert est.drag_n_s_m == {}
    assert est.theta["P1"] == pytest.approx(true_parameters(m)["P1"], rel=1e-6)
