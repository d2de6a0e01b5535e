"""The sd_notify protocol, owned rather than imported: a datagram to $NOTIFY_SOCKET.

READY=1, STATUS=..., WATCHDOG=1, RELOADING=1 (+ MONOTONIC_USEC), STOPPING=1 — see sd_notify(3).
The watchdog is petted by the control loop itself (`pet()` each cycle; it sends only when half
of WATCHDOG_USEC has passed, and only if WATCHDOG_PID is unset or ours), so a stuck loop stops
the pets and systemd kills it.  Without $NOTIFY_SOCKET every call is a no-op; a send that fails
is counted and reported once, never raised into the loop.
"""
from __future__ import annotations

import os
import socket
import time


class Notifier:
    def __init__(self, environ=None):
        env = os.environ if environ is None else environ
        addr = env.get("NOTIFY_SOCKET", "")
        self.address = ("\0" + addr[1:]) if addr.startswith("@") else addr
        self.sock = None
        if self.address:
            self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
        usec = env.get("WATCHDOG_USEC", "")
        pid = env.get("WATCHDOG_PID", "")
        ours = not pid or pid == str(os.getpid())
        self.watchdog_ns = int(usec) * 1000 // 2 if usec.isdigit() and int(usec) > 0 and ours else 0
        self.next_pet_ns = 0
        self.sent = 0
        self.errors = 0
        self.last_error = ""
        self.pets = 0

    @property
    def enabled(self) -> bool:
        return self.sock is not None

    def notify(self, *fields: str) -> bool:
        if self.sock is None:
            return False
        try:
            self.sock.sendto("\n".join(fields).encode(), self.address)
            self.sent += 1
            return True
        except OSError as exc:
            self.errors += 1
            self.last_error = str(exc)
            return False

    def ready(self, status: str = "") -> bool:
        return self.notify("READY=1", *( [f"STATUS={status}"] if status else []))

    def status(self, text: str) -> bool:
        return self.notify(f"STATUS={text}")

    def reloading(self) -> bool:
        return self.notify("RELOADING=1", f"MONOTONIC_USEC={time.clock_gettime_ns(time.CLOCK_MONOTONIC) // 1000}")

    def stopping(self) -> bool:
        return self.notify("STOPPING=1")

    def pet(self, now_ns: int) -> bool:
        """Call once per control cycle; sends WATCHDOG=1 every WATCHDOG_USEC / 2."""
        if not self.watchdog_ns or now_ns < self.next_pet_ns:
            return False
        self.next_pet_ns = now_ns + self.watchdog_ns
        self.pets += 1
        return self.notify("WATCHDOG=1")

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None
