"""Fixed-rate pacing on CLOCK_MONOTONIC: one epoll wait on the bus socket(s) plus a periodic
timerfd with absolute deadlines (the best-measured strategy on this machine: see
shared/reference/realtime.md).  Python 3.11 has no os.timerfd_*, so it is ctypes.

Shared by the controller loop and the simulator's real-time runner.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import math
import os
import select
import time
from array import array

CLOCK_MONOTONIC = 1
TFD_NONBLOCK = 0o4000
TFD_CLOEXEC = 0o2000000
TFD_TIMER_ABSTIME = 1

_libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [("it_interval", _Timespec), ("it_value", _Timespec)]


_libc.timerfd_create.argtypes = [ctypes.c_int, ctypes.c_int]
_libc.timerfd_settime.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(_Itimerspec),
                                  ctypes.POINTER(_Itimerspec)]


def _ts(ns: int) -> _Timespec:
    return _Timespec(ns // 1_000_000_000, ns % 1_000_000_000)


class PeriodicTimer:
    """Periodic timerfd whose first expiry is an absolute CLOCK_MONOTONIC time."""

    def __init__(self, period_ns: int, start_ns: int | None = None):
        fd = _libc.timerfd_create(CLOCK_MONOTONIC, TFD_NONBLOCK | TFD_CLOEXEC)
        if fd < 0:
            raise OSError(ctypes.get_errno(), "timerfd_create failed")
        self.fd = fd
        self.period_ns = period_ns
        self.start_ns = (time.monotonic_ns() + period_ns) if start_ns is None else start_ns
        spec = _Itimerspec(_ts(period_ns), _ts(self.start_ns))
        if _libc.timerfd_settime(fd, TFD_TIMER_ABSTIME, ctypes.byref(spec), None) != 0:
            os.close(fd)
            raise OSError(ctypes.get_errno(), "timerfd_settime failed")

    def read_expirations(self) -> int:
        try:
            return int.from_bytes(os.read(self.fd, 8), "little")
        except BlockingIOError:
            return 0

    def close(self) -> None:
        os.close(self.fd)


class CycleWaiter:
    """wait() returns once per period: (expirations, wake_ns, release_ns of this cycle).

    While waiting, `on_readable()` is called whenever a bus fd becomes readable, so frames
    are drained (and stamped) as they arrive instead of piling up in the socket.

    prewarm_ns > 0: a second timer fires that long before each release and `on_prewarm()`
    runs then: a rehearsal of the cycle's code on scratch data.  On this VM a thread that slept
    10 ms wakes to caches the host has emptied, and its first ~100 us of work run up to 10x
    slower (packing one frame: 37 us p50 right after the sleep, 4.7 us after a rehearsal 300 us
    earlier; docs/performance.md).  The rehearsal pays that refill outside the deadline.
    """

    def __init__(self, period_s: float, bus_fds: list, on_readable, prewarm_ns: int = 0, on_prewarm=None):
        self.period_ns = int(round(period_s * 1e9))
        self.timer = PeriodicTimer(self.period_ns)
        self.ep = select.epoll()
        self.ep.register(self.timer.fd, select.EPOLLIN)
        self.bus_fds = [fd for fd in bus_fds if fd is not None and fd >= 0]
        for fd in self.bus_fds:
            self.ep.register(fd, select.EPOLLIN)
        self.on_readable = on_readable
        self.ticks = 0          # timer expirations so far
        self.tfd = self.timer.fd
        self.prewarm = None
        self.pfd = -1
        self.on_prewarm = on_prewarm
        self.prewarms = 0       # rehearsals run
        if prewarm_ns > 0 and on_prewarm is not None:
            if prewarm_ns >= self.period_ns:
                raise ValueError(f"prewarm {prewarm_ns} ns: less than the period ({self.period_ns} ns)")
            self.prewarm = PeriodicTimer(self.period_ns, self.timer.start_ns - prewarm_ns)
            self.pfd = self.prewarm.fd
            self.ep.register(self.pfd, select.EPOLLIN)

    def wait(self) -> tuple[int, int, int]:
        tfd, pfd = self.tfd, self.pfd
        while True:
            try:
                events = self.ep.poll(-1)
            except InterruptedError:
                continue
            fired = warm = False
            for fd, _ in events:
                if fd == tfd:
                    fired = True
                elif fd == pfd:
                    warm = True
                else:
                    self.on_readable()
            if warm:
                self.prewarm.read_expirations()
                if not fired:               # late already: the cycle itself comes first
                    self.on_prewarm()
                    self.prewarms += 1
            if fired:
                wake = time.monotonic_ns()
                n = self.timer.read_expirations()
                if n == 0:
                    continue
                self.ticks += n
                release = self.timer.start_ns + (self.ticks - 1) * self.period_ns
                return n, wake, release

    def close(self) -> None:
        self.ep.close()
        self.timer.close()
        if self.prewarm is not None:
            self.prewarm.close()


class Histogram:
    """Fixed-size histogram for times in microseconds: 1 us bins below 1 ms, 1 % bins above (to
    100 s), exact count, min and max.  A daemon that runs for days keeps a constant footprint
    (~16 KiB) instead of an array growing by 8 bytes a cycle; a percentile is the upper edge of
    its bin (at most 1 us or 1 % high)."""
    LINEAR_US = 1000
    RATIO = 1.01
    _LOG_RATIO = math.log(RATIO)
    N = LINEAR_US + int(math.log(1e8 / LINEAR_US) / math.log(RATIO)) + 2

    def __init__(self):
        self.bins = array("q", bytes(8 * self.N))
        self.count = 0
        self.min = math.inf
        self.max = -math.inf

    def add(self, v: float) -> None:
        if v < self.LINEAR_US:
            i = int(v) if v > 0.0 else 0
        else:
            i = min(self.N - 1, self.LINEAR_US + int(math.log(v / self.LINEAR_US) / self._LOG_RATIO))
        self.bins[i] += 1
        self.count += 1
        if v < self.min:
            self.min = v
        if v > self.max:
            self.max = v

    def _upper(self, i: int) -> float:
        return float(i + 1) if i < self.LINEAR_US else self.LINEAR_US * self.RATIO ** (i - self.LINEAR_US + 1)

    def pct(self, q: float) -> float:
        if not self.count:
            return float("nan")
        rank = min(self.count, int(q * (self.count - 1) + 0.5) + 1)     # 1-based rank of the sample
        seen = 0
        for i, n in enumerate(self.bins):
            seen += n
            if seen >= rank:
                return min(self._upper(i), self.max)
        return self.max


class ScheduledGc:
    """Garbage collection at a time the loop chooses.  CPython collects the young generation
    whenever 700 more containers were allocated than freed, which in this loop is every cycle or
    two, wherever the count happens to cross: inside the compute window.  With `gc_scheduled`
    automatic collection is off and `after_cycle()` (called once the outputs are sent and the
    records queued) collects the young generation every cycle, the middle one every 100 cycles
    and everything every 1000; what remains of the period absorbs it, and a collection that
    ran long shows up as the next cycle's wake latency, not hidden."""

    def __init__(self, enabled: bool):
        import gc
        self.enabled = enabled
        self._gc = gc
        self.k = 0
        if enabled:
            gc.disable()

    def after_cycle(self) -> None:
        if not self.enabled:
            return
        self.k += 1
        self._gc.collect(2 if self.k % 1000 == 0 else (1 if self.k % 100 == 0 else 0))


