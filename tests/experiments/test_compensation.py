"""Paper 003's experiment as a command (firmware-py experiment excavator-compensation --json):
its figures are consistent with themselves, the identification meets the issue's 3 %, and the
paper's reductions are held as strict expected failures, so the suite says so the day they pass."""
import json
import os
import subprocess
import sys

import pytest

BIN = os.path.dirname(sys.executable)
PAPER = {"boom_mean_error": 0.6972, "arm_max_error": 0.5844, "bucket_max_error": 0.5105, "tip_max_error": 0.5742}


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("comp")
    r = subprocess.run([os.path.join(BIN, "firmware-py"), "experiment", "excavator-compensation", "--json",
                        "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout), out


def test_the_command_reports_what_the_issue_names(result):
    r, out = result
    for n, v in r["identified"].items():
        assert {"value", "true_value", "rel_error"} <= set(v)
        assert v["rel_error"] == pytest.approx(abs(v["value"] - v["true_value"]) / abs(v["true_value"]))
    assert set(r["reduction"]) == set(PAPER)
    for k in PAPER:          # each reduction is (before - after) / before of the reported figures
        assert r["reduction"][k] == pytest.approx((r["before"][k] - r["after"][k]) / r["before"][k])
    assert len(r["straight_line"]) == 3
    assert (out / "report.md").exists() and (out / "fig7_joint_tracking.png").stat().st_size > 10_000
    assert (out / "fig8_tip_error.png").stat().st_size > 10_000


def test_the_large_gravity_groups_within_three_percent(result):
    r, _ = result
    for n in ("P1", "P2", "P3"):
        assert r["identified"][n]["rel_error"] < 0.03, (n, r["identified"][n])


@pytest.mark.xfail(strict=True, reason="the load feed-forward barely changes the digging errors on this plant "
                                       "(positive-flow pumps set the speed of a resisting load): docs/excavator-experiments.md, Compensation")
def test_reductions_at_least_the_papers(result):
    r, _ = result
    assert all(r["reduction"][k] >= PAPER[k] for k in PAPER), r["reduction"]


@pytest.fixture(scope="module")
def open_centre(tmp_path_factory):
    out = tmp_path_factory.mktemp("comp_oc")
    r = subprocess.run([os.path.join(BIN, "firmware-py"), "experiment", "excavator-compensation", "--json",
                        "--machine", "open_centre", "--no-plots", "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout)


def test_open_centre_machine_reports_both_baselines(open_centre):
    r = open_centre
    assert r["machine"] == "open_centre" and "open-centre valve map at zero load" in r["baseline"]
    for k in PAPER:
        assert r["reduction"][k] == pytest.approx((r["before"][k] - r["after"][k]) / r["before"][k])
        assert r["reduction_vs_pump_map"][k] == pytest.approx((r["before_pump_map"][k] - r["after"][k]) / r["before_pump_map"][k])
    for n in ("P1", "P2", "P3"):
        assert r["identified"][n]["rel_error"] < 0.03, (n, r["identified"][n])


def test_open_centre_reductions_reached(open_centre):
    # with the bypass open, the identified load sets the spool: the boom's mean, the bucket's
    # maximum and the tooth tip's maximum errors fall by at least the paper's figures
    red = open_centre["reduction"]
    for k in ("boom_mean_error", "bucket_max_error", "tip_max_error"):
        assert red[k] >= PAPER[k], (k, red)


@pytest.mark.xfail(strict=True, reason="open-centre machine: the arm's maximum falls 36 % (paper 58.44 %); no "
                                       "baseline of the commissioning grid reaches it: docs/excavator-experiments.md, Compensation")
def test_open_centre_all_four_reductions(open_centre):
    red = open_centre["reduction"]
    assert all(red[k] >= PAPER[k] for k in PAPER), red


def test_open_centre_identified_feed_forward_tightens_the_straight_line(open_centre):
    # on the open-centre machine the identified load, fed forward whole, halves TDCSA-ISS's
    # straight-line error on every incline (measured 0.46-0.51 of it; docs/excavator-experiments.md, Compensation)
    for row in open_centre["straight_line"]:
        assert row["tdcsa_iss_plus_ff_share1"]["max_abs_cm"] < 0.6 * row["tdcsa_iss"]["max_abs_cm"], row
