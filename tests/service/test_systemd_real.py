"""The controller under a real systemd (reliability rows 12, 14, 15): systemd 252 booted as PID 1
of a systemd-nspawn container over the host's own root (--volatile=yes: a throw-away /, /usr
from the host), the service deployed as `make install-service` deploys it (rig/install_service.py)
to a prefix bound into the container, the simulator on the host (the container shares its
network).  start -> READY, reload, a hang (SIGSTOP) killed by the watchdog and restarted into
the safe state, stop; then the aerial controller as a transient unit taking its MAVLink signing
key as a systemd credential (LoadCredential=).  Skips, saying why, where systemd-nspawn cannot run."""
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from drivers.children import popen_child
from drivers.mcap_read import read_mcap
from tests.conftest import CONFIG, ROOT

pytestmark = pytest.mark.system
BIN = os.path.dirname(sys.executable)
PORT = 43141
PREFIX = Path("/opt/hil-nspawn-test")       # outside /tmp: the unit's PrivateTmp hides /tmp


def _children(pid):
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


class Container:
    def __init__(self, unit: Path, console: Path):
        self.console = console.open("w")
        self.p = popen_child(["systemd-nspawn", "-D", "/", "--volatile=yes", "-b", "--register=no", "--keep-unit",
                                   "-M", f"hiltest{os.getpid()}", f"--bind-ro={PREFIX}",
                                   f"--bind-ro={unit}:/etc/systemd/system/firmware-py.service",
                                   "--", "systemd.firstboot=off"],
                                  stdin=subprocess.DEVNULL, stdout=self.console, stderr=subprocess.STDOUT,
                                  start_new_session=True)
        self.leader = None
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and self.p.poll() is None:
            kids = _children(self.p.pid)
            if kids:
                self.leader = kids[0]
                r = self.run("systemctl", "is-system-running", check=False)
                if r.stdout.strip() in ("running", "degraded"):
                    return
            time.sleep(0.5)
        raise RuntimeError(f"the container did not boot: {console.read_text()[-2000:]}")

    def run(self, *cmd, check=True, timeout=60):
        r = subprocess.run(["nsenter", "-t", str(self.leader), "-m", "-u", "-i", "-p", "--", *cmd],
                           capture_output=True, text=True, timeout=timeout)
        if check and r.returncode != 0:
            raise AssertionError(f"{' '.join(cmd)}: rc {r.returncode}: {r.stderr}")
        return r

    def show(self, *props):
        out = self.run("systemctl", "show", "-p", ",".join(props), "firmware-py").stdout
        return dict(line.split("=", 1) for line in out.strip().splitlines())

    def journal(self, wait_for: str = "", timeout_s: float = 10.0):
        """The unit's journal; with wait_for, once that text is in it (journald lags the pipe)."""
        deadline = time.monotonic() + timeout_s
        while True:
            text = self.run("journalctl", "-u", "firmware-py", "--no-pager", "-o", "cat").stdout
            if not wait_for or wait_for in text or time.monotonic() > deadline:
                return text
            time.sleep(0.3)

    def path(self, inside: str) -> Path:
        return Path(f"/proc/{self.leader}/root") / inside.lstrip("/")

    def close(self):
        if self.leader and self.p.poll() is None:
            self.run("systemctl", "poweroff", check=False)
            try:
                self.p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                pass
        if self.p.poll() is None:
            os.killpg(self.p.pid, signal.SIGKILL)
            self.p.wait(timeout=10)
        self.console.close()


