"""`make vcan-guest` (also the last step of `make test`): the SocketCAN tests in tests/vcan.

This host's kernel may have no CAN at all (no AF_CAN, no vcan).  Debian's kernel has both, and
virtme-ng boots it under qemu (TCG: no KVM here) on the host's own filesystem, so the guest
runs the same checkout and virtual environment.  The steps, each idempotent:
  1. the Debian packages the guest needs (qemu-system-x86, linux-image-amd64, busybox-static,
     can-utils) — installed if missing (root), else a clear error naming them;
  2. virtme-ng (`vng`, from PyPI: a test extra of the project);
  3. the newest installed kernel that has the vcan module;
  4. compile the excavator plant into numba's cache on the host (the guest copies it: the
     checkout is read-only there, and compiling under TCG takes minutes);
  5. boot it, bring up vcan0, run pytest on tests/vcan (tests/vcan/guest_init.sh), with the
     results, candump logs and MCAP files in logs/vcan/<time>/ on the host.
On a host whose own kernel has CAN, no guest: vcan0 is brought up and the tests run directly.
Prints plainly what ran where, or why nothing did.
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import select
import socket
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

from rig.provision import ProvisionError
from rig.provision import ensure_packages as ensure_packages_for
from drivers.children import popen_child

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"qemu-system-x86": "qemu-system-x86_64", "linux-image-amd64": None, "busybox-static": "busybox",
            "can-utils": "candump"}
# boot + the 8 slow-motion tests take 14-24 min on this machine; a hang must not eat CI's 90 min
GUEST_TIMEOUT_S = 2700


def say(msg: str) -> None:
    print(f"vcan-guest: {msg}", flush=True)


def ensure_packages() -> None:
    ensure_packages_for(PACKAGES, "vcan-guest")


def ensure_vng() -> str:
    vng = Path(sys.executable).parent / "vng"
    if not vng.exists():
        say("installing virtme-ng (pip)")
        subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "virtme-ng"], check=True)
    if not vng.exists():
        raise ProvisionError(f"virtme-ng installed but {vng} is not there")
    return str(vng)


def find_kernel() -> tuple[str, str]:
    """(vmlinuz path, release) of the newest installed kernel whose modules include vcan."""
    found = []
    for path in glob.glob("/boot/vmlinuz-*"):
        release = path.split("vmlinuz-", 1)[1]
        if glob.glob(f"/lib/modules/{release}/kernel/drivers/net/can/vcan.ko*"):
            found.append((os.path.getmtime(path), path, release))
    if not found:
        raise ProvisionError("no kernel with the vcan module in /boot (Debian's linux-image-amd64 has one)")
    _, path, release = max(found)
    if not os.access(path, os.R_OK):
        raise ProvisionError(f"{path} is not readable (run as root)")
    return path, release


def host_can_reason() -> str:
    """'' if this kernel speaks CAN (then no guest is needed), else why not."""
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except (AttributeError, OSError) as exc:
        return f"this kernel ({os.uname().release}) has no CAN: {exc}"
    return ""


def summarise(junit: Path) -> dict:
    if not junit.exists():
        return {"tests": 0, "passed": 0, "failures": 0, "errors": 0, "skipped": 0, "time_s": 0.0}
    suite = ET.parse(junit).getroot()
    suite = suite if suite.tag == "testsuite" else suite.find("testsuite")
    n = {k: int(suite.get(k, 0)) for k in ("tests", "failures", "errors", "skipped")}
    n["passed"] = n["tests"] - n["failures"] - n["errors"] - n["skipped"]
    n["time_s"] = float(suite.get("time", 0.0))
    return n


def run_native(out: Path) -> int:
    say("this kernel has CAN: no guest; bringing up vcan0 and running tests/vcan here")
    if subprocess.run(["make", "-s", "-C", str(ROOT), "vcan"]).returncode != 0:
        raise ProvisionError("could not bring up vcan0 here (needs root and the vcan module)")
    env = dict(os.environ, HIL_VCAN_OUT=str(out))
    select = (out / "select").read_text() if (out / "select").exists() else ""
    return subprocess.run([sys.executable, "-m", "pytest", "-ra", "tests/vcan", f"--junitxml={out / 'junit.xml'}",
                           *(["-k", select] if select else [])],
                          cwd=ROOT, env=env).returncode


def run_guest(out: Path, memory: str, cpus: int) -> tuple[int, str]:
    ensure_packages()
    vng = ensure_vng()
    kernel, release = find_kernel()
    # the guest sees the checkout read-only: compile the plant and the controller's RUN step here,
    # hand the guest a copy of the cache
    for module, what in (("sim_hil.warm", "the excavator plant"), ("firmware_py.warm", "the controller's RUN step")):
        if subprocess.run([sys.executable, "-m", module], cwd=ROOT).returncode != 0:
            raise ProvisionError(f"could not compile {what} (python -m {module}) before the guest")
    from drivers.jit import CACHE_DIR
    say(f"booting {kernel} in a qemu guest (TCG, {cpus} CPUs, {memory}); results in {out}")
    env = dict(os.environ, PATH=f"{Path(vng).parent}:{os.environ.get('PATH', '')}")
    cmd = [vng, "--disable-kvm", "-r", kernel, "--user", "root", "--memory", memory, "--cpus", str(cpus),
           "--rwdir", str(out), "--cwd", str(ROOT), "--exec", f"sh tests/vcan/guest_init.sh {out} {CACHE_DIR}"]
    # the guest console goes through a pipe and is copied here: qemu reopens its stdout, which
    # would truncate a log file that `make test > log` points it at
    proc = popen_child(cmd, cwd=ROOT, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT)
    deadline = time.monotonic() + GUEST_TIMEOUT_S
    os.set_blocking(proc.stdout.fileno(), False)
    while True:
        r, _, _ = select.select([proc.stdout], [], [], 1.0)
        if r:
            chunk = proc.stdout.read()
            if chunk:
                sys.stdout.buffer.write(chunk)
                sys.stdout.flush()
            elif proc.poll() is not None:
                break
        elif proc.poll() is not None:
            break
        if time.monotonic() > deadline:
            proc.kill()
            proc.wait()
            say(f"the guest did not finish within {GUEST_TIMEOUT_S} s")
            return 124, f"Debian kernel {release} in a virtme-ng qemu guest (TCG)"
    return proc.wait(), f"Debian kernel {release} in a virtme-ng qemu guest (TCG)"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="vcan-guest", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", help="results directory (default logs/vcan/<UTC time>)")
    ap.add_argument("--memory", default="2G")
    ap.add_argument("--cpus", type=int, default=2)
    ap.add_argument("--provision-only", action="store_true", help="install what the guest needs, then stop")
    ap.add_argument("-k", dest="select", default="",
                    help="only the SocketCAN tests matching this pytest -k expression (a developer's shortcut; "
                         "make test runs them all)")
    args = ap.parse_args(argv)
    if os.environ.get("HIL_VCAN", "") == "skip":
        say("SKIPPED: HIL_VCAN=skip is set, the SocketCAN tests did not run")
        return 0
    out = Path(args.out or ROOT / "logs" / "vcan" / time.strftime("%Y%m%dT%H%M%SZ", time.gmtime()))
    out.mkdir(parents=True, exist_ok=True)
    if args.select:              # the guest's init script reads it from the shared directory
        (out / "select").write_text(args.select)
    t0 = time.monotonic()
    why = host_can_reason()
    try:
        if args.provision_only:
            ensure_packages()
            ensure_vng()
            say(f"ready: kernel {find_kernel()[0]}")
            return 0
        if not why:
            rc, where = run_native(out), f"this host's kernel {os.uname().release}"
        else:
            say(f"{why}; the SocketCAN tests run in a guest")
            rc, where = run_guest(out, args.memory, args.cpus)
    except (ProvisionError, subprocess.CalledProcessError) as exc:
        say(f"FAILED to set up the SocketCAN tests: {exc}")
        return 2
    n = summarise(out / "junit.xml")
    n.update(where=where, rc=rc, wall_s=round(time.monotonic() - t0, 1), out=str(out))
    (out / "summary.json").write_text(json.dumps(n, indent=1) + "\n")
    say(f"{n['tests']} SocketCAN tests ran on {where}: {n['passed']} passed, {n['failures']} failed, "
        f"{n['errors']} errors, {n['skipped']} skipped ({n['wall_s']:.0f} s with boot); logs in {out}")
    if rc == 0 and (n["tests"] == 0 or n["skipped"]):
        say("FAILED: every SocketCAN test must run where vcan0 exists")
        return 1
    return rc


if __name__ == "__main__":
    sys.exit(main())
