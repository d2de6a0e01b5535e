"""numba's `njit` for the compiled kernels (the simulator's plants and the controller's RUN step), set up once.

Compiled for a generic x86-64 (or the platform's baseline), not for this host's CPU: the on-disk
cache then serves every machine that shares the checkout, such as the qemu guest of the SocketCAN
tests, whose emulated CPU would otherwise force a recompile that takes minutes under TCG.  The
plant code is scalar, so host-specific extensions buy nothing.

The cache lives under one root, `<checkout>/.cache/numba` (NUMBA_CACHE_DIR overrides it), so a
read-only view of the checkout can be given a writable copy of it (the guest does exactly that).
Inside the root, the kernels' cache is the subdirectory named by a digest of the sources they are
compiled from (`KERNEL_SOURCES`).  numba keys a cache entry to the file its function lives in, but
the RUN step inlines the pin geometry and the valve map from other modules, and a plant kernel
its geometry: after an update that touched only drivers/geometry.py, numba would load the old
machine code.  A new digest is a new, empty directory; NUMBA_CACHE_DIR already naming the current
digest's directory (a child process, the guest) is used as it is.
When no writable cache location exists at all (a read-only install, a sandboxed service), numba
would refuse to decorate the function; this wrapper then compiles it uncached and says so once,
instead of the process dying at import.  Without numba the decorated functions run as plain
Python, slowly, with the same results.
"""
from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

_ROOT = Path(__file__).resolve().parent.parent
# every package whose code a kernel compiles or calls (the kernels import only from these)
KERNEL_SOURCES = ("drivers", "firmware_py/control", "sim_hil")


def sources_digest(root: Path = _ROOT, packages=KERNEL_SOURCES) -> str:
    """12 hex digits of SHA-1 over the path and bytes of every .py file in the packages."""
    h = hashlib.sha1()
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            h.update(path.relative_to(root).as_posix().encode() + b"\0")
            h.update(path.read_bytes())
    return h.hexdigest()[:12]


def _cache_dir() -> Path:
    digest = sources_digest()
    given = Path(os.environ.get("NUMBA_CACHE_DIR", str(_ROOT / ".cache" / "numba")))
    return given if given.name == digest else given / digest


CACHE_DIR = _cache_dir()
os.environ["NUMBA_CACHE_DIR"] = str(CACHE_DIR)       # before numba reads its configuration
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
