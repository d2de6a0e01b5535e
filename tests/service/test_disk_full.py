"""Reliability row 21: the log disk fills up mid-run.  Logging degrades and says so (journal
line, STATUS=), the loop is unaffected and the task finishes."""
import json
import os
import socket
import subprocess
import sys

import pytest

from tests.conftest import CONFIG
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
                            "--set", f"logging.directory={tmp_path}", "--set", f"bus.port={PORT}"],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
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
        sim.communicate(timeout=30)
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
