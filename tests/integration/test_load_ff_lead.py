"""The flow feed-forward's preview (controller.load_ff.lead_s): in a closed-loop lockstep run the
feed-forward of every RUN cycle is the valve map applied to the planned piston speed `lead_s`
later, as recorded by the controller itself in that later cycle."""
import pytest

from firmware_py.control.load_ff import LoadFeedForward
from firmware_py.core import ControllerCore
from rig.cells import with_overrides
from sim_hil.lockstep import run_lockstep
from tests.conftest import DBC


def _diag_run(cfg):
    rows = []

    def make(bus, codec):
        node = ControllerCore(cfg, bus, codec)
        step = node.app.step

        def recording(inp):
            out = step(inp)
            if out.diag and "u_ff" in out.diag:
                rows.append(out.diag)
            return out
        node.app.step = recording
        return node
    run_lockstep(cfg, DBC, make, max_s=4.0)
    return rows


@pytest.mark.parametrize("lead_s", [0.0, 0.1])
def test_feed_forward_reads_the_plan_lead_s_ahead(cfg, lead_s):
    cfg = with_overrides(cfg, {"controller.load_ff.mode": "velocity", "controller.load_ff.lead_s": lead_s})
    rows = _diag_run(cfg)
    c = cfg["controller"]
    ff = LoadFeedForward(c["load_ff"], cfg["machine"])
    deadzone = [c[a]["deadzone"] for a in ("boom", "arm", "bucket")]
    lead = round(lead_s / c["period_s"])
    assert len(rows) > 200 + lead
    moving = 0
    for k in range(len(rows) - lead):
        assert rows[k]["t_run_s"] == pytest.approx(k * c["period_s"])
        later = rows[k + lead]["l_dot_ref_m_s"]
        want = ff.spools(later, ff.opening_table([later], [[0.0] * 3])[0], deadzone)
        assert rows[k]["u_ff"] == pytest.approx(want, abs=1e-12)
        moving += any(abs(w) > 0.05 for w in want)
    assert moving > 100                      # the feed-forward really was driving the valves
    if lead:
        # the preview opens the valves before the plan starts moving
        first_plan = next(k for k, r in enumerate(rows) if any(abs(v) > 0 for v in r["l_dot_ref_m_s"]))
        first_ff = next(k for k, r in enumerate(rows) if any(abs(v) > 0 for v in r["u_ff"]))
        assert first_ff == max(0, first_plan - lead)
