"""The collaborative controller against the two virtual vehicles in lockstep, real MAVLink bytes
in between: the offboard client's sequence (interval request, pre-stream, arm, OFFBOARD, all
acknowledged) brings both vehicles to FLYING, and NTSM + TDE + DCC with the paper's Table 2
gains then keeps both on the circle x = 2cos(0.4t) - 2, y = 2sin(0.4t) at 2 m."""
import math

import pytest

from drivers import aerial_config
from firmware_py.aerial.offboard import FLYING
from rig.aerial import metrics, run
from tests.conftest import ROOT


@pytest.fixture(scope="module")
def cfg():
    return aerial_config.load(ROOT / "config" / "aerial.yaml")


@pytest.fixture(scope="module")
def ntsm(cfg):
    return run(cfg, cfg["controller"], "ntsm", True, duration_s=16.0)


def test_both_vehicles_fly_offboard_through_the_acknowledged_sequence(ntsm):
    assert ntsm["clients"] == [(FLYING, ""), (FLYING, "")]
    for v in ntsm["sim"].vehicles:
        assert v.link.armed and v.link.mode_name == "OFFBOARD" and v.link.counters["rejected_commands"] == 0
        assert v.link.counters["setpoints"] > 700          # 20 ms stream for ~24 s


def test_ntsm_keeps_both_on_the_circle(ntsm, cfg):
    rows = ntsm["rows"]
    assert len(rows) == pytest.approx(16.0 / cfg["controller"]["period_s"], abs=2)
    worst_xy = max(math.hypot(r["p_d"][i][0] - r["p"][i][0], r["p_d"][i][1] - r["p"][i][1]) for r in rows for i in range(2))
    worst_z = max(abs(r["p_d"][i][2] - r["p"][i][2]) for r in rows for i in range(2))
    assert worst_xy < 1.0 and worst_z < 0.15, (worst_xy, worst_z)
    m = metrics(rows, 2, cfg["controller"]["period_s"])
    assert all(math.isfinite(v["IAE"]) and v["IAE"] > 0 for v in m.values())


def test_experiment_command_json(tmp_path):
    import json
    import os
    import subprocess
    import sys
    exe = os.path.join(os.path.dirname(sys.executable), "firmware-py")
    r = subprocess.run([exe, "experiment", "aerial-collaborative", "--experiments", "exp3", "--duration", "8",
                        "--json", "--out", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)["exp3"]
    assert [c["label"] for c in s["configurations"]] == ["NTSM with DCC", "NTSM without DCC"]
    for c in s["configurations"]:
        for k in ("Xe1", "Ye1", "Xe2", "Ye2", "Xs1", "Ys1"):
            assert set(c[k]) == {"IAE", "ITAE", "ISE"} and c[k]["IAE"] > 0
    assert set(s["change_second_vs_first"]) == {"Xs1", "Ys1", "Xs2", "Ys2"}
    assert (tmp_path / "report.md").exists() and (tmp_path / "fig4_exp3.png").exists()


def test_k_overruns_in_a_row_fault_both_vehicles_into_hold_but_isolated_ones_do_not(cfg, monkeypatch):
    """Reliability row 11 on the aerial loop: the service hands each cycle whether the previous
    one overran (drivers/timing.TimingStats).  Every other cycle late for 0.4 s is tolerated;
    from 5 s into the trajectory every cycle is late, and max_overruns_in_row of them in a row
    FAULT both vehicles, each asked to Hold and holding (no failsafe), the law no longer run."""
    from firmware_py.aerial.app import AerialApp
    period, k_max = cfg["controller"]["period_s"], cfg["controller"]["max_overruns_in_row"]
    cycle, seen = AerialApp.cycle, []

    def late(self, t, overrun=False):
        if self.t_exp0 is not None:
            k = round((t - self.t_exp0) / period)          # cycles into the trajectory
            overrun = (100 <= k < 120 and k % 2 == 0) or k >= 250
        seen.append((t, overrun))
        return cycle(self, t, overrun)
    monkeypatch.setattr(AerialApp, "cycle", late)
    r = run(cfg, cfg["controller"], "ntsm", True, duration_s=8.0)
    assert r["clients"] == [("FAULT", f"{k_max} loop overruns in a row")] * 2, r["clients"]
    t_fault = {t for c in r["app"].clients for t, s, _ in c.events if s == "FAULT"}
    assert len(t_fault) == 1                                   # both on the same cycle
    late_from = next(t for t, o in seen if o and t - r["app"].t_exp0 >= 250 * period - 1e-9)
    assert t_fault.pop() == pytest.approx(late_from + (k_max - 1) * period, abs=1e-9)
    # the law ran on through the tolerated ones, up to the FAULT, and not after it
    assert len(r["rows"]) == 250 + k_max - 1, len(r["rows"])
    for v in r["sim"].vehicles:
        assert v.link.mode_name == "HOLD" and v.link.failsafe_log == [], (v.link.mode_name, v.link.failsafe_log)
