"""A marker that survives an unclean stop, so a restarted controller knows it was not stopped
by an operator.

`$RUNTIME_DIRECTORY/running` (systemd's RuntimeDirectory=, kept across automatic restarts by
RuntimeDirectoryPreserve=restart and removed by `systemctl stop`) is written when the loop
starts and removed only after an orderly exit 0.  If it is there at start, the previous
instance died (kill -9, watchdog abort) or exited in FAULT: the new one must hold the outputs
safe and wait for an operator, never re-energise the valves by itself.  No directory
configured (a run by hand): no marker.
"""
from __future__ import annotations

import os
import time
from pathlib import Path


class RunMarker:
    def __init__(self, directory: str):
        self.path = Path(directory) / "running" if directory else None

    @staticmethod
    def from_environment(environ=None) -> "RunMarker":
        env = os.environ if environ is None else environ
        return RunMarker(env.get("RUNTIME_DIRECTORY", "").split(":")[0])

    def previous(self) -> str:
        """What the marker left by an earlier instance says, or '' if there is none."""
        if self.path is None or not self.path.exists():
            return ""
        try:
            return self.path.read_text().strip() or "marker without detail"
        except OSError as exc:
            return f"unreadable marker ({exc})"

    def arm(self, detail: str) -> None:
        if self.path is not None:
            self.path.write_text(f"pid {os.getpid()} {detail} since {time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())}\n")

    def clear(self) -> None:
        if self.path is not None:
            try:
                self.path.unlink()
            except FileNotFoundError:
                pass
