"""The paper's aerial Experiment 1 in lockstep (Wu, Wang et al. 2026, Table 3), with the gains of
Table 2 as configured: the TDE-PID baseline in PX4's velocity-loop form
(`controller.pid_form: velocity`, whose gains are PX4's defaults for vehicle 2) and NTSM + TDE +
DCC.  The paper's margins are the reference values; where this build misses them the test is a
strict expected failure, so the suite says so the day it passes."""
import math

import pytest

from drivers import aerial_config
from rig.aerial import change, run_experiments
from tests.conftest import ROOT

AXES = ("Xe1", "Xe2", "Ye1", "Ye2")
# Table 3: NTSM's reductions against TDE-PID; the issue asks for at least the smallest of each
PAPER_MIN_REDUCTION = {"IAE": 0.458, "ITAE": 0.441, "ISE": 0.665}


@pytest.fixture(scope="module")
def exp1():
    cfg = aerial_config.load(ROOT / "config" / "aerial.yaml")
    runs = run_experiments(cfg, names=("exp1",))["exp1"]
    return {r["label"]: r for r in runs}


def test_the_table_2_tde_pid_flies_the_circle(exp1):
    """The position-form PID with Table 2's k_D,z = 0 cannot be stable; PX4's form is, and its
    errors are of the paper's order (Table 3, PID: IAE 304-466 cm s)."""
    pid = exp1["TDE-PID"]
    assert not pid["diverged"] and pid["max_abs_error_cm"] < 100.0, pid["max_abs_error_cm"]
    for k in AXES:
        iae = pid["metrics"][k]["IAE"]
        assert math.isfinite(iae) and 50.0 < iae < 1500.0, (k, iae)


@pytest.mark.xfail(strict=True, reason="with Table 2's reaching gains NTSM settles into a 0.5 Hz horizontal limit cycle "
                                        "of 40-50 cm here (IAE 900-1100 cm s against the PID's 180-450): README, Aerial")
def test_ntsm_beats_tde_pid_by_the_papers_margins(exp1):
    pid, ntsm = exp1["TDE-PID"]["metrics"], exp1["NTSM"]["metrics"]
    for k in AXES:
        for index, least in PAPER_MIN_REDUCTION.items():
            assert -change(pid[k][index], ntsm[k][index]) >= least, (k, index, pid[k][index], ntsm[k][index])


def test_hil_tde_pid_agrees_with_its_lockstep_twin(exp1):
    """Exp. 1's baseline as the two real processes over loopback MAVLink (`--hil`), 40 s on the
    wall clock: IAE within 10 % of the lockstep run on every axis (the issue's bound).  NTSM's
    limit cycle is left out: its IAE moves with where the cycle's phase lands (README)."""
    from rig.aerial_experiment import hil_run
    hil = hil_run(str(ROOT / "config" / "aerial.yaml"), "TDE-PID", "pid", False, False, 40.0)
    assert hil["rc"] == 0, hil
    lock = exp1["TDE-PID"]["metrics"]
    for k in AXES:
        ratio = hil["metrics"][k]["IAE"] / lock[k]["IAE"]
        assert abs(ratio - 1.0) <= 0.10, (k, hil["metrics"][k]["IAE"], lock[k]["IAE"])
