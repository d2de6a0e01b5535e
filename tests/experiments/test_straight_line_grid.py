"""The paper's straight-line experiment grid in lockstep, and its findings (Lee & Chang 2002,
section 4.3): every bound and comparison below is a statement of the paper, checked on our
rig's results (the whole grid runs once per session, 18 cells over the worker processes).

- TDCSA-ISS keeps the bucket within +-4 cm on the three inclines, in free space (Fig. 14) and
  scraping the ground (Fig. 17).
- TDC's error depends strongly on the incline: within +-3 cm at -30 deg but up to +-6 cm at
  +30 deg (Fig. 12), i.e. about twice as large; TDCSA's does not vary greatly.
- TDCSA-PDSS exceeds +-4 cm (Fig. 13) where TDCSA-ISS does not.
- At 0 deg TDCSA-ISS has the smallest DC component of the error (Fig. 16): it fluctuates around
  zero where the other two drift from zero (Fig. 15).
"""
import math

import pytest

from firmware_py.excavator import DONE
from rig.experiment import INCLINES, LAWS, run_grid
from rig.report import welch_psd

BOUND_M = 0.04
# Known gaps of this build (issues 2 and 3; README, Results): the bound is missed in every cell
# (6-8 cm in free space, up to 15 cm scraping the +30 deg slope), and on our plant TDC is worst
# at -30 deg, not at +30 deg.  Strict: the day one of them passes, the suite says so.
GAP_BOUND = "TDCSA-ISS max error 6-15 cm on this plant, not the paper's 4 cm (start-up transient, arm lag)"
GAP_TREND = "on this plant TDC's error is largest at -30 deg, the paper's is largest at +30 deg"


@pytest.fixture(scope="module")
def grid(base_cfg):
    return run_grid(base_cfg, progress=None)


def cell(grid, law, inc, contact=False):
    return next(r for r in grid if r["controller"] == law and r["incline_deg"] == inc and r["contact"] == contact)


def test_the_whole_grid_runs_to_the_end(grid):
    assert len(grid) == len(LAWS) * len(INCLINES) * 2
    for r in grid:
        assert r["final_state"] == DONE, (r["controller"], r["incline_deg"], r["contact"], r["reason"])
        assert len(r["vertical_error_m"]) == 800 and all(math.isfinite(e) for e in r["vertical_error_m"])


@pytest.mark.xfail(strict=True, reason=GAP_BOUND)
@pytest.mark.parametrize("contact", [False, True], ids=["free", "contact"])
@pytest.mark.parametrize("inc", INCLINES)
def test_tdcsa_iss_within_four_centimetres(grid, inc, contact):
    r = cell(grid, "tdcsa_iss", inc, contact)
    assert r["max_abs_vertical_error_m"] <= BOUND_M, r["max_abs_vertical_error_m"]


def test_tdc_depends_strongly_on_the_incline_tdcsa_does_not(grid):
    tdc = {inc: cell(grid, "tdc", inc)["max_abs_vertical_error_m"] for inc in INCLINES}
    iss = {inc: cell(grid, "tdcsa_iss", inc)["max_abs_vertical_error_m"] for inc in INCLINES}
    # paper: TDC spans 3 to 6 cm over the inclines (a 3 cm spread, twice its smallest error)
    assert max(tdc.values()) - min(tdc.values()) > 2 * (max(iss.values()) - min(iss.values())), (tdc, iss)
    assert max(tdc.values()) > 1.5 * min(tdc.values()), tdc


@pytest.mark.xfail(strict=True, reason=GAP_TREND)
def test_tdc_is_worst_on_the_rising_slope(grid):
    tdc = {inc: cell(grid, "tdc", inc)["max_abs_vertical_error_m"] for inc in INCLINES}
    assert tdc[30.0] >= 1.5 * tdc[-30.0], tdc          # paper: 6 cm against 3 cm


def test_tdcsa_pdss_is_worse_than_iss_and_exceeds_the_bound_somewhere(grid):
    pd = max(cell(grid, "tdcsa_pdss", inc)["max_abs_vertical_error_m"] for inc in INCLINES)
    iss = max(cell(grid, "tdcsa_iss", inc)["max_abs_vertical_error_m"] for inc in INCLINES)
    assert pd > BOUND_M and pd > iss, (pd, iss)


def test_iss_has_the_smallest_dc_error_at_zero_incline(grid):
    dc = {}
    for law in LAWS:
        r = cell(grid, law, 0.0)
        f, p = welch_psd(r["vertical_error_m"], 100.0)
        dc[law] = (abs(r["mean_vertical_error_m"]), p[0])
    assert dc["tdcsa_iss"][0] < min(dc["tdc"][0], dc["tdcsa_pdss"][0]), dc
    assert dc["tdcsa_iss"][1] < min(dc["tdc"][1], dc["tdcsa_pdss"][1]), dc
