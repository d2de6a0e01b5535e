"""popen_child / run_child: a child started by a process that is SIGKILLed is gone soon after,
where a plain Popen child lives on (the control case shows the test can tell them apart)."""
import os
import signal
import subprocess
import sys
import time

import pytest

from drivers.children import popen_child, run_child

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

# the middle process: starts a 60 s sleeper (which prints its own pid), then waits to be killed
_PARENT = """
import subprocess, sys, time
from drivers.children import popen_child, run_child
sleeper = [sys.executable, "-c", "import os, time; print(os.getpid(), flush=True); time.sleep(60)"]
if sys.argv[1] == "run":          # blocks in run_child; the sleeper prints its own pid
    run_child(sleeper)
else:
    start = popen_child if sys.argv[1] == "child" else subprocess.Popen
    start(sleeper)
    time.sleep(60)
"""


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(") ", 1)[1][0] != "Z"   # a zombie has already died
    except FileNotFoundError:
        return False


def _orphan_after_parent_killed(kind: str) -> tuple[int, bool]:
    parent = subprocess.Popen([sys.executable, "-c", _PARENT, kind], cwd=ROOT, stdout=subprocess.PIPE, text=True,
                              env={**os.environ, "PYTHONPATH": ROOT})
    pid = int(parent.stdout.readline())
    assert _alive(pid)
    parent.send_signal(signal.SIGKILL)
    parent.wait(timeout=10)
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and _alive(pid):
        time.sleep(0.05)
    return pid, _alive(pid)


def test_child_dies_with_its_killed_parent():
    _pid, alive = _orphan_after_parent_killed("child")
    assert not alive


def test_run_child_dies_with_its_killed_parent():
    _pid, alive = _orphan_after_parent_killed("run")
    assert not alive


def test_plain_popen_child_outlives_its_killed_parent():
    pid, alive = _orphan_after_parent_killed("plain")
    try:
        assert alive
    finally:
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)


def test_preexec_fn_is_refused():
    for start in (popen_child, run_child):
        with pytest.raises(TypeError, match="preexec_fn"):
            start([sys.executable, "-c", "pass"], preexec_fn=lambda: None)
