"""Reliability row 21: the log disk fills up mid-run.  Logging degrades and says so (journal
line, STATUS=), the loop is unaffected and the task finishes: the excavator controller and its
simulator, and the aerial controller and the virtual vehicles."""
import json
import os
import signal
import socket
import subprocess
import sys

import pytest

from tests.conftest import CONFIG, ROOT
from drivers.children import popen_child, run_child

pytestmark = pytest.mark.system
BIN = os.path.dirname(sys.executable)
PORT = 43139


@pytest.fixture
def small_disk(tmp_path):
    """A 96 KiB tmpfs: room for the file's start, not for a run."""
    if os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root")
    d = tmp_path / "full"
    d.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=96k", "tmpfs", str(d)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    yield d
    subprocess.run(["umount", "-l", str(d)])


def test_disk_full_degrades_logging_and_control_goes_on(tmp_path, small_disk):
    notify = str(tmp_path / "notify")
    rx = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    rx.bind(notify)
    rx.settimeout(0.2)
    sim = popen_child([os.path.join(BIN, "sim-hil"), "excavator", "--config", str(CONFIG),
                       "--set", f"logging.directory={small_disk}", "--set", f"bus.port={PORT}"],
                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert sim.stdout.readline().strip() == "READY"
        fw = run_child([os.path.join(BIN, "firmware-py"), "run", "--config", str(CONFIG),
                             "--set", f"logging.directory={small_disk}", "--set", f"bus.port={PORT}",
                             # a stall of the simulator on this VM (tens of ms, bench/soak.py) must not
                             # end the run before the disk-full handling is seen: that is another test
                             "--set", "controller.sensor_timeout_cycles=50"],
                            capture_output=True, text=True, timeout=120, env=dict(os.environ, NOTIFY_SOCKET=notify))
    finally:
        sim.terminate()
        _, sim_err = sim.communicate(timeout=30)
    statuses = []
    while True:
        try:
            statuses.append(rx.recv(4096).decode())
        except socket.timeout:
            break
    rx.close()
    summary = json.loads(fw.stdout.strip().splitlines()[-1])
    assert fw.returncode == 0 and summary["final_state"] == "DONE", fw.stderr[-2000:]
    # the loop is unaffected: it finished (no overrun FAULT) and its own work per cycle stayed
    # small.  A write that blocked on the full disk would show in every cycle, so the median
    # judges it; the tail (p99, a lone overrun) is this VM's stalls, which happen without a full
    # disk too (bench/soak.py) and belong to the benchmarks, not to this test
    assert summary["timing"]["compute_us"]["p50"] < 1000.0, summary["timing"]
    assert "No space left on device" in summary["log_records"]["writer_error"]
    degraded = [ln for ln in fw.stderr.splitlines() if "MCAP log degraded" in ln]
    assert len(degraded) == 1 and degraded[0].startswith("<3>"), fw.stderr[-2000:]
    assert any("LOG DEGRADED" in m for m in statuses)
    sim_degraded = [ln for ln in sim_err.splitlines() if "MCAP log degraded" in ln]
    assert len(sim_degraded) == 1 and "No space left on device" in sim_degraded[0], sim_err[-2000:]


def test_disk_full_under_a_flight_degrades_both_logs_and_the_flight_goes_on(small_disk):
    """Both aerial processes log to the full disk: each says so once, the vehicles fly the
    4 s to the end, and the controller's summary (kept in memory) still has its figures."""
    from tests.aerial.conftest import vehicles
    vport, cport = 24980, 24940
    with vehicles(small_disk, vport, cport, 60, stderr=subprocess.PIPE) as sim:
        fw = run_child([os.path.join(BIN, "firmware-py"), "run", "--config", os.path.join(ROOT, "config", "aerial.yaml"),
                        "--set", f"link.vehicle_base_port={vport}", "--set", f"link.client_base_port={cport}",
                        "--set", f"logging.directory={small_disk}", "--duration", "4"],
                       capture_output=True, text=True, timeout=120)
        sim.send_signal(signal.SIGTERM)
        _, sim_err = sim.communicate(timeout=30)
    assert fw.returncode == 0, fw.stderr[-2000:]
    summary = json.loads(fw.stdout.strip().splitlines()[-1])
    assert summary["at_stop"] == [["FLYING", ""], ["FLYING", ""]] and summary["experiment_s"] >= 3.9, summary["at_stop"]
    assert summary["metrics"]["Xe1"]["IAE"] > 0 and "No space left on device" in summary["log_records"]["writer_error"]
    for err in (fw.stderr, sim_err):
        degraded = [ln for ln in err.splitlines() if "MCAP log degraded" in ln]
        assert len(degraded) == 1 and degraded[0].startswith("<3>"), err[-2000:]
