"""Signals only set flags (drivers/process.py StopFlag).  A hangup stops a process that has no
reload as SIGTERM does; without a handler Python's default action kills it (exit 129, no safe
stop, no summary, the run marker left as after a crash)."""
import os
import signal

import pytest

from drivers.process import StopFlag


@pytest.fixture
def restore_handlers():
    saved = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)}
    yield
    for s, h in saved.items():
        signal.signal(s, h)


@pytest.mark.parametrize("reload", [False, True])
def test_hangup_stops_or_reloads_and_terminate_stops(restore_handlers, reload):
    flag = StopFlag(reload=reload)
    os.kill(os.getpid(), signal.SIGHUP)          # delivered to the main thread before kill returns
    if reload:
        assert flag.signal_name is None and flag.reload_requests == 1
    else:
        assert flag.signal_name == "SIGHUP" and flag.reload_requests == 0
    os.kill(os.getpid(), signal.SIGTERM)
    assert flag.signal_name == "SIGTERM"
