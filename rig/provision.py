"""Debian packages the tests and benchmarks need, installed idempotently (apt-get as root) or
named in a clear error.  `python -m rig.provision host` is the host test suite's set (make test)."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys

# what `make test` needs on the host beyond Python: systemd-nspawn for the real-systemd test,
# a system interpreter with venv for the service deployment it checks, libfaketime for a process
# whose wall clock reads a day behind (the MAVLink signing restart test)
HOST_TEST_PACKAGES = ("systemd-container", "python3-venv", "faketime")


class ProvisionError(RuntimeError):
    pass


def installed(pkg: str) -> bool:
    r = subprocess.run(["dpkg-query", "-W", "-f=${Status}", pkg], capture_output=True, text=True)
    return r.returncode == 0 and r.stdout.strip() == "install ok installed"


def ensure_packages(packages, tag: str = "provision") -> list:
    """Install what is missing; returns what was installed.  Raises ProvisionError naming the
    packages when that is not possible (not root, no apt-get, apt-get failed)."""
    if shutil.which("dpkg-query") is None:
        raise ProvisionError(f"not a Debian system: install {' '.join(packages)} by hand")
    missing = [p for p in packages if not installed(p)]
    if not missing:
        return []
    if os.geteuid() != 0 or shutil.which("apt-get") is None:
        raise ProvisionError(f"missing Debian packages {' '.join(missing)}; install them as root: "
                             f"apt-get install --no-install-recommends {' '.join(missing)}")
    print(f"{tag}: installing {' '.join(missing)} (apt-get)", flush=True)
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    cmd = ["apt-get", "install", "-y", "-q", "--no-install-recommends", *missing]
    if subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL).returncode != 0:
        subprocess.run(["apt-get", "update", "-q"], env=env, stdout=subprocess.DEVNULL)
        if subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL).returncode != 0:
            raise ProvisionError(f"apt-get could not install {' '.join(missing)}")
    still = [p for p in missing if not installed(p)]
    if still:
        raise ProvisionError(f"still missing after apt-get: {' '.join(still)}")
    return missing


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv != ["host"]:
        print("usage: python -m rig.provision host", file=sys.stderr)
        return 2
    try:
        ensure_packages(HOST_TEST_PACKAGES, "provision")
    except ProvisionError as exc:
        # the tests that need them skip and say why; the rest of the suite still runs
        print(f"provision: {exc}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
