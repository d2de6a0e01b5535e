"""Robustness (issue 3): the named plant variants run with the nominal gains unchanged."""
import json
import os
import subprocess
import sys

import pytest

from firmware_py.excavator import DONE
from rig.experiment import INCLINES, run_grid
from rig.cells import ROOT, with_overrides

@pytest.fixture(scope="module")
def variants(base_cfg):
    return {name: run_grid(base_cfg, laws=("tdcsa_iss",), contacts=(False, True), variant=name, progress=None)
            for name in base_cfg["plant_variants"]}


def test_every_variant_changes_the_plant_not_the_gains(base_cfg):
    for name, ov in base_cfg["plant_variants"].items():
        varied = with_overrides(base_cfg, ov)
        assert varied["controller"] == base_cfg["controller"], name
        assert varied["machine"] != base_cfg["machine"] or varied["hydraulics"] != base_cfg["hydraulics"] \
            or varied["friction"] != base_cfg["friction"], name


def test_every_variant_runs_to_the_end_with_the_nominal_gains(variants):
    assert set(variants) >= {"payload_1500kg", "links_plus_30pct", "friction_x2", "pump_minus_20pct"}
    for name, rows in variants.items():
        assert sorted((r["contact"], r["incline_deg"]) for r in rows) == sorted((c, i) for c in (False, True) for i in INCLINES)
        for r in rows:
            assert r["final_state"] == DONE, (name, r["reason"])


def test_tdcsa_iss_within_four_centimetres_on_every_variant_in_free_space_and_on_the_ground(variants):
    """Every cell of every variant, the bucket in the air and scraping the ground.  The weak pump
    on the ground at +30 degrees was 4.7 cm before the ISS integral stood still while the arm's
    command saturated (firmware_py/control/tdcsa.py)."""
    worst = {(name, contact): max(r["max_abs_vertical_error_m"] for r in rows if r["contact"] == contact)
             for name, rows in variants.items() for contact in (False, True)}
    assert all(v <= 0.04 for v in worst.values()), worst


def test_experiment_command_json_rows(tmp_path):
    exe = os.path.join(os.path.dirname(sys.executable), "firmware-py")
    out = subprocess.run([exe, "experiment", "excavator-straight-line", "--controllers", "tdc", "--inclines", "0",
                          "--contact", "free", "--json", "--no-plots", "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    rows = json.loads(out.stdout)
    assert len(rows) == 1
    r = rows[0]
    for key in ("controller", "incline_deg", "contact", "max_abs_vertical_error_m", "mean_vertical_error_m",
                "rms_vertical_error_m"):
        assert key in r
    assert (r["controller"], r["incline_deg"], r["contact"]) == ("tdc", 0.0, False)
    assert 0.0 < r["rms_vertical_error_m"] <= r["max_abs_vertical_error_m"]
    assert (tmp_path / "report.md").read_text().count("| TDC |") == 1


def test_experiment_command_refuses_an_unknown_variant():
    exe = os.path.join(os.path.dirname(sys.executable), "firmware-py")
    out = subprocess.run([exe, "experiment", "excavator-straight-line", "--plant-variant", "heavy"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "'--plant-variant' = 'heavy'" in out.stderr and "payload_1500kg" in out.stderr


def test_experiment_command_runs_a_named_protocol_and_refuses_an_unknown_one(tmp_path):
    exe = os.path.join(os.path.dirname(sys.executable), "firmware-py")
    out = subprocess.run([exe, "experiment", "excavator-straight-line", "--protocol", "paper_compensators",
                          "--controllers", "tdcsa_iss", "--inclines", "0", "--contact", "free", "--json", "--no-plots",
                          "--out", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    (r,) = json.loads(out.stdout)
    assert r["protocol"] == "paper_compensators" and r["final_state"] == 4, r
    assert "protocol paper_compensators" in (tmp_path / "report.md").read_text().splitlines()[0]
    assert json.loads((tmp_path / "results.json").read_text())["protocol"] == "paper_compensators"
    # the configured controller is another run: the feed-forward changes the error (3.5 against 6.5 cm)
    conf = subprocess.run([exe, "experiment", "excavator-straight-line", "--controllers", "tdcsa_iss", "--inclines", "0",
                           "--contact", "free", "--json", "--no-plots", "--out", str(tmp_path / "c")],
                          capture_output=True, text=True, timeout=120)
    (c,) = json.loads(conf.stdout)
    assert c["protocol"] == "configured" and c["max_abs_vertical_error_m"] < r["max_abs_vertical_error_m"], (c, r)
    bad = subprocess.run([exe, "experiment", "excavator-straight-line", "--protocol", "paper"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "'--protocol' = 'paper'" in bad.stderr and "paper_compensators" in bad.stderr


def test_bad_options_are_refused_by_name_before_anything_runs(tmp_path):
    """Each refused in a second or two with exit 2 and what is allowed; until 2026-12-17 an incline
    out of range broke the process pool with a traceback, a phase of 5 s ran a line that never
    finished, and an unwritable --out was found after the whole identification had run."""
    exe = os.path.join(os.path.dirname(sys.executable), "firmware-py")
    (tmp_path / "file").write_text("")
    cases = [
        (["experiment", "excavator-straight-line", "--inclines", "95", "--controllers", "tdc", "--contact", "free",
          "--out", str(tmp_path / "never")], "'trajectory.incline_deg' = 95.0: expected a number in [-60.0, 60.0]"),
        (["experiment", "excavator-straight-line", "--phase-s", "5", "--out", str(tmp_path / "never")],
         "--phase-s 5: expected seconds in [0, 0.01)"),
        (["experiment", "excavator-compensation", "--machine", "nope", "--out", str(tmp_path / "never")],
         "'--machine' = 'nope'"),
        (["experiment", "aerial-collaborative", "--experiments", "exp9", "--out", str(tmp_path / "never")],
         "'--experiments' = 'exp9': expected a comma list of exp1, exp2, exp3"),
        (["experiment", "excavator-straight-line", "--out", str(tmp_path / "file" / "r")], "'--out'"),
        (["experiment", "excavator-compensation", "--out", str(tmp_path / "file" / "r")], "'--out'"),
        (["experiment", "aerial-collaborative", "--duration", "0"], "'0': expected seconds > 0"),
        (["identify", "--out", str(tmp_path / "file" / "x.yaml")], "'--out'"),
        (["identify", "--recursive", "--plot", str(tmp_path)], "'--plot'"),
    ]
    cases.append((["experiment", "excavator-straight-line", "--inclines", "abc", "--out", str(tmp_path / "never")],
                  "'--inclines' = 'abc': expected a comma list of degrees"))
    # the gain search's own tool: its list options once said Python's "could not convert string"
    tune = [sys.executable, "-m", "rig.tune", "--evals", "1", "--out", str(tmp_path / "never.json")]
    cases += [(tune + ["--inclines", "abc"], "'--inclines' = 'abc': expected a comma list of degrees"),
              (tune + ["--phases", "0.002,x"], "'--phases' = '0.002,x': expected a comma list of seconds"),
              (tune + ["--search", "controller.boom.lam=20:1"], "expected PATH=LO:HI with LO < HI")]
    for args, said in cases:
        cmd = args if args[0] == sys.executable else [exe, *args]
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=60, cwd=ROOT)
        assert out.returncode == 2 and said in out.stderr and "Traceback" not in out.stderr, (args, out.stderr[-600:])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]       # no report folder for a refused run
