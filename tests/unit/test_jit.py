"""drivers.jit: numba refuses to decorate a cache=True function when no cache location is
writable (a read-only checkout, as in the SocketCAN guest, or a sandboxed service); the wrapper
must then compile it uncached and still give the right numbers.  And the cache directory follows
the kernels' sources: numba alone keys an entry to the file its function lives in, so an edit to a
module a kernel inlines (the pin geometry, the valve map) must move the cache to a new directory."""
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

numba_config = pytest.importorskip("numba.core.config")

from drivers import jit  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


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

def _tree(tmp_path, files: dict) -> Path:
    for rel, text in files.items():
        p = tmp_path / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return tmp_path


def test_the_digest_changes_with_any_kernel_source_and_only_with_them(tmp_path):
    root = _tree(tmp_path, {"drivers/geometry.py": "A = 1\n", "firmware_py/control/run_step.py": "B = 2\n",
                            "sim_hil/plants/k.py": "C = 3\n", "firmware_py/service.py": "D = 4\n"})
    d0 = jit.sources_digest(root)
    assert len(d0) == 12 and d0 == jit.sources_digest(root)
    (root / "firmware_py/service.py").write_text("D = 5\n")           # not a kernel source
    assert jit.sources_digest(root) == d0
    (root / "drivers/geometry.py").write_text("A = 1.0\n")            # what the RUN step inlines
    d1 = jit.sources_digest(root)
    assert d1 != d0
    (root / "drivers/geometry.py").rename(root / "drivers/geometry2.py")   # the path counts too
    assert jit.sources_digest(root) not in (d0, d1)


def test_the_cache_directory_is_named_by_the_digest_and_kept_by_child_processes(tmp_path):
    assert jit.CACHE_DIR.name == jit.sources_digest()
    assert os.environ["NUMBA_CACHE_DIR"] == str(jit.CACHE_DIR)
    code = "from drivers import jit; print(jit.CACHE_DIR)"
    # a child inherits the digest's directory and uses it as it is
    child = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True,
                           env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert child.stdout.strip() == str(jit.CACHE_DIR)
    # a root given by NUMBA_CACHE_DIR (the service's /var/cache/...) gets the digest's subdirectory
    given = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True,
                           env=dict(os.environ, PYTHONPATH=str(ROOT), NUMBA_CACHE_DIR=str(tmp_path)))
    assert given.stdout.strip() == str(tmp_path / jit.sources_digest())
