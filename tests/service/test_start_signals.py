"""A stop or a hangup that reaches a node while it starts (seconds of imports, compiled kernels,
log writer and bus before its loop: 5.5 s for the excavator controller on this machine) is acted
on by the loop at its first boundary, as one that comes later is: a clean stop with its summary
and a finished log, or the controller's reload.  Until 2026-12-16 the signal's default action
killed the node there (exit 143 or 129, no summary, no log).  A second one of the same kind during
start-up still kills it, so a node stuck starting never needs SIGKILL.

Each signal is sent the moment /proc/PID/status shows the node catching it, long before its loop
runs; that it came during start-up is read back from what the node reports (stopped at its first
cycle or tick)."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest
from mcap.reader import make_reader

from tests.conftest import ROOT

BIN = os.path.dirname(sys.executable)
EXC, AER = str(ROOT / "config" / "excavator.yaml"), str(ROOT / "config" / "aerial.yaml")
PORTS = ("--set", "link.vehicle_base_port=25240", "--set", "link.client_base_port=25200")


@pytest.fixture
def started():
    """Starts nodes; whatever a failed test left running is killed."""
    procs = []

    def start(argv, tmp_path):
        procs.append(subprocess.Popen([os.path.join(BIN, argv[0]), *argv[1:], "--set", f"logging.directory={tmp_path}"],
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
        return procs[-1]
    yield start
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.communicate(timeout=30)


def _catching(pid: int, signum: int) -> bool:
    with open(f"/proc/{pid}/status") as f:
        caught = next(int(ln.split()[1], 16) for ln in f if ln.startswith("SigCgt:"))
    return bool(caught >> (signum - 1) & 1)


def _children(pid: int) -> list:
    return [c for task in os.listdir(f"/proc/{pid}/task")
            for c in open(f"/proc/{pid}/task/{task}/children").read().split()]


def _signal_when_caught(p, signum: int, timeout_s: float = 10.0) -> None:
    """Send signum once the node catches it, and while it is still starting: it has not yet
    started its MCAP writer process, which every node does seconds before its loop.  (A node that
    caught the signal only from its loop on fails here.)"""
    deadline = time.monotonic() + timeout_s
    while not _catching(p.pid, signum):
        assert p.poll() is None and time.monotonic() < deadline, "the node never caught the signal"
        time.sleep(0.005)
    assert not _children(p.pid), "caught only once the node had started its log writer"
    p.send_signal(signum)


def _summary(out: str) -> dict:
    return json.loads(out.strip().splitlines()[-1])


def _log_is_whole(path: str) -> None:
    """The mcap library reads the file's summary section: the writer finished it."""
    with open(path, "rb") as f:
        assert make_reader(f).get_summary() is not None, path


NODES = {
    "controller": (["firmware-py", "run", "--config", EXC],
                   lambda s: s["transitions"] == [[0, "STOPPING", "SIGTERM received"]]),
    "aerial controller": (["firmware-py", "run", "--config", AER, *PORTS],
                          lambda s: s["stopped_by"] == "SIGTERM" and s["at_stop"] == [["WAIT", ""], ["WAIT", ""]]),
    "simulator": (["sim-hil", "excavator", "--config", EXC],
                  lambda s: s["stopped_by"] == "SIGTERM" and s["sim_time_s"] < 0.05),
    "vehicles": (["sim-hil", "multicopter", "--config", AER, *PORTS],
                 lambda s: s["stopped_by"] == "SIGTERM" and s["sim_time_s"] < 0.05),
}


@pytest.mark.parametrize("node", list(NODES))
def test_a_stop_during_start_up_is_a_clean_stop_at_the_first_cycle(node, tmp_path, started):
    argv, stopped_at_once = NODES[node]
    p = started(argv, tmp_path)
    _signal_when_caught(p, signal.SIGTERM)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 0, err[-2000:]
    s = _summary(out)
    assert stopped_at_once(s), s
    _log_is_whole(s["log"])


def test_a_hangup_during_start_up_stops_the_aerial_controller_cleanly(tmp_path, started):
    p = started(["firmware-py", "run", "--config", AER, *PORTS], tmp_path)
    _signal_when_caught(p, signal.SIGHUP)
    out, err = p.communicate(timeout=60)
    s = _summary(out)
    assert p.returncode == 0 and s["stopped_by"] == "SIGHUP", (p.returncode, err[-2000:])


def test_a_hangup_during_start_up_reloads_the_excavator_controller_once_it_runs(tmp_path, started):
    import threading
    p = started(["firmware-py", "run", "--config", EXC], tmp_path)
    lines = []
    reader = threading.Thread(target=lambda: lines.extend(iter(p.stderr.readline, "")), daemon=True)
    reader.start()
    _signal_when_caught(p, signal.SIGHUP)
    deadline = time.monotonic() + 30
    while not any("configuration reloaded" in ln for ln in lines) and time.monotonic() < deadline:
        assert p.poll() is None, lines
        time.sleep(0.05)
    assert any("configuration reloaded" in ln for ln in lines), lines
    started = next(i for i, ln in enumerate(lines) if "started:" in ln)
    assert started < next(i for i, ln in enumerate(lines) if "configuration reloaded" in ln)
    p.send_signal(signal.SIGTERM)
    out, _ = p.communicate(timeout=60)
    reader.join(timeout=5)
    assert p.returncode == 0 and _summary(out)["final_state"] == "STOPPING", lines


def test_a_second_stop_during_start_up_kills_the_node(tmp_path, started):
    p = started(["firmware-py", "run", "--config", EXC], tmp_path)
    _signal_when_caught(p, signal.SIGTERM)
    time.sleep(0.05)
    # the first was kept and the default action is back for the next one
    assert p.poll() is None and not _catching(p.pid, signal.SIGTERM)
    p.send_signal(signal.SIGTERM)
    out, _ = p.communicate(timeout=30)
    assert p.returncode == -signal.SIGTERM and out == ""
