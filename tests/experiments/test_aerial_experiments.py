"""The paper's aerial experiments in lockstep (Wu, Wang et al. 2026, Tables 3-4), with the gains
of Table 2 as configured: the TDE-PID baseline in PX4's velocity-loop form
(`controller.pid_form: velocity`, whose gains are PX4's defaults for vehicle 2) and NTSM + TDE +
DCC, on the virtual vehicles of config/aerial.yaml (attitude gains MC_ROLL_P / MC_PITCH_P = 12,
an assumption: docs/aerial.md).  The paper's figures are the reference values; where this build misses
one the test is a strict expected failure, so the suite says so the day it passes."""
import math

import pytest

from drivers import aerial_config
from rig.aerial import change, run_experiments
from tests.conftest import ROOT

AXES = ("Xe1", "Xe2", "Ye1", "Ye2")
# Table 3: NTSM's reductions against TDE-PID; the issue asks for at least the smallest of each
PAPER_MIN_REDUCTION = {"IAE": 0.458, "ITAE": 0.441, "ISE": 0.665}
PAPER_MAX_SWING_RISE = 0.183       # Exp. 2: the arm's swing raises NTSM's IAE by at most 18.3 %
SEEDS = 5


@pytest.fixture(scope="module")
def runs():
    cfg = aerial_config.load(ROOT / "config" / "aerial.yaml")
    # five simulator seeds (gusts and navigation errors); each figure is the mean over them
    return {n: {r["label"]: r for r in rs} for n, rs in run_experiments(cfg, seeds=SEEDS).items()}


def test_the_table_2_tde_pid_flies_the_circle(runs):
    """The position-form PID with Table 2's k_D,z = 0 cannot be stable; PX4's form is, and its
    errors are of the paper's order (Table 3, PID: IAE 304-466 cm s)."""
    pid = runs["exp1"]["TDE-PID"]
    assert not pid["diverged"] and pid["max_abs_error_cm"] < 100.0, pid["max_abs_error_cm"]
    for k in AXES:
        iae = pid["metrics"][k]["IAE"]
        assert math.isfinite(iae) and 50.0 < iae < 1500.0, (k, iae)


def test_ntsm_beats_tde_pid_by_the_papers_margins(runs):
    """Exp. 1: IAE, ITAE and ISE reduced by at least Table 3's smallest reductions on every axis
    (means over the seeds; one seed alone can miss on one axis: docs/aerial.md)."""
    pid, ntsm = runs["exp1"]["TDE-PID"]["metrics"], runs["exp1"]["NTSM"]["metrics"]
    for k in AXES:
        for index, least in PAPER_MIN_REDUCTION.items():
            assert -change(pid[k][index], ntsm[k][index]) >= least, (k, index, pid[k][index], ntsm[k][index])


def test_removing_the_deviation_coupling_raises_the_synchronisation_error(runs):
    """Exp. 3 (Table 4): without DCC the synchronisation IAE rises, in X (paper +22.7 %) and Y (+5 %)."""
    dcc, no = runs["exp3"]["NTSM with DCC"]["metrics"], runs["exp3"]["NTSM without DCC"]["metrics"]
    for k in ("Xs1", "Ys1"):
        assert no[k]["IAE"] > 1.05 * dcc[k]["IAE"], (k, dcc[k]["IAE"], no[k]["IAE"])


@pytest.mark.xfail(strict=True, reason="the assumed arm swing (0.35 kg, +-15 cm in x at 0.5 Hz) tilts the platform "
                                        "and raises NTSM's IAE in x 3-5 fold here; y is unaffected (docs/aerial.md)")
def test_the_arm_swing_raises_ntsm_iae_by_at_most_the_papers_18_percent(runs):
    still, swing = runs["exp2"]["NTSM, arm still"]["metrics"], runs["exp2"]["NTSM, arm swinging"]["metrics"]
    for k in AXES:
        assert change(still[k]["IAE"], swing[k]["IAE"]) <= PAPER_MAX_SWING_RISE, (k, still[k]["IAE"], swing[k]["IAE"])


@pytest.mark.parametrize("label,law,dcc", [("TDE-PID", "pid", False), ("NTSM", "ntsm", True)])
def test_hil_exp1_agrees_with_its_lockstep_twin(label, law, dcc, tmp_path):
    """Exp. 1 as the two real processes over loopback MAVLink (`--hil`), 40 s on the wall clock,
    against its lockstep twin: the same seed (the same gusts and sensor errors; the trajectory
    starts on the vehicle's clock), averaged over what the real loop's timing leaves open (every
    phase of its cycle against the vehicles' ticks, 0 or 1 tick until a setpoint is used).  The
    total IAE of the four axes agrees within 10 % (the issue's bound).  Single axes of NTSM spread
    by up to 30 % between those lockstep runs themselves (the one real run is one of those
    timings), so each axis is held to that: 20 % failed once in a clean run, Xe2 0.79x with the
    total within 10 % (2026-12-15)."""
    from rig.aerial import lockstep_twin
    from rig.aerial_experiment import hil_run
    hil = hil_run(str(ROOT / "config" / "aerial.yaml"), label, law, dcc, False, 40.0,
                  extra_sets=(f"logging.directory={tmp_path}",))     # not into the checkout's logs/
    assert hil["rc"] == 0, hil
    assert sorted(p.name.split("_")[1] for p in tmp_path.glob("*.mcap")) == ["aerial", "multicopter"]
    lock = lockstep_twin(aerial_config.load(ROOT / "config" / "aerial.yaml"), law, dcc)["metrics"]
    total_hil, total_lock = (sum(m[k]["IAE"] for k in AXES) for m in (hil["metrics"], lock))
    # what the real run's timing and links did, so that a miss says whether the machine stalled it
    seen = {k: hil.get(k) for k in ("loop_gaps", "timing", "rx_seq_lost", "rx_queue_dropped", "rx_dropped")}
    seen["sim_timing"] = (hil["sim"] or {}).get("timing")
    per_axis = {k: (round(hil["metrics"][k]["IAE"], 1), round(lock[k]["IAE"], 1)) for k in AXES}
    assert abs(total_hil / total_lock - 1.0) <= 0.10, (total_hil, total_lock, per_axis, seen)
    for k in AXES:
        assert abs(hil["metrics"][k]["IAE"] / lock[k]["IAE"] - 1.0) <= 0.30, (k, per_axis, seen)
