"""Gravity identification over the (in-memory) bus: the controller drives the pose sequence and
sees only quantised, noisy resolver angles and noisy pressures; true values from the plant's
configuration (paper 003; issue 4 asks for 3 %)."""
import copy
import math

import pytest

from firmware_py.ident.gravity import NAMES, IdentificationError, identify, true_parameters
from rig.identify import collect_lockstep, estimate as configured_estimate, pose_sequence, samples_from_rows


@pytest.fixture(scope="module")
def rows(base_cfg):
    return collect_lockstep(base_cfg, pose_sequence(base_cfg))


@pytest.fixture(scope="module")
def estimate(base_cfg, rows):
    assert base_cfg["identification"]["creep_drag"]
    return configured_estimate(base_cfg, rows)


def test_large_groups_within_three_percent(base_cfg, estimate):
    truth = true_parameters(base_cfg["machine"])
    for n in ("P1", "P2", "P3"):
        assert abs(estimate.theta[n] - truth[n]) <= 0.03 * abs(truth[n]), (n, estimate.theta[n], truth[n])


def test_every_group_within_three_percent_with_the_creep_drag(base_cfg, rows, estimate):
    """The seal's drag on the hold's leakage creep biases the arm's torque; with the drag
    identified alongside, all six groups land within 3 %, where without it Q2 does not."""
    truth = true_parameters(base_cfg["machine"])
    plain = identify(samples_from_rows(base_cfg, rows), cond_limit=base_cfg["identification"]["cond_limit"])
    assert abs(plain.theta["Q2"] - truth["Q2"]) > 0.03 * truth["Q2"]
    for n in NAMES:
        assert abs(estimate.theta[n] - truth[n]) <= 0.03 * abs(truth[n]), (n, estimate.theta[n], truth[n])
    assert set(estimate.drag_n_s_m) == {"boom", "arm", "bucket"}


def test_every_group_within_its_error_bars(base_cfg, estimate):
    """Every group, the small perpendicular ones (Q) included, agrees with the truth within 4 of
    its standard errors: the error bars the fit reports are honest."""
    truth = true_parameters(base_cfg["machine"])
    for n in NAMES:
        assert abs(estimate.theta[n] - truth[n]) <= 4 * estimate.std_error[n] + 1e-6, \
            (n, estimate.theta[n], truth[n], estimate.std_error[n])


def test_a_pose_outside_the_strokes_is_refused(base_cfg):
    cfg = copy.deepcopy(base_cfg)
    cfg["identification"]["poses_deg"][2] = [70.0, -60.0, -100.0]
    with pytest.raises(IdentificationError, match=r"poses_deg\[2\].*boom cylinder"):
        pose_sequence(cfg)


def test_saturated_pressure_in_a_window_is_refused(base_cfg):
    rows = [(0, (0.3, -1.2, -1.0), (5e6, 2e6, 3e6, 3e6, 61e6, 2e6))]
    with pytest.raises(IdentificationError, match="bucket head.*saturated"):
        samples_from_rows(base_cfg, rows)
    assert math.isfinite(base_cfg["identification"]["pressure_full_scale_pa"])


def test_doubled_seal_friction_doubles_the_identified_creep_drag(base_cfg, estimate):
    """friction_x2 doubles the plant's static friction (which, over its tanh speed, is the drag a
    creeping piston meets): the bucket's identified drag, the best determined (std error ~4 %),
    doubles too; the arm's (std error ~17 %) grows within three of its standard errors."""
    from rig.cells import with_overrides
    cfg = with_overrides(base_cfg, base_cfg["plant_variants"]["friction_x2"])
    doubled = configured_estimate(base_cfg, collect_lockstep(cfg, pose_sequence(base_cfg)))
    ratio = {c: cfg["friction"]["static_n"][c] / base_cfg["friction"]["static_n"][c] for c in ("arm", "bucket")}
    assert doubled.drag_n_s_m["bucket"] / estimate.drag_n_s_m["bucket"] == pytest.approx(ratio["bucket"], rel=0.1)
    expected_arm = ratio["arm"] * estimate.drag_n_s_m["arm"]
    assert abs(doubled.drag_n_s_m["arm"] - expected_arm) < 3 * doubled.drag_std_error["arm"]
