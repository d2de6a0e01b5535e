"""The CAN FD message set carries the same information as the classic one: same values, packed
into one 64-byte frame per direction.  In lockstep (no timing differences) the closed loop must
come out bit-identical; at 1 kHz the time-delay estimate over 10 ms keeps the 100 Hz figures."""
import copy

from drivers import excavator_config
from firmware_py.excavator import DONE
from rig.cells import ROOT, with_overrides
from tests.conftest import lockstep_line


def test_fd_set_gives_bit_identical_results_to_the_classic_set(cfg):
    classic = lockstep_line(copy.deepcopy(cfg))
    fd = lockstep_line(with_overrides(cfg, {"bus.fd": True}))
    assert fd["final_state"] == classic["final_state"] == DONE
    assert (fd["max_abs_m"], fd["mean_abs_m"], fd["samples"]) == (classic["max_abs_m"], classic["mean_abs_m"],
                                                                  classic["samples"])


def test_1khz_on_the_fd_set_tracks_as_well_as_100hz(cfg):
    base = lockstep_line(copy.deepcopy(cfg))
    fast_cfg = excavator_config.load(ROOT / "config" / "rig-fd-1khz.yaml")
    fast = lockstep_line(fast_cfg, phase_s=0.0005)
    assert fast["final_state"] == DONE and fast["fault_bits"] == 0
    assert fast["max_abs_m"] < base["max_abs_m"] + 0.01 and fast["mean_abs_m"] < base["mean_abs_m"] + 0.005
    # the same gains with the estimate one 1 ms period back do not work: tde_delay_s earns its place
    one_period = lockstep_line(with_overrides(fast_cfg, {"controller.tde_delay_s": 0.0}), phase_s=0.0005)
    assert one_period["max_abs_m"] > 3 * fast["max_abs_m"]
