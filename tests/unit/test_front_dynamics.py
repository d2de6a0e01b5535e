"""The controller's front model built from the gravity groups (paper 003, Eqs. 3, 7, 8) against
the simulator's own rigid-body model — two implementations written independently."""
import math

import pytest

from firmware_py.ident.dynamics import FrontModel
from firmware_py.ident.gravity import true_parameters
from sim_hil.plants import excavator as ex

QS = [(0.22, -0.88, -1.09), (0.6, -1.9, 0.3), (-0.1, -1.3, -2.0)]
QDS = [(0.1, -0.3, 0.5), (-0.2, 0.4, -0.1), (0.0, 0.0, 0.8)]


@pytest.fixture(scope="module")
def both(base_cfg):
    return FrontModel(base_cfg["machine"], true_parameters(base_cfg["machine"])), ex.Params.from_config(base_cfg)


@pytest.mark.parametrize("q", QS)
def test_mass_matrix_matches_the_plant(both, q):
    model, p = both
    (m11, m12, m13, m22, m23, m33), _ = ex.rigid_body(*q, 0.0, 0.0, 0.0, p)
    M = model.mass_matrix(q)
    want = [[m11, m12, m13], [m12, m22, m23], [m13, m23, m33]]
    for r in range(3):
        for c in range(3):
            assert M[r][c] == pytest.approx(want[r][c], rel=1e-9, abs=1e-6)


@pytest.mark.parametrize("q, qd", list(zip(QS, QDS)))
def test_gravity_and_centripetal_terms_match_the_plant(both, q, qd):
    model, p = both
    _, h0 = ex.rigid_body(*q, 0.0, 0.0, 0.0, p)        # gravity alone
    _, h = ex.rigid_body(*q, *qd, p)                    # gravity + Coriolis/centripetal
    g = model.gravity(q)
    c = model.coriolis(q, qd)
    for i in range(3):
        assert g[i] == pytest.approx(h0[i], rel=1e-9, abs=1e-6)
        assert c[i] == pytest.approx(h[i] - h0[i], rel=1e-9, abs=1e-6)


@pytest.mark.parametrize("q, qd", list(zip(QS, QDS)))
def test_newton_euler_equals_the_mass_matrix_and_the_plants_terms(both, q, qd):
    """The recursive form against this model's own M (built from the Jacobians) times a
    joint acceleration, plus the plant's centripetal terms: exact, not by differences."""
    model, p = both
    qdd = (0.7, -1.3, 2.1)
    _, h0 = ex.rigid_body(*q, 0.0, 0.0, 0.0, p)
    _, h = ex.rigid_body(*q, *qd, p)
    M = model.mass_matrix(q)
    got = model.inertial_torques(q, qd, qdd)
    for i in range(3):
        assert got[i] == pytest.approx(sum(M[i][j] * qdd[j] for j in range(3)) + h[i] - h0[i], rel=1e-9, abs=1e-6)


def test_full_inverse_dynamics_is_consistent(both):
    model, p = both
    q, qd, qdd = QS[0], QDS[0], (0.3, -0.2, 0.1)
    (m11, m12, m13, m22, m23, m33), h = ex.rigid_body(*q, *qd, p)
    M = [[m11, m12, m13], [m12, m22, m23], [m13, m23, m33]]
    tau = model.joint_torques(q, qd, qdd)
    for i in range(3):
        assert tau[i] == pytest.approx(sum(M[i][j] * qdd[j] for j in range(3)) + h[i], rel=1e-9)
    assert math.isfinite(sum(tau))
