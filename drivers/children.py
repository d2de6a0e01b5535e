"""Child processes that cannot outlive the process that started them.

A test run, benchmark or demo that is killed (SIGKILL, a CI timeout, ^C twice) does not get
to SIGTERM its simulator.  The orphan keeps its UDP ports and multicast group for up to its
own --duration, and the next run's fixture then fails to bind.  Linux's PR_SET_PDEATHSIG asks
the kernel to send the child a signal when its parent thread exits, however it exits; the
setting survives exec, so it reaches `sim-hil`, `firmware-py`, qemu and candump alike.
"""
from __future__ import annotations

import ctypes
import os
import signal
import subprocess

_PR_SET_PDEATHSIG = 1
_libc = ctypes.CDLL(None, use_errno=True)


def _death_signal_hook(parent_pid: int, sig: int):
    def hook() -> None:  # runs in the child between fork and exec
        if _libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
            os._exit(126)
        if os.getppid() != parent_pid:  # the parent died before the setting took hold
            os._exit(1)
    return hook


def _hooked(who: str, death_signal: int, kwargs: dict) -> dict:
    if "preexec_fn" in kwargs:
        raise TypeError(f"{who} sets preexec_fn itself")
    return {**kwargs, "preexec_fn": _death_signal_hook(os.getpid(), death_signal)}


def popen_child(args, *, death_signal: int = signal.SIGTERM, **kwargs) -> subprocess.Popen:
    """subprocess.Popen whose child gets `death_signal` when this thread exits.

    SIGTERM by default: every process of ours treats it as "stop cleanly", so an orphaned
    node still closes its MCAP file.  Start it from the thread that will outlive it (the kernel
    watches the forking thread, not the whole process)."""
    return subprocess.Popen(args, **_hooked("popen_child", death_signal, kwargs))


def run_child(args, *, death_signal: int = signal.SIGTERM, **kwargs) -> subprocess.CompletedProcess:
    """subprocess.run with popen_child's guarantee, for a child that holds ports while it runs."""
    return subprocess.run(args, **_hooked("run_child", death_signal, kwargs))
