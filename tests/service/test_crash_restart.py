"""kill -9 and what comes after (reliability rows 12-13): the log of a killed process is
finished by its writer with at most ~100 ms missing, and a controller started after an
unclean stop holds every output safe and stays up until an operator stops it."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from drivers.mcap_read import read_mcap
from tests.conftest import CONFIG, wait_until_started
from drivers.children import popen_child

pytestmark = pytest.mark.system
BIN = os.path.dirname(sys.executable)
PORT = 43137


def _wait_complete(directory, pattern, timeout_s=10.0):
    """The newest log matching pattern, once its writer has finished it."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        files = sorted(directory.glob(pattern))
        if files:
            log = read_mcap(str(files[-1]))
            if log.complete and "run_summary" in log.metadata:
                return files[-1], log
        time.sleep(0.1)
    raise AssertionError(f"no finished {pattern} in {directory}")


def _last_log_ns(log):
    return max(t for recs in log.messages.values() for t, _ in recs)


def _kill_9(proc, directory, pattern):
    """SIGKILL proc; its log once the writer has finished it, and the milliseconds missing at its end."""
    t_kill = time.monotonic_ns()
    proc.kill()
    proc.wait(timeout=10)
    _, log = _wait_complete(directory, pattern)
    lost_ms = (t_kill - _last_log_ns(log)) / 1e6
    print(f"log lost by kill -9: {lost_ms:.1f} ms")
    assert lost_ms <= 100.0, lost_ms
    return log


def _start_fw(tmp_path, env):
    sets = ["--set", f"logging.directory={tmp_path}", "--set", f"bus.port={PORT}",
            "--set", "controller.exit_on_done=false"]
    return popen_child([os.path.join(BIN, "firmware-py"), "run", "--config", str(CONFIG), *sets],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def test_kill_9_loses_at_most_a_flush_period_and_the_restart_holds_safe(tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    env = dict(os.environ, RUNTIME_DIRECTORY=str(run_dir))
    sim = popen_child([os.path.join(BIN, "sim-hil"), "excavator", "--config", str(CONFIG),
                            "--set", f"logging.directory={tmp_path}", "--set", f"bus.port={PORT}"],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert sim.stdout.readline().strip() == "READY"
        fw = _start_fw(tmp_path, env)
        wait_until_started(fw)
        time.sleep(2.5)                                   # well into RUN
        assert fw.poll() is None and (run_dir / "running").exists()
        log1 = _kill_9(fw, tmp_path, "*_firmware_*.mcap")
        assert "died" in str(log1.metadata["run_summary"].get("exit", "")), log1.metadata["run_summary"]
        states = [r["name"] for _, r in log1.topic("/ctrl/state")]
        assert "RUN" in states and any(max(r["currents_ma"]) > 0 for _, r in log1.topic("/ctrl/command"))
        assert (run_dir / "running").exists()            # the unclean stop is remembered

        # the restarted controller: FAULT latched from its first cycle, nothing energised, stays up
        fw2 = _start_fw(tmp_path, env)
        wait_until_started(fw2)
        time.sleep(3.0)
        assert fw2.poll() is None, fw2.communicate()
        fw2.send_signal(signal.SIGTERM)                   # the operator's stop
        out, err = fw2.communicate(timeout=20)
        assert fw2.returncode == 0, err
        summary = json.loads(out.strip().splitlines()[-1])
        assert summary["final_state"] == "FAULT" and "unclean stop" in summary["reason"]
        assert summary["fault_bits"] & 64
        assert not (run_dir / "running").exists()        # an operator's stop clears it
        path2 = max(tmp_path.glob("*_firmware_*.mcap"), key=lambda p: p.stat().st_mtime)
        log2 = read_mcap(str(path2))
        cmds = [r for _, r in log2.topic("/ctrl/command")]
        assert len(cmds) > 200
        assert all(max(r["currents_ma"]) == 0.0 and not r["energise"] for r in cmds)
        first = log2.topic("/ctrl/state")[0][1]
        assert first["name"] == "FAULT" and first["cycle"] == 0 and "unclean stop" in first["reason"]
        rep = subprocess.run([os.path.join(BIN, "firmware-py"), "replay", str(path2), "--json"],
                             capture_output=True, text=True, timeout=120)
        r = json.loads(rep.stdout)
        assert r["mismatched_cycles"] == 0 and r["cycles"] == len(cmds)

        # and the simulator killed the same way
        _kill_9(sim, tmp_path, "*_sim_*.mcap")
    finally:
        for p in (sim,):
            if p.poll() is None:
                p.kill()
