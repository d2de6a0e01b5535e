"""numba's `njit` for the compiled kernels (the simulator's plants and the controller's RUN step), set up once.

Compiled for a generic x86-64 (or the platform's baseline), not for this host's CPU: the on-disk
cache then serves every machine that shares the checkout, such as the qemu guest of the SocketCAN
tests, whose emulated CPU would otherwise force a recompile that takes minutes under TCG.  The
plant code is scalar, so host-specific extensions buy nothing.

The cache lives in one directory, `<checkout>/.cache/numba` (NUMBA_CACHE_DIR overrides it), so a
read-only view of the checkout can be given a writable copy of it (the guest does exactly that).
When no writable cache location exists at all (a read-only install, a sandboxed service), numba
would refuse to decorate the function; this wrapper then compiles it uncached and says so once,
instead of the process dying at import.  Without numba the decorated functions run as plain
Python, slowly, with the same results.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

CACHE_DIR = Path(os.environ.setdefault(
    "NUMBA_CACHE_DIR", str(Path(__file__).resolve().parent.parent / ".cache" / "numba")))
os.environ.setdefault("NUMBA_CPU_NAME", "generic")

try:
    from numba import njit as _njit
except ImportError:        # pragma: no cover - numba is a dependency; this keeps the maths runnable
    _njit = None

_warned_uncached = False


def njit(**options):
    """`numba.njit(**options)` as a decorator, falling back to cache=False when caching is impossible."""
    def decorate(func):
        global _warned_uncached
        if _njit is None:
            return func
        try:
            return _njit(**options)(func)
        except RuntimeError as exc:     # numba: "cannot cache function ...: no locator available"
            if not options.get("cache") or "cannot cache" not in str(exc):
                raise
            if not _warned_uncached:
                _warned_uncached = True
                print(f"drivers.jit: no writable numba cache ({CACHE_DIR} and the fallbacks); "
                      "compiling the kernels uncached, start-up will be slower", file=sys.stderr)
            return _njit(**dict(options, cache=False))(func)
    return decorate


__all__ = ["CACHE_DIR", "njit"]
