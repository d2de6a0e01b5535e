import math

import pytest

from sim_hil.integrators import rk4_step
from sim_hil.plants import excavator as ex


@pytest.fixture(scope="module")
def params(base_cfg):
    return ex.Params.from_config(base_cfg)


def potential(q, p):
    """Gravitational potential energy of the three links, computed independently."""
    l1, l2, _ = p.link_len
    ang = [q[0], q[0] + q[1], q[0] + q[1] + q[2]]
    base = [(0.0, 0.0), (l1 * math.cos(ang[0]), l1 * math.sin(ang[0]))]
    base.append((base[1][0] + l2 * math.cos(ang[1]), base[1][1] + l2 * math.sin(ang[1])))
    v = 0.0
    for i in range(3):
        cx, cy = p.com[i]
        y = base[i][1] + cx * math.sin(ang[i]) + cy * math.cos(ang[i])
        v += p.mass[i] * 9.81 * y
    return v


def kinetic(q, dq, p):
    """Kinetic energy by finite-differencing the centre-of-mass positions (independent of M)."""
    def coms(qq):
        l1, l2, _ = p.link_len
        ang = [qq[0], qq[0] + qq[1], qq[0] + qq[1] + qq[2]]
        base = [(0.0, 0.0), (l1 * math.cos(ang[0]), l1 * math.sin(ang[0]))]
        base.append((base[1][0] + l2 * math.cos(ang[1]), base[1][1] + l2 * math.sin(ang[1])))
        out = []
        for i in range(3):
            cx, cy = p.com[i]
            out.append((base[i][0] + cx * math.cos(ang[i]) - cy * math.sin(ang[i]),
                        base[i][1] + cx * math.sin(ang[i]) + cy * math.cos(ang[i])))
        return out
    h = 1e-7
    a = coms([q[i] + h * dq[i] for i in range(3)])
    b = coms([q[i] - h * dq[i] for i in range(3)])
    t = 0.0
    for i in range(3):
        vx, vy = (a[i][0] - b[i][0]) / (2 * h), (a[i][1] - b[i][1]) / (2 * h)
        w = sum(dq[: i + 1])
        t += 0.5 * p.mass[i] * (vx * vx + vy * vy) + 0.5 * p.izz[i] * w * w
    return t


@pytest.mark.parametrize("q", [(0.22, -0.88, -1.09), (0.4, -2.0, 0.2), (-0.3, -1.2, -1.8)])
def test_gravity_and_mass_matrix_against_energies(params, q):
    M, h = ex.rigid_body(*q, 0.0, 0.0, 0.0, params)
    eps = 1e-6
    for j in range(3):
        qp, qm = list(q), list(q)
        qp[j] += eps
        qm[j] -= eps
        g = (potential(qp, params) - potential(qm, params)) / (2 * eps)
        assert h[j] == pytest.approx(g, rel=1e-6)
    full = [[M[0], M[1], M[2]], [M[1], M[3], M[4]], [M[2], M[4], M[5]]]
    for dq in ((1.0, 0.0, 0.0), (0.3, -0.7, 0.5), (0.0, 0.0, 1.0)):
        quad = 0.5 * sum(dq[a] * full[a][b] * dq[b] for a in range(3) for b in range(3))
        assert quad == pytest.approx(kinetic(q, dq, params), rel=1e-6)


def test_machine_holds_still_with_valves_neutral(params):
    q = params.geo.inverse(7.6, -1.95, math.radians(-100.0))
    x = ex.holding_state(q, params)
    for _ in range(2000):  # 1 s
        x = rk4_step(ex.derivatives, x, [0.0] * 6, params, 5e-4)
    tip0 = params.geo.tip(*q)
    tip1 = params.geo.tip(*x[:3])
    assert math.hypot(tip1[0] - tip0[0], tip1[1] - tip0[1]) < 0.005


def test_boom_step_shows_the_start_up_lag(params):
    """Full boom-up command from rest: nothing moves for ~0.1 s (paper: 0.13 s), then it rises."""
    q = params.geo.inverse(7.6, -1.95, math.radians(-100.0))
    x = ex.holding_state(q, params)
    for _ in range(2000):
        x = rk4_step(ex.derivatives, x, [0.0] * 6, params, 5e-4)
    u = [0.6, 0.0, 0.0, 0.0, 0.0, 0.0]
    moved_at = None
    for k in range(1000):
        x = rk4_step(ex.derivatives, x, u, params, 5e-4)
        _, jac = params.geo.cylinders(*x[:3])
        if moved_at is None and jac[0] * x[3] > 0.005:
            moved_at = (k + 1) * 5e-4
    assert moved_at is not None and 0.07 < moved_at < 0.2
    assert x[3] > 0.0   # boom up


def _contact_params(base_cfg, **ground):
    import copy
    cfg = copy.deepcopy(base_cfg)
    cfg["ground"].update({"contact": True, **ground})
    return ex.Params.from_config(cfg)


