"""drivers.jit: numba refuses to decorate a cache=True function when no cache location is
writable (a read-only checkout, as in the SocketCAN guest, or a sandboxed service); the wrapper
must then compile it uncached and still give the right numbers."""
import math

import pytest

numba_config = pytest.importorskip("numba.core.config")

from drivers import jit  # noqa: E402


def _hypot3(a, b, c):
    return math.sqrt(a * a + b * b + c * c)


def test_no_writable_cache_compiles_uncached_and_says_so(monkeypatch, capsys):
    # the one locator numba may use points below /proc, where nothing can be created
    monkeypatch.setattr(numba_config, "CACHE_DIR", "/proc/no-such-dir/numba")
    monkeypatch.setattr(numba_config, "CACHE_LOCATOR_CLASSES", "UserProvidedCacheLocator")
    monkeypatch.setattr(jit, "_warned_uncached", False)
    with pytest.raises(RuntimeError, match="cannot cache"):
        jit._njit(cache=True)(_hypot3)                  # what numba alone does
    f = jit.njit(cache=True)(_hypot3)
    assert f(1.0, 2.0, 2.0) == 3.0
    assert f.py_func is _hypot3                           # a real numba dispatcher, not the bare function
    assert "no writable numba cache" in capsys.readouterr().err


def test_other_numba_errors_are_not_swallowed(monkeypatch):
    monkeypatch.setattr(numba_config, "CACHE_DIR", "/proc/no-such-dir/numba")
    monkeypatch.setattr(numba_config, "CACHE_LOCATOR_CLASSES", "NoSuchLocator")
    with pytest.raises(RuntimeError, match="Unknown cache locator"):
        jit.njit(cache=True)(_hypot3)
