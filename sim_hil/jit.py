"""numba's `njit` for the simulator's compiled plants (excavator and multicopter), set up once.

Compiled for a generic x86-64 (or the platform's baseline), not for this host's CPU: the on-disk
cache (cache=True) then serves every machine that shares the checkout, such as the qemu guest of
the SocketCAN tests, whose emulated CPU would otherwise force a recompile that takes minutes under
TCG.  The plant code is scalar, so host-specific extensions buy nothing.  Without numba the
decorated functions run as plain Python, slowly, with the same results.
"""
from __future__ import annotations

import os

os.environ.setdefault("NUMBA_CPU_NAME", "generic")

try:
    from numba import njit
except ImportError:        # pragma: no cover - numba is a dependency; this keeps the maths runnable
    def njit(*args, **kwargs):
        if args and callable(args[0]):
            return args[0]
        return lambda f: f

__all__ = ["njit"]
