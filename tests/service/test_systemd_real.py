"""The controller under a real systemd (reliability rows 12, 14, 15): systemd 252 booted as PID 1
of a systemd-nspawn container over the host's own root (--volatile=yes: a throw-away /, /usr
from the host), the service deployed as `make install-service` deploys it (rig/install_service.py)
to a prefix bound into the container, the simulator on the host (the container shares its
network).  start -> READY, reload, a hang (SIGSTOP) killed by the watchdog and restarted into
the safe state, stop; then the aerial unit, one flight per start, taking its MAVLink signing key
as a systemd credential (LoadCredential=).  Skips, saying why, where systemd-nspawn cannot run."""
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
AERIAL_PORTS = ("--set link.vehicle_base_port=24880", "--set link.client_base_port=24840")


def _children(pid):
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


class Container:
    def __init__(self, units, console: Path):
        self.console = console.open("w")
        self.p = popen_child(["systemd-nspawn", "-D", "/", "--volatile=yes", "-b", "--register=no", "--keep-unit",
                                   "-M", f"hiltest{os.getpid()}", f"--bind-ro={PREFIX}",
                                   *[f"--bind-ro={u}:/etc/systemd/system/{u.name}" for u in units],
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

    def show(self, *props, unit="firmware-py"):
        out = self.run("systemctl", "show", "-p", ",".join(props), unit).stdout
        return dict(line.split("=", 1) for line in out.strip().splitlines())

    def journal(self, wait_for: str = "", timeout_s: float = 10.0, unit="firmware-py"):
        """The unit's journal; with wait_for, once that text is in it (journald lags the pipe)."""
        deadline = time.monotonic() + timeout_s
        while True:
            text = self.run("journalctl", "-u", unit, "--no-pager", "-o", "cat").stdout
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
                  "--set", "controller.exit_on_done=false",
                  *[x for a in ("--duration 2", *AERIAL_PORTS) for x in ("--aerial-arg", a)]])
    assert rc == 0
    sim = popen_child([os.path.join(BIN, "sim-hil"), "excavator", "--config", str(CONFIG),
                            "--set", f"logging.directory={tmp_path}", "--set", f"bus.port={PORT}"],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    c = None
    try:
        assert sim.stdout.readline().strip() == "READY"
        try:
            c = Container([PREFIX / "unit" / "firmware-py.service", PREFIX / "unit" / "firmware-py-aerial.service"],
                          tmp_path / "console.log")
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



def _key_files(tmp_path) -> Path:
    """The root-only credential the unit loads, and the same key for the vehicles on the host."""
    key = os.urandom(32).hex()
    root_only = PREFIX / "etc" / "mavlink.key"
    root_only.write_text(key + "\n")
    os.chmod(root_only, 0o600)
    vehicles_key = tmp_path / "vehicles.key"
    vehicles_key.write_text(key)
    os.chmod(vehicles_key, 0o600)
    return vehicles_key


def _fly_aerial(c, tmp_path, while_flying=None) -> tuple[dict, str, list]:
    """The vehicles on the host, `systemctl start firmware-py-aerial` (Type=notify: it returns at
    READY=1, both vehicles heard), while_flying(c, status) once systemd's StatusText says both
    fly, then until the unit is inactive or failed.  Returns (the unit's properties, its journal,
    the vehicles' summaries)."""
    vehicles_key = _key_files(tmp_path)
    sets = [x for a in AERIAL_PORTS for x in a.split()]
    sim = popen_child([os.path.join(BIN, "sim-hil"), "multicopter", "--config", str(ROOT / "config" / "aerial.yaml"),
                       *sets, "--set", f"link.signing_key_file={vehicles_key}", "--set", f"logging.directory={tmp_path}"],
                      stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    props = ("ActiveState", "Result", "ExecMainStatus", "NRestarts", "StatusText", "MainPID")
    try:
        assert sim.stdout.readline().strip() == "READY"
        c.run("systemctl", "start", "firmware-py-aerial", timeout=120)
        s = c.show(*props, unit="firmware-py-aerial")
        assert s["ActiveState"] == "active" and s["StatusText"].startswith("vehicle 1 "), s
        assert "WAIT" not in s["StatusText"], s                  # READY=1 only once both were heard
        deadline = time.monotonic() + 120
        acted = while_flying is None
        while time.monotonic() < deadline:
            s = c.show(*props, unit="firmware-py-aerial")
            if s["ActiveState"] in ("inactive", "failed"):
                break
            if not acted and "vehicle 1 FLYING, vehicle 2 FLYING" in s["StatusText"]:
                while_flying(c, s)
                acted = True
            time.sleep(0.2)
        assert acted, s
    finally:
        sim.send_signal(signal.SIGTERM)
        sim_out, _ = sim.communicate(timeout=30)
    vehicles = json.loads(sim_out.strip().splitlines()[-1])["vehicles"]
    return s, c.journal(unit="firmware-py-aerial"), vehicles


def test_the_aerial_unit_takes_its_signing_key_as_a_credential_and_flies_once(container, tmp_path):
    """firmware-py-aerial.service as make install-service renders it (here with a 2 s flight and
    a port pair of its own appended to ExecStart), under a real systemd: without the root-only
    key file the unit does not start (LoadCredential=, 243/CREDENTIALS); with it PID 1 hands the
    service (a dynamic user) its own copy, `link.signing_key_file=mavlink-key` finds it under
    $CREDENTIALS_DIRECTORY, and the flight runs to its end: both vehicles (on the host, signing
    with the same key) flown, none of the controller's frames refused, exit 0, not restarted."""
    c = container
    (PREFIX / "etc" / "mavlink.key").unlink(missing_ok=True)
    assert c.run("systemctl", "start", "firmware-py-aerial", check=False, timeout=60).returncode != 0
    s = c.show("ActiveState", "ExecMainStatus", unit="firmware-py-aerial")
    assert s["ActiveState"] == "failed" and s["ExecMainStatus"] == "243", s        # 243: EXIT_CREDENTIALS
    c.run("systemctl", "reset-failed", "firmware-py-aerial", check=False)
    s, journal, vehicles = _fly_aerial(c, tmp_path)
    assert s["ActiveState"] == "inactive" and s["Result"] == "success" and s["ExecMainStatus"] == "0", (s, journal[-3000:])
    assert s["NRestarts"] == "0"
    summary = json.loads(next(ln for ln in reversed(journal.splitlines()) if ln.startswith("{")))
    assert summary["at_stop"] == [["FLYING", ""], ["FLYING", ""]] and summary["stopped_by"] == "duration", summary
    assert summary["clients"] == [["HOLD", ""], ["HOLD", ""]], summary
    assert summary["sd_notify"]["watchdog_pets"] > 5 and summary["sd_notify"]["errors"] == 0, summary["sd_notify"]
    for v in vehicles:
        assert v["counters"]["bad_signature"] == 0 and v["counters"]["setpoints"] > 100, v["counters"]
        assert v["failsafes"] == [], v["failsafes"]             # asked to Hold, not left to the failsafe
    logs = sorted(c.path("/var/log/private/firmware-py-aerial").glob("*_aerial_*.mcap"))
    assert len(logs) == 1
    assert read_mcap(str(logs[0])).metadata["config"]["resolved"]["link"]["signing_key_file"] == "mavlink-key"


def test_a_hung_aerial_controller_is_killed_by_the_watchdog_and_the_vehicles_fail_safe(container, tmp_path):
    """The aerial unit's WatchdogSec: the controller's process stopped (SIGSTOP) in flight stops
    its loop's pets; systemd kills it ('watchdog') and, Restart=no, leaves it failed; both
    vehicles, their setpoints gone, enter the offboard-loss failsafe after COM_OF_LOSS_T."""
    c = container

    def hang(c, s):
        c.run("kill", "-STOP", s["MainPID"])
    s, journal, vehicles = _fly_aerial(c, tmp_path, while_flying=hang)
    assert s["ActiveState"] == "failed" and s["Result"] == "watchdog" and s["NRestarts"] == "0", (s, journal[-3000:])
    assert "Watchdog timeout" in journal, journal[-3000:]
    for v in vehicles:
        assert len(v["failsafes"]) == 1, v["failsafes"]
        lost_s = v["failsafes"][0]["t_s"] - v["failsafes"][0]["last_setpoint_t_s"]
        assert 1.0 <= lost_s <= 1.1, v["failsafes"]         # within COM_OF_LOSS_T (PX4's 1 s) + 0.1 s