@pytest.fixture(scope="module")
def container(tmp_path_factory):
    tmp_path = tmp_path_factory.mktemp("systemd_real")
    if os.geteuid() != 0:
        pytest.skip("systemd-nspawn needs root")
    if shutil.which("systemd-nspawn") is None:
        pytest.skip("systemd-nspawn is not installed (Debian: systemd-container; make test installs it as root)")
    if not Path("/lib/systemd/systemd").exists() or not Path("/usr/bin/python3").exists():
        pytest.skip("no systemd or no system python3 on this host to boot a container with")
    from rig.install_service import main as install
    rc = install(["--prefix", str(PREFIX), "--etc", str(PREFIX / "etc"), "--unit-dir", str(PREFIX / "unit"),
                  "--no-install-section", "--no-reload", "--set", f"bus.port={PORT}",
                  "--set", "controller.exit_on_done=false"])
    assert rc == 0
    sim = popen_child([os.path.join(BIN, "sim-hil"), "excavator", "--config", str(CONFIG),
                            "--set", f"logging.directory={tmp_path}", "--set", f"bus.port={PORT}"],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    c = None
    try:
        assert sim.stdout.readline().strip() == "READY"
        try:
            c = Container(PREFIX / "unit" / "firmware-py.service", tmp_path / "console.log")
        except RuntimeError as exc:
            pytest.skip(f"systemd-nspawn could not boot systemd here: {exc}")
        yield c
    finally:
        if c is not None:
            c.close()
        sim.send_signal(signal.SIGTERM)
        sim.communicate(timeout=30)
        shutil.rmtree(PREFIX, ignore_errors=True)


def test_start_reload_watchdog_restart_and_stop_under_real_systemd(container):
    c = container
    # start: Type=notify, so systemctl returns once READY=1 came (sensors live)
    c.run("systemctl", "start", "firmware-py", timeout=60)
    s = c.show("ActiveState", "SubState", "StatusText", "MainPID", "NRestarts")
    assert s["ActiveState"] == "active" and s["SubState"] == "running", s
    assert s["StatusText"].startswith(("READY", "RUN")), s
    time.sleep(2.0)
    assert c.show("StatusText")["StatusText"].startswith("RUN cycle"), c.show("StatusText")
    # reload: SIGHUP through ExecReload, RELOADING=1 ... READY=1 seen by systemd
    c.run("systemctl", "reload", "firmware-py", timeout=30)
    assert "configuration reloaded" in c.journal("configuration reloaded")
    # a hang: SIGSTOP the main process; WatchdogSec=2 -> SIGABRT, RestartSec=2 -> a new instance
    first_pid = s["MainPID"]
    c.run("kill", "-STOP", first_pid)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        s = c.show("ActiveState", "SubState", "StatusText", "MainPID", "NRestarts")
        if s["NRestarts"] != "0" and s["MainPID"] not in ("0", first_pid) and s["ActiveState"] == "active":
            break
        time.sleep(0.5)
    assert s["NRestarts"] == "1" and s["ActiveState"] == "active", s
    j = c.journal("restarted after an unclean stop")
    assert "Watchdog timeout" in j and "Failed with result 'watchdog'" in j, j[-3000:]
    # the new instance: latched safe from its first cycle, up and reporting, nothing energised
    assert "restarted after an unclean stop" in j and s["StatusText"].startswith("FAULT"), s
    time.sleep(2.0)
    c.run("systemctl", "stop", "firmware-py", timeout=30)
    s = c.show("ActiveState", "Result", "ExecMainStatus")
    assert s["ActiveState"] == "inactive" and s["Result"] == "success" and s["ExecMainStatus"] == "0", s
    logs = sorted(c.path("/var/log/private/firmware-py").glob("*_firmware_*.mcap"))
    assert len(logs) == 2, logs
    hung, restarted = (read_mcap(str(p)) for p in logs)
    # the hung instance was SIGKILLed with its writer (KillMode=mixed): readable up to its last flush
    assert any(r["name"] == "RUN" for _, r in hung.topic("/ctrl/state")), hung.warning
    assert any(max(r["currents_ma"]) > 0 for _, r in hung.topic("/ctrl/command"))
    cmds = [r for _, r in restarted.topic("/ctrl/command")]
    assert len(cmds) > 150 and all(max(r["currents_ma"]) == 0.0 and not r["energise"] for r in cmds)
    summary = restarted.metadata["run_summary"]
    assert summary["final_state"] == "FAULT" and summary["fault_bits"] & 64, summary


def _aerial_unit(c, name, *props, sets=()):
    """The aerial controller as a transient unit under a dynamic user (no access to anything of
    root's), for two seconds of trajectory; returns the unit's exit code and its journal."""
    r = c.run("systemd-run", f"--unit={name}", "--wait", "--collect", "--quiet", "-p", "DynamicUser=yes",
              "-p", f"LogsDirectory={name}", *[x for prop in props for x in ("-p", prop)],
              f"{PREFIX}/venv/bin/firmware-py", "run", "--config", f"{PREFIX}/etc/aerial.yaml", "--duration", "2",
              "--set", f"logging.directory=/var/log/{name}", *[x for kv in sets for x in ("--set", kv)],
              check=False, timeout=120)
    return r.returncode, c.run("journalctl", "-u", name, "--no-pager", "-o", "cat").stdout


def test_the_aerial_controller_reads_its_signing_key_as_a_systemd_credential(container, tmp_path):
    """LoadCredential= under a real systemd: PID 1 reads the root-only key file and hands the
    service its own copy under $CREDENTIALS_DIRECTORY; `link.signing_key_file=mavlink-key`
    finds it there.  The virtual vehicles on the host sign with the same key and refuse
    nothing the controller sends; without the credential the same unit is refused at start."""
    c = container
    key = os.urandom(32).hex()
    root_only = PREFIX / "etc" / "mavlink.key"
    root_only.write_text(key + "\n")
    os.chmod(root_only, 0o600)
    shutil.copy(ROOT / "config" / "aerial.yaml", PREFIX / "etc" / "aerial.yaml")
    os.chmod(PREFIX / "etc" / "aerial.yaml", 0o644)
    vehicles_key = tmp_path / "vehicles.key"
    vehicles_key.write_text(key)
    os.chmod(vehicles_key, 0o600)
    ports = ("link.vehicle_base_port=24880", "link.client_base_port=24840")
    sim = popen_child([os.path.join(BIN, "sim-hil"), "multicopter", "--config", str(ROOT / "config" / "aerial.yaml"),
                       *[x for kv in (*ports, f"link.signing_key_file={vehicles_key}",
                                      f"logging.directory={tmp_path}") for x in ("--set", kv)]],
                      stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert sim.stdout.readline().strip() == "READY"
        rc, journal = _aerial_unit(c, "aerial-nocred", sets=(*ports, "link.signing_key_file=mavlink-key"))
        assert rc == 2 and "link.signing_key_file" in journal and "cannot read mavlink-key" in journal, journal[-2000:]
        rc, journal = _aerial_unit(c, "aerial-cred", f"LoadCredential=mavlink-key:{root_only}",
                                   sets=(*ports, "link.signing_key_file=mavlink-key"))
        assert rc == 0, journal[-3000:]
        summary = json.loads(next(ln for ln in reversed(journal.splitlines()) if ln.startswith("{")))
        assert summary["clients"] == [["FLYING", ""], ["FLYING", ""]], journal[-3000:]
    finally:
        sim.send_signal(signal.SIGTERM)
        sim.communicate(timeout=30)
    import glob
    vehicles = read_mcap(glob.glob(str(tmp_path / "*_multicopter_*.mcap"))[0]).metadata["run_summary"]["vehicles"]
    for v in vehicles:
        assert v["counters"]["bad_signature"] == 0 and v["counters"]["setpoints"] > 100, v["counters"]
    logs = sorted(c.path("/var/log/private/aerial-cred").glob("*_aerial_*.mcap"))
    assert len(logs) == 1
    assert read_mcap(str(logs[0])).metadata["config"]["resolved"]["link"]["signing_key_file"] == "mavlink-key"
