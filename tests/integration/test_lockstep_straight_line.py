"""The straight line of Lee & Chang (2002), closed loop in one process (lockstep, no wall clock).

The bound is the paper's: TDCSA-ISS keeps the bucket tip within +-4 cm of the line on the level
task surface (section 4.3.1, Fig. 14).  Error measured on the simulator's ground truth.
"""

from firmware_py.excavator import DONE
from tests.conftest import lockstep_line

PAPER_BOUND_M = 0.04


def test_level_line_within_the_papers_four_centimetres(cfg):
    err = lockstep_line(cfg)
    assert err["final_state"] == DONE and err["fault_bits"] == 0
    assert err["samples"] == 800
    assert err["max_abs_m"] <= PAPER_BOUND_M, err


def test_mean_error_is_centimetre_level_and_the_run_completes(cfg):
    """The loop tracks, ends in DONE without a fault, and the tip stays on average well within
    the expert operator's +-5 cm band the paper quotes (section 4.3.2)."""
    err = lockstep_line(cfg)
    assert err["final_state"] == DONE and err["fault_bits"] == 0
    assert err["mean_abs_m"] <= 0.05, err
