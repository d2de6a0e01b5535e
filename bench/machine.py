"""The machine's own scheduling limit (cyclictest from Debian's rt-tests) and a CPU hog.

cyclictest runs at the loop's period and priority for the loop's duration, under the same load,
in the same bench invocation, so the loop's figures can be read against what this VM allows.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from contextlib import contextmanager
from drivers.children import popen_child


def ensure_rt_tests() -> str:
    """cyclictest, installed idempotently from Debian's rt-tests (root) or a clear error."""
    path = shutil.which("cyclictest")
    if path:
        return path
    if os.geteuid() != 0 or shutil.which("apt-get") is None:
        raise RuntimeError("cyclictest missing: install Debian's rt-tests (apt-get install rt-tests) as root")
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    cmd = ["apt-get", "install", "-y", "-q", "--no-install-recommends", "rt-tests"]
    if subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL).returncode != 0:
        subprocess.run(["apt-get", "update", "-q"], env=env, stdout=subprocess.DEVNULL)
        subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, check=True)
    path = shutil.which("cyclictest")
    if not path:
        raise RuntimeError("rt-tests installed but cyclictest is not on PATH")
    return path


def percentile(sorted_values, q: float) -> float:
    if not sorted_values:
        return float("nan")
    return sorted_values[min(len(sorted_values) - 1, int(q * (len(sorted_values) - 1) + 0.5))]


def _hist_percentile(hist: list, total: int, q: float) -> float:
    target, acc = q * total, 0
    for lat_us, count in hist:
        acc += count
        if acc >= target:
            return float(lat_us)
    return float(hist[-1][0]) if hist else float("nan")


def cyclictest(period_s: float, duration_s: float, priority: int, cpu: int | None = None) -> dict:
    """Wake latency of a SCHED_FIFO thread on a periodic absolute timer (clock_nanosleep)."""
    exe = ensure_rt_tests()
    max_us = 100_000
    cmd = [exe, "-q", "-m", "-t1", f"-p{priority}", f"-i{int(round(period_s * 1e6))}", f"-D{int(duration_s)}",
           f"-h{max_us}"]
    if cpu is not None:
        cmd.append(f"-a{cpu}")
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=duration_s + 60).stdout
    hist = []
    for line in out.splitlines():
        m = re.match(r"^(\d{6})\s+(\d+)", line)
        if m and int(m.group(2)):
            hist.append((int(m.group(1)), int(m.group(2))))
    overflows = sum(int(x) for x in re.findall(r"# Histogram Overflows:\s+(\d+)", out))
    total = sum(c for _, c in hist) + overflows
    mx = re.search(r"# Max Latencies:\s+(\d+)", out)
    late = sum(c for lat, c in hist if lat > period_s * 1e6) + overflows
    return {"samples": total, "p50_us": _hist_percentile(hist, total, 0.5), "p99_us": _hist_percentile(hist, total, 0.99),
            "p999_us": _hist_percentile(hist, total, 0.999), "max_us": float(mx.group(1)) if mx else float("nan"),
            "late_fraction": late / total if total else float("nan")}


@contextmanager
def cpu_hog(cpu: int | None, enabled: bool = True):
    """A busy-looping process (pinned to `cpu`) for the duration of the block, then killed."""
    if not enabled:
        yield None
        return
    p = popen_child([sys.executable, "-c", "while True: pass"])
    if cpu is not None:
        os.sched_setaffinity(p.pid, {cpu})
    time.sleep(0.2)
    try:
        yield p
    finally:
        p.kill()
        p.wait()
