"""Issue 4 over the bus: `firmware-py identify --hil` as two real processes on udp_multicast
(sim-hil excavator, firmware-py run flying trajectory.task), the identification computed from
what the controller logged.  True values come from the plant's configuration."""
import os
import re

import pytest

from firmware_py.ident.gravity import NAMES, IdentificationError, true_parameters
from rig.cells import with_overrides
from rig.identify import (collect_hil, collect_lockstep, estimate, payload_truth, pose_sequence,
                          track_payload_hil)
from tests.conftest import CONFIG
from tests.machine_stall import fault_was_a_machine_stall

pytestmark = pytest.mark.system
PORT = 43125          # the tests' own multicast port: a `make run` meanwhile is not heard


def _twice(fn):
    """One retry when the controller faulted because the machine stalled a process; these tests
    are about the identification, and the loop's timing has its own tests and benchmarks.
    Anything else fails at once."""
    try:
        return fn()
    except IdentificationError as exc:
        logs = re.search(r"\((.*)\); logs (\S+\.mcap) (\S+\.mcap)$", str(exc))
        if not (logs and fault_was_a_machine_stall(*logs.groups())):
            raise
        return fn()


@pytest.fixture(scope="module")
def hil_poses(base_cfg, tmp_path_factory):
    """The pose sequence over the bus: (rows, the folder with both processes' logs)."""
    logs = tmp_path_factory.mktemp("identify_hil")
    sets = [f"logging.directory={logs}", f"bus.port={PORT}"]
    return _twice(lambda: collect_hil(str(CONFIG), base_cfg, pose_sequence(base_cfg), sets=sets)), logs


@pytest.fixture(scope="module")
def hil_estimate(base_cfg, hil_poses):
    return estimate(base_cfg, hil_poses[0])


def test_the_report_reads_a_log_with_valves_neutral_holds(hil_poses, tmp_path):
    """The identification run's log has cycles that only say `neutral` (the holds); the report
    plots the others and says how the run ended."""
    from firmware_py.report import write_report
    fw_log = max(hil_poses[1].glob("*_firmware_*.mcap"))
    r = write_report(str(fw_log), str(tmp_path))
    assert "joints_reference_vs_actual.png" in [os.path.basename(f) for f in r["figures"]]
    assert "final state: DONE" in (tmp_path / "report.md").read_text()


def test_static_identification_over_the_bus(base_cfg, hil_estimate):
    truth = true_parameters(base_cfg["machine"])
    assert hil_estimate.poses == len(base_cfg["identification"]["poses_deg"])
    for n in ("P1", "P2", "P3", "Q3"):
        assert abs(hil_estimate.theta[n] - truth[n]) <= 0.03 * abs(truth[n]), n
    # Q1 and Q2 scatter more over the bus than in lockstep (0.02-5.3 % on Q2 over three runs);
    # each within four of its standard errors
    for n in NAMES:
        assert abs(hil_estimate.theta[n] - truth[n]) <= 4 * hil_estimate.std_error[n], n


def test_payload_tracked_over_the_bus(base_cfg, tmp_path_factory):
    """The simulator loads the bucket 12 s after the controller's heartbeat says RUN; the
    controller's online tracker (/ctrl/payload in its log) has to follow: the mass and the large
    groups within 3 % from 5 s after the change, every group from 10 s."""
    groups0 = estimate(base_cfg, collect_lockstep(base_cfg, pose_sequence(base_cfg))).theta
    logs = tmp_path_factory.mktemp("payload_hil")
    rc = base_cfg["identification"]["recursive"]
    run = _twice(lambda: track_payload_hil(str(CONFIG), base_cfg, groups0, rc["change_variant"], rc["change_at_s"],
                                           sets=[f"logging.directory={logs}", f"bus.port={PORT}"]))
    ev = run["change_event"]
    assert ev["variant"] == "payload_1500kg"
    assert rc["change_at_s"] <= ev["after_run_s"] <= rc["change_at_s"] + 0.2   # heartbeat every 100 ms
    t_ch = run["changed_at_s"]
    assert abs(t_ch - rc["change_at_s"]) < 0.3
    truth = true_parameters(with_overrides(base_cfg, base_cfg["plant_variants"]["payload_1500kg"])["machine"])
    loaded = payload_truth(base_cfg, base_cfg["plant_variants"]["payload_1500kg"])["mass_kg"]
    late = [h for h in run["history"] if h[0] >= t_ch + 5.0]
    assert late
    for t, groups, mass in late:
        assert abs(mass - loaded) <= 0.03 * loaded, (t, mass)
        for n in ("P1", "P2"):
            assert abs(groups[n] - truth[n]) <= 0.03 * truth[n], (t, n)
    # the bound: every group within 3 % of the loaded plant 10 s after the change, and
    # staying there to the end of the motion
    settled = [h for h in run["history"] if h[0] >= t_ch + 10.0]
    assert settled
    for t, groups, mass in settled:
        for n in NAMES:
            assert abs(groups[n] - truth[n]) <= 0.03 * abs(truth[n]), (t, n, groups[n], truth[n])
    assert run["final"]["rejected"] == 0
    assert run["final"]["resets"] >= 1
