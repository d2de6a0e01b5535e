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
# Known gaps of this build (issue 3; docs/excavator-experiments.md, Results).  All three laws carry the same flow
# feed-forward with its preview and the same pressure damping (beyond the paper); with them TDC no
# longer depends on the incline (4.1 / 3.6 / 4.1 cm) and TDCSA-PDSS stays within the bound too.
# Strict: the day one of them passes, the suite says so.
GAP_PDSS = "with the shared feed-forward and pressure damping TDCSA-PDSS stays within 4 cm as well (3.7 cm)"
GAP_TDC = ("with the shared feed-forward and its preview TDC stays near 4 cm on every incline (4.1 / 3.6 / 4.1 cm "
           "at -30 / 0 / +30 deg): the paper's incline dependence of TDC does not show")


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


@pytest.mark.parametrize("contact", [False, True], ids=["free", "contact"])
@pytest.mark.parametrize("inc", INCLINES)
def test_tdcsa_iss_within_four_centimetres(grid, inc, contact):
    r = cell(grid, "tdcsa_iss", inc, contact)
    assert r["max_abs_vertical_error_m"] <= BOUND_M, r["max_abs_vertical_error_m"]


@pytest.mark.xfail(strict=True, reason=GAP_TDC)
def test_tdc_depends_strongly_on_the_incline_tdcsa_does_not(grid):
    tdc = {inc: cell(grid, "tdc", inc)["max_abs_vertical_error_m"] for inc in INCLINES}
    iss = {inc: cell(grid, "tdcsa_iss", inc)["max_abs_vertical_error_m"] for inc in INCLINES}
    # paper: TDC spans 3 to 6 cm over the inclines (a 3 cm spread, twice its smallest error)
    assert max(tdc.values()) - min(tdc.values()) > 2 * (max(iss.values()) - min(iss.values())), (tdc, iss)
    assert max(tdc.values()) > 1.5 * min(tdc.values()), tdc


@pytest.mark.xfail(strict=True, reason=GAP_TDC)
def test_tdc_is_worst_on_the_rising_slope(grid):
    tdc = {inc: cell(grid, "tdc", inc)["max_abs_vertical_error_m"] for inc in INCLINES}
    assert tdc[30.0] >= 1.5 * tdc[-30.0], tdc          # paper: 6 cm against 3 cm


def _worst(grid, law):
    return max(cell(grid, law, inc)["max_abs_vertical_error_m"] for inc in INCLINES)


def test_tdcsa_pdss_is_worse_than_iss(grid):
    assert _worst(grid, "tdcsa_pdss") > _worst(grid, "tdcsa_iss")


@pytest.mark.xfail(strict=True, reason=GAP_PDSS)
def test_tdcsa_pdss_exceeds_the_bound_somewhere(grid):
    assert _worst(grid, "tdcsa_pdss") > BOUND_M


def test_iss_has_the_smallest_mean_error_at_zero_incline(grid):
    dc = {law: abs(cell(grid, law, 0.0)["mean_vertical_error_m"]) for law in LAWS}
    assert dc["tdcsa_iss"] < min(dc["tdc"], dc["tdcsa_pdss"]), dc


def test_iss_has_the_smallest_dc_bin_of_the_psd_at_zero_incline(grid):
    dc = {law: welch_psd(cell(grid, law, 0.0)["vertical_error_m"], 100.0)[1][0] for law in LAWS}
    assert dc["tdcsa_iss"] < min(dc["tdc"], dc["tdcsa_pdss"]), dc


# The same grid under the paper's protocol (`--protocol paper_compensators`: the three laws with
# only the paper's compensators, no flow feed-forward, gains searched for it).  The paper's
# ordering of the three laws shows there; its bounds do not.
GAP_PAPER_ISS = "without the flow feed-forward TDCSA-ISS reaches 6.6 / 6.5 / 4.8 cm in free space (docs/excavator-experiments.md)"
GAP_PAPER_PSD = ("without the flow feed-forward the lowest Welch bin (0-0.4 Hz) of TDCSA-ISS at 0 deg is 7 % above "
                 "TDCSA-PDSS's, though its mean error is the smallest of the three (+0.72 against +0.94 and +1.62 cm)")
GAP_PAPER_TDC = "without the flow feed-forward TDC is worst at -30 deg (11.7 cm), not at +30 deg (8.2 cm)"


@pytest.fixture(scope="module")
def paper_grid(base_cfg):
    return run_grid(base_cfg, progress=None, protocol="paper_compensators")


def test_the_paper_protocol_runs_the_grid_without_the_flow_feed_forward(paper_grid, base_cfg):
    assert base_cfg["protocols"]["paper_compensators"]["controller.load_ff.mode"] == "off"
    assert len(paper_grid) == 18 and {r["protocol"] for r in paper_grid} == {"paper_compensators"}
    for r in paper_grid:
        assert r["final_state"] == DONE, (r["controller"], r["incline_deg"], r["contact"], r["reason"])


def test_paper_protocol_orders_the_laws_as_the_paper(paper_grid):
    # Figs. 12-14: TDC up to 6 cm, TDCSA-PDSS over 4 cm, TDCSA-ISS within 4 cm: ISS < PDSS < TDC
    assert _worst(paper_grid, "tdcsa_iss") < _worst(paper_grid, "tdcsa_pdss") < _worst(paper_grid, "tdc")
    assert _worst(paper_grid, "tdcsa_pdss") > BOUND_M                # Fig. 13: over +-4 cm


def test_paper_protocol_iss_has_the_smallest_mean_error_at_zero_incline(paper_grid):
    dc = {law: abs(cell(paper_grid, law, 0.0)["mean_vertical_error_m"]) for law in LAWS}
    assert dc["tdcsa_iss"] < min(dc["tdc"], dc["tdcsa_pdss"]), dc


@pytest.mark.xfail(strict=True, reason=GAP_PAPER_PSD)
def test_paper_protocol_iss_has_the_smallest_dc_bin_of_the_psd_at_zero_incline(paper_grid):
    psd = {law: welch_psd(cell(paper_grid, law, 0.0)["vertical_error_m"], 100.0)[1][0] for law in LAWS}
    assert psd["tdcsa_iss"] < min(psd["tdc"], psd["tdcsa_pdss"]), psd


@pytest.mark.xfail(strict=True, reason=GAP_PAPER_ISS)
def test_paper_protocol_iss_within_four_centimetres(paper_grid):
    assert _worst(paper_grid, "tdcsa_iss") <= BOUND_M


@pytest.mark.xfail(strict=True, reason=GAP_PAPER_TDC)
def test_paper_protocol_tdc_is_worst_on_the_rising_slope(paper_grid):
    tdc = {inc: cell(paper_grid, "tdc", inc)["max_abs_vertical_error_m"] for inc in INCLINES}
    assert tdc[30.0] >= 1.5 * tdc[-30.0], tdc