class TimingStats:
    """Per-cycle wake latency, compute time and period in constant memory (histograms)."""

    def __init__(self, period_ns: int):
        self.period_ns = period_ns
        self.latency = Histogram()
        self.compute = Histogram()
        self.period = Histogram()
        self.last_period_us = 0.0
        self.overruns = 0
        self.missed_releases = 0
        self.prev_wake = None
        self.parts = {"read": Histogram(), "step": Histogram(), "write": Histogram()}

    def record_parts(self, wake_ns: int, read_done_ns: int, step_done_ns: int, end_ns: int) -> None:
        """Where the compute time went: bus drain + inputs, the controller's step, encode + send."""
        p = self.parts
        p["read"].add((read_done_ns - wake_ns) / 1e3)
        p["step"].add((step_done_ns - read_done_ns) / 1e3)
        p["write"].add((end_ns - step_done_ns) / 1e3)

    def record(self, expirations: int, wake_ns: int, release_ns: int, end_ns: int) -> bool:
        """Returns True if this cycle overran (missed a release or finished after the next one)."""
        self.latency.add((wake_ns - release_ns) / 1e3)
        self.compute.add((end_ns - wake_ns) / 1e3)
        if self.prev_wake is not None:
            self.last_period_us = (wake_ns - self.prev_wake) / 1e3
            self.period.add(self.last_period_us)
        self.prev_wake = wake_ns
        overrun = expirations > 1 or end_ns > release_ns + self.period_ns
        if expirations > 1:
            self.missed_releases += expirations - 1
        if overrun:
            self.overruns += 1
        return overrun

    def summary(self) -> dict:
        lat, comp, per = self.latency, self.compute, self.period
        nan = float("nan")
        return {"cycles": lat.count,
                "wake_latency_us": {"p50": lat.pct(0.5), "p99": lat.pct(0.99), "p999": lat.pct(0.999),
                                    "max": lat.max if lat.count else nan},
                "compute_us": {"p50": comp.pct(0.5), "p99": comp.pct(0.99), "max": comp.max if comp.count else nan},
                "period_us": {"p50": per.pct(0.5), "min": per.min if per.count else nan,
                              "max": per.max if per.count else nan},
                "compute_parts_us": {k: {"p50": h.pct(0.5), "p99": h.pct(0.99)} for k, h in self.parts.items() if h.count},
                "overruns": self.overruns, "missed_releases": self.missed_releases}


def apply_realtime(rt: dict, log) -> list:
    """Apply the configured real-time options; returns what was applied (or why not)."""
    import gc
    done = []
    prio = rt["sched_fifo_priority"]
    if prio > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
            done.append(f"SCHED_FIFO {prio}")
            if rt["cpu"] >= 0:
                os.sched_setaffinity(0, {rt["cpu"]})
                done.append(f"pinned to CPU {rt['cpu']}")
        except (PermissionError, OSError) as exc:
            log("warning", f"real-time scheduling not applied: {exc}")
    if rt["mlockall"]:
        if _libc.mlockall(1 | 2) == 0:   # MCL_CURRENT | MCL_FUTURE
            done.append("mlockall")
        else:
            log("warning", f"mlockall failed: errno {ctypes.get_errno()}")
    if rt["cpu_dma_latency_zero"]:
        try:
            fd = os.open("/dev/cpu_dma_latency", os.O_WRONLY)
            os.write(fd, b"\x00\x00\x00\x00")
            done.append("cpu_dma_latency=0")   # held open for the life of the process
        except OSError as exc:
            log("warning", f"cpu_dma_latency not set: {exc}")
    if rt["gc_freeze"]:
        gc.collect()
        gc.freeze()
        done.append("gc frozen")
    return done
