import copy
from pathlib import Path

import pytest

from drivers import excavator_config

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config" / "excavator.yaml"
DBC = ROOT / "config" / "excavator.dbc"


def lockstep_line(cfg, phase_s=0.005):
    """Closed-loop straight line in lockstep: the rig's cell runner (errors on ground truth over
    the RUN window)."""
    from rig.cells import run_cell
    return run_cell(cfg, phase_s=phase_s)


@pytest.fixture(scope="session")
def base_cfg():
    return excavator_config.load(CONFIG)


@pytest.fixture
def cfg(base_cfg):
    return copy.deepcopy(base_cfg)


def wait_until_started(proc, timeout_s: float = 60.0) -> str:
    """Block until a `firmware-py run` child logs its "started:" line on stderr (its loop is about
    to run: configuration read, bus open, compiled step loaded) and return the line.  Start-up
    time varies with the machine's load (0.7-1.7 s with numba), so tests wait on this rather than
    a fixed sleep.  Reads stderr from a helper thread that stops at that line, so the caller may
    communicate() afterwards."""
    import queue
    import threading
    lines: queue.Queue = queue.Queue()

    def read():
        for line in proc.stderr:
            lines.put(line)
            if "started:" in line:
                return
        lines.put(None)                      # EOF: the process ended first
    threading.Thread(target=read, daemon=True).start()
    import time
    deadline = time.monotonic() + timeout_s
    seen = []
    while True:
        try:
            line = lines.get(timeout=max(0.0, deadline - time.monotonic()))
        except queue.Empty:
            raise AssertionError(f"firmware-py did not start within {timeout_s} s; stderr so far: {seen}") from None
        if line is None:
            raise AssertionError(f"firmware-py exited before it started (rc {proc.poll()}); stderr: {seen}")
        seen.append(line.rstrip())
        if "started:" in line:
            return line