def _tip_jacobian(p, q, h=1e-7):
    """Finite differences of the forward kinematics (independent of the contact code)."""
    cols = []
    for k in range(3):
        qp, qm = list(q), list(q)
        qp[k] += h
        qm[k] -= h
        a, b = p.geo.tip(*qp), p.geo.tip(*qm)
        cols.append(((a[0] - b[0]) / (2 * h), (a[1] - b[1]) / (2 * h)))
    return cols


def test_soil_pushes_back_in_proportion_to_depth_and_never_pulls(base_cfg):
    p = _contact_params(base_cfg, friction_coeff=0.0, damping_n_s_m=0.0)
    t = base_cfg["trajectory"]
    # the level line's surface is y = start_y; put the teeth 2 cm into it, then 1 cm above it
    q_in = p.geo.inverse(t["start_tip_m"][0] - 1.0, t["start_tip_m"][1] - 0.02, math.radians(-100.0))
    f, tau = ex.contact_force(*q_in, 0.0, 0.0, 0.0, p)
    assert f[0] == pytest.approx(0.0, abs=1e-6)
    assert f[1] == pytest.approx(p.ground_k * 0.02, rel=1e-6)
    jac = _tip_jacobian(p, q_in)
    for k in range(3):   # joint torques are J^T F (virtual work)
        assert tau[k] == pytest.approx(jac[k][0] * f[0] + jac[k][1] * f[1], rel=1e-5, abs=1e-3)
    q_out = p.geo.inverse(t["start_tip_m"][0] - 1.0, t["start_tip_m"][1] + 0.01, math.radians(-100.0))
    assert ex.contact_force(*q_out, 0.0, 0.0, 0.0, p) == ((0.0, 0.0), (0.0, 0.0, 0.0))


def test_soil_friction_opposes_sliding_on_a_slope(base_cfg):
    import copy
    cfg = copy.deepcopy(base_cfg)
    cfg["trajectory"]["incline_deg"] = 30.0
    cfg["ground"].update({"contact": True, "damping_n_s_m": 0.0, "friction_coeff": 0.5, "friction_velocity_m_s": 1e-4})
    p = ex.Params.from_config(cfg)
    a = math.radians(30.0)
    sx, sy = cfg["trajectory"]["start_tip_m"]
    # 1 m along the surface towards the machine, 1 cm deep (along the inward normal)
    x, y = sx - math.cos(a) + 0.01 * math.sin(a), sy - math.sin(a) - 0.01 * math.cos(a)
    q = p.geo.inverse(x, y, math.radians(-100.0))
    jac = _tip_jacobian(p, q)
    dq = (0.0, -0.05, 0.0)      # arm in: the teeth slide towards the machine
    vx = sum(jac[k][0] * dq[k] for k in range(3))
    vy = sum(jac[k][1] * dq[k] for k in range(3))
    f, _ = ex.contact_force(*q, *dq, p)
    n = (-math.sin(a), math.cos(a))
    tg = (n[1], -n[0])
    fn = f[0] * n[0] + f[1] * n[1]
    ft = f[0] * tg[0] + f[1] * tg[1]
    vt = vx * tg[0] + vy * tg[1]
    assert fn == pytest.approx(p.ground_k * 0.01, rel=1e-3)
    assert abs(ft) == pytest.approx(0.5 * fn, rel=1e-3)   # fully sliding: Coulomb
    assert ft * vt < 0                                      # opposes the motion


def test_compiled_stepping_matches_the_plain_python_rk4(params):
    """The simulator integrates in one compiled call (sim_hil/plants/excavator_kernel.rk4); the
    generic Python RK4 of sim_hil/integrators.py over the same right-hand side must give the
    same states: same formula, same operation order, so equal to the last bit."""
    q = params.geo.inverse(7.6, -1.95, math.radians(-100.0))
    x_py = ex.holding_state(q, params)
    x_c = list(x_py)
    for u in ([0.55, 0.0, 0.0, 0.45, 0.0, 0.0], [0.0, 0.5, 0.42, 0.0, 0.0, 0.58]):
        for _ in range(400):                          # 0.2 s per command, 4 substeps a call
            for _ in range(4):
                x_py = rk4_step(ex.derivatives, x_py, u, params, 5e-4)
            x_c = ex.rk4(x_c, u, params, 5e-4, 4)
    assert x_c == x_py
    assert abs(x_c[3]) > 1e-3                          # it moved: not a comparison of two rests


def test_plant_vector_refuses_a_missing_entry():
    from sim_hil.plants import excavator_kernel as k
    fields = {name: [0.0] * n if n > 1 else 0.0 for name, n in k.LAYOUT}
    assert k.pack(fields).shape == (k.N_PARAMS,)
    del fields["beta"]
    with pytest.raises(KeyError, match="beta"):
        k.pack(fields)
