"""Stop and hangup signals that arrive while a node starts are kept for its loop.

A node spends seconds starting before its loop installs StopFlag (imports, the compiled kernels,
the MCAP writer, the bus: 5.5 s for the excavator controller on this machine, a minute in the
emulated guest).  Until then SIGTERM and SIGHUP would kill it by their default action: exit 143 or
129, no summary, no log, and a deploy script's `systemctl reload` right after a start would kill
the daemon.  `keep_until_loop()`, called first thing for the long-running commands, keeps each
such signal instead; StopFlag takes them over (`take()`), so the loop acts on them at its first
boundary as on any later one.  A second signal of the same kind during start-up gets the default
action: a node stuck in its start-up can still be stopped without SIGKILL.  Imports nothing heavy.
"""
from __future__ import annotations

import signal

KEPT = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)
_pending: list[int] = []


def _keep(signum, _frame) -> None:
    _pending.append(signum)
    # the next one of this kind is not kept
    signal.signal(signum, signal.default_int_handler if signum == signal.SIGINT else signal.SIG_DFL)


def keep_until_loop() -> None:
    for s in KEPT:
        signal.signal(s, _keep)


def take() -> list[int]:
    """The signals kept so far, in arrival order; the list is then empty."""
    out = _pending[:]
    _pending.clear()
    return out
