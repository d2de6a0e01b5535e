"""The controller as a systemd-style daemon (issue 6): the sd_notify protocol seen on a real
AF_UNIX datagram socket standing in for systemd's, SIGHUP reloads (good, invalid, restart-only),
SIGTERM, and the unit file gated by systemd-analyze."""
import json
import os
import re
import shutil
import signal
import socket
import struct
import subprocess
import sys
import time

import pytest

from drivers.mcap_read import read_mcap
from drivers.sdnotify import Notifier
from tests.conftest import CONFIG
from drivers.children import popen_child

BIN = os.path.dirname(sys.executable)
PORT = 43131          # the tests' own multicast port


def test_notifier_sends_datagrams_and_paces_the_watchdog(tmp_path):
    path = str(tmp_path / "notify")
    rx = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    rx.bind(path)
    n = Notifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "200000", "WATCHDOG_PID": str(os.getpid())})
    assert n.enabled and n.watchdog_ns == 100_000_000          # pet every WATCHDOG_USEC / 2
    n.ready("RUN")
    assert rx.recv(4096) == b"READY=1\nSTATUS=RUN"
    assert n.pet(1_000_000_000) and not n.pet(1_050_000_000) and n.pet(1_100_000_000)
    assert rx.recv(4096) == b"WATCHDOG=1" and rx.recv(4096) == b"WATCHDOG=1"
    n.reloading()
    msg = rx.recv(4096).decode().split("\n")
    assert msg[0] == "RELOADING=1" and abs(int(msg[1].split("=")[1]) - time.monotonic_ns() // 1000) < 1_000_000
    other = Notifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "200000", "WATCHDOG_PID": "1"})
    assert other.watchdog_ns == 0 and not other.pet(10**12)    # WATCHDOG_PID is someone else's
    off = Notifier({})
    assert not off.enabled and not off.ready() and not off.pet(10**12)
    rx.close()
    gone = Notifier({"NOTIFY_SOCKET": str(tmp_path / "nobody")})
    assert not gone.ready() and gone.errors == 1               # counted, never raised


SO_TIMESTAMPNS = 35   # <asm-generic/socket.h>; not exported by Python's socket module


def _collect(sock, until, out):
    """Gather datagrams with the kernel's arrival stamp (the sender's send time, give or take the
    syscall), not the moment this busy test process gets round to reading them."""
    sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    sock.settimeout(0.05)
    while time.monotonic() < until:
        try:
            data, anc, _, _ = sock.recvmsg(4096, socket.CMSG_SPACE(16))
        except socket.timeout:
            continue
        stamp = [struct.unpack("qq", d[:16]) for lvl, typ, d in anc if lvl == socket.SOL_SOCKET and typ == SO_TIMESTAMPNS]
        assert stamp, "no SO_TIMESTAMPNS on a datagram"
        out.append((stamp[0][0] + stamp[0][1] * 1e-9, data.decode()))


@pytest.mark.system
def test_ready_watchdog_reload_and_stop_as_systemd_sees_them(tmp_path):
    notify = str(tmp_path / "notify")
    rx = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    rx.bind(notify)
    cfg = tmp_path / "rig.yaml"
    cfg.write_text(f"base: {CONFIG}\ncontroller: {{exit_on_done: false}}\n")
    sets = ["--set", f"logging.directory={tmp_path}", "--set", f"bus.port={PORT}"]
    sim = popen_child([os.path.join(BIN, "sim-hil"), "excavator", "--config", str(CONFIG), *sets],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    assert sim.stdout.readline().strip() == "READY"
    env = dict(os.environ, NOTIFY_SOCKET=notify, WATCHDOG_USEC="200000")
    fw = popen_child([os.path.join(BIN, "firmware-py"), "run", "--config", str(cfg), *sets],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    got = []
    try:
        # until READY=1 (start-up takes 0.7-1.7 s with numba, with the machine's load), then 3 s
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and not any(m.startswith("READY=1") for _, m in got):
            _collect(rx, time.monotonic() + 0.1, got)
        _collect(rx, time.monotonic() + 3.0, got)
        cfg.write_text(f"base: {CONFIG}\ncontroller: {{exit_on_done: false, boom: {{kw: 0.002}}}}\n")   # a gain
        fw.send_signal(signal.SIGHUP)
        _collect(rx, time.monotonic() + 1.0, got)
        cfg.write_text(f"base: {CONFIG}\ncontroller: {{exit_on_done: false, boom: {{kw: 5.0}}}}\n")     # out of range
        fw.send_signal(signal.SIGHUP)
        _collect(rx, time.monotonic() + 1.0, got)
        cfg.write_text(f"base: {CONFIG}\ncontroller: {{exit_on_done: false, period_s: 0.005}}\n")     # restart-only
        fw.send_signal(signal.SIGHUP)
        _collect(rx, time.monotonic() + 1.0, got)
        t_term = time.monotonic()
        fw.send_signal(signal.SIGTERM)
        out, err = fw.communicate(timeout=15)
        t_exit = time.monotonic()
        _collect(rx, time.monotonic() + 0.2, got)
    finally:
        if fw.poll() is None:
            fw.kill()
        sim.send_signal(signal.SIGTERM)
        sim.communicate(timeout=20)
        rx.close()
    assert fw.returncode == 0 and t_exit - t_term < 10.0               # TimeoutStopSec of the unit
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["final_state"] == "STOPPING"
    texts = [m for _, m in got]
    ready = [i for i, m in enumerate(texts) if m.startswith("READY=1")]
    assert ready and "sensors live" in texts[ready[0]]
    reloads = [i for i, m in enumerate(texts) if m.startswith("RELOADING=1")]
    assert len(reloads) == 3 and all("MONOTONIC_USEC=" in texts[i] for i in reloads)
    for i in reloads:                                                   # each reload ends in READY=1
        assert any(j > i and texts[j].startswith("READY=1") for j in range(i + 1, len(texts)))
    assert texts[-1] == "STOPPING=1"
    pets = [t for t, m in got if m == "WATCHDOG=1"]
    gaps = [b - a for a, b in zip(pets, pets[1:])]
    print(f"watchdog pets {len(pets)}, gap max {max(gaps) * 1e3:.1f} ms")
    assert len(pets) > 40 and max(gaps) < 0.2, max(gaps)               # every 100 ms, never a 200 ms hole
    assert any(m.startswith("STATUS=RUN") or "STATUS=RUN" in m for m in texts)
    # what was wrong, in the journal line and in the log; the old gains stayed
    assert "reload refused" in err and "controller.boom.kw" in err and "controller.period_s" in err
    log = read_mcap(summary["log"])
    events = [r for _, r in log.topic("/ctrl/config")]
    assert [e["event"] for e in events] == ["reloaded", "reload refused", "reload refused"]
    assert events[0]["controller"]["boom"]["kw"] == 0.002
    assert events[1]["controller"]["boom"]["kw"] == 0.002 and "controller.boom.kw" in events[1]["detail"]
    assert "period_s" in events[2]["detail"]
    # each reload was read beside the loop, which kept commanding: the valve driver never timed
    # out (a reload inside the cycle took 35-90 ms against its 50 ms timeout, and the controller
    # then faulted on the driver's status; the final state above would be FAULT)
    assert all(e["read_ms"] > 0 for e in events)
    states = [r["name"] for _, r in log.topic("/ctrl/state")]
    assert states == ["WAIT_SENSORS", "READY", "RUN", "STOPPING"], states
    cmds = [r for _, r in log.topic("/ctrl/command")]
    assert cmds[-1]["currents_ma"] == [0.0] * 6 and not cmds[-1]["energise"]
    # the recording replays bit for bit, the live reload included
    from firmware_py.replay import replay
    rep = replay(summary["log"])
    assert rep["mismatched_cycles"] == 0 and rep["cycles"] > 500, rep["first_mismatch"]


@pytest.mark.system
def test_the_aerial_controller_speaks_sd_notify_from_its_loop(tmp_path):
    """The aerial controller as its Type=notify unit runs it: READY=1 only once both vehicles
    have been heard, STATUS= with each vehicle's state while they fly, WATCHDOG=1 from the 20 ms
    loop every WATCHDOG_USEC / 2 without a hole, STOPPING=1 when the flight ends and no pet after
    it (systemd's watchdog is off from there; the Hold requests run under TimeoutStopSec)."""
    from tests.aerial.conftest import vehicles
    vport, cport = 25080, 25040
    notify = str(tmp_path / "notify")
    rx = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    rx.bind(notify)
    got = []
    try:
        with vehicles(tmp_path, vport, cport, 60):
            env = dict(os.environ, NOTIFY_SOCKET=notify, WATCHDOG_USEC="200000")
            fw = popen_child([os.path.join(BIN, "firmware-py"), "run", "--config", str(CONFIG.parent / "aerial.yaml"),
                              "--set", f"link.vehicle_base_port={vport}", "--set", f"link.client_base_port={cport}",
                              "--set", f"logging.directory={tmp_path}", "--duration", "3"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
            deadline = time.monotonic() + 90.0
            while time.monotonic() < deadline and fw.poll() is None:
                _collect(rx, time.monotonic() + 0.2, got)
            out, err = fw.communicate(timeout=30)
            _collect(rx, time.monotonic() + 0.2, got)
    finally:
        rx.close()
    assert fw.returncode == 0, err[-2000:]
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["at_stop"] == [["FLYING", ""], ["FLYING", ""]] and summary["stopped_by"] == "duration"
    texts = [m for _, m in got]
    ready = [i for i, m in enumerate(texts) if m.startswith("READY=1")]
    assert len(ready) == 1, texts
    # both heard, neither flying yet: the setpoint stream comes before arming
    assert "STATUS=vehicle 1 " in texts[ready[0]] and "vehicle 2 " in texts[ready[0]]
    assert "WAIT" not in texts[ready[0]] and "FLYING" not in texts[ready[0]], texts[ready[0]]
    assert any("vehicle 1 FLYING, vehicle 2 FLYING; trajectory 1 of 3 s" in m for m in texts), texts
    stopping = texts.index("STOPPING=1")
    assert "STATUS=stopping: vehicle 1 FLYING, vehicle 2 FLYING; trajectory 3 of 3 s" in texts[stopping - 1]
    assert "WATCHDOG=1" not in texts[stopping:]
    pets = [t for t, m in got[:stopping] if m == "WATCHDOG=1"]
    gaps = [b - a for a, b in zip(pets, pets[1:])]
    print(f"aerial watchdog pets {len(pets)}, gap max {max(gaps) * 1e3:.1f} ms")
    assert len(pets) > 30 and max(gaps) < 0.2, max(gaps)      # every 100 ms, never a 200 ms hole
    assert summary["sd_notify"]["watchdog_pets"] == len(pets) and summary["sd_notify"]["errors"] == 0
    # the first pet comes with the loop's first cycle, before READY=1: a loop that hangs while
    # the vehicles come up is killed too
    assert got.index((pets[0], "WATCHDOG=1")) < ready[0]


def _render_unit(tmp_path, aerial=False):
    """A unit as make install-service renders it, for a prefix whose venv has the binary
    (verify fails on a missing ExecStart binary)."""
    from rig.install_service import AERIAL_TEMPLATE, render
    prefix = tmp_path / "opt"
    (prefix / "venv" / "bin").mkdir(parents=True)
    (prefix / "venv" / "bin" / "firmware-py").symlink_to(os.path.join(BIN, "firmware-py"))
    unit = tmp_path / ("firmware-py-aerial.service" if aerial else "firmware-py.service")
    if aerial:
        unit.write_text(render(prefix, CONFIG.parent / "aerial.yaml", template=AERIAL_TEMPLATE))
    else:
        unit.write_text(render(prefix, CONFIG))
    return unit


def _gate(unit):
    v = subprocess.run(["systemd-analyze", "verify", str(unit)], capture_output=True, text=True, timeout=60)
    assert v.returncode == 0 and v.stderr.strip() == "", v.stderr        # verify exits 0 on typos: read stderr
    # --threshold counts in tenths of the 0-10 exposure score: 50 is the 5.0
    s = subprocess.run(["systemd-analyze", "security", "--offline=true", "--threshold=50", str(unit)],
                       capture_output=True, text=True, timeout=60)
    score = float(re.search(r"Overall exposure level for \S+: ([0-9.]+)", s.stdout).group(1))
    assert s.returncode == 0 and score <= 5.0, s.stdout[-500:]


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze is not installed here")
def test_the_aerial_unit_verifies_clean_is_hardened_and_never_starts_by_itself(tmp_path):
    """One flight per operator's start: no [Install] section and no restart; the signing key a
    credential from the root-only file beside the configuration."""
    unit = _render_unit(tmp_path, aerial=True)
    _gate(unit)
    text = "\n".join(ln for ln in unit.read_text().splitlines() if not ln.startswith("#"))
    assert "[Install]" not in text and "Restart=no" in text and "WantedBy" not in text
    assert f"LoadCredential=mavlink-key:{CONFIG.parent}/mavlink.key" in text
    assert "--set link.signing_key_file=mavlink-key" in text
    assert not any(f"@{k}@" in text for k in ("PREFIX", "CONFIG", "ETC", "DOCS")), text
    for key in ("Type=notify", "NotifyAccess=main", "WatchdogSec=", "TimeoutStopSec=", "KillMode=mixed",
                "LogsDirectory=", "NoNewPrivileges=yes",
                "ProtectSystem=strict", "ProtectHome=yes", "PrivateTmp=yes", "DynamicUser=yes", "UMask=0077",
                "IPAddressAllow=localhost"):
        assert key in text, key
    assert "AF_CAN" not in text


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze is not installed here")
def test_unit_file_verifies_clean_and_is_hardened(tmp_path):
    unit = _render_unit(tmp_path)
    _gate(unit)
    text = unit.read_text()
    for key in ("Type=notify", "NotifyAccess=main", "WatchdogSec=", "Restart=on-failure", "TimeoutStopSec=",
                "KillMode=mixed", "ExecReload=", "LogsDirectory=", "NoNewPrivileges=yes", "ProtectSystem=strict",
                "ProtectHome=yes", "PrivateTmp=yes", "RestrictAddressFamilies=", "UMask=0077", "LimitRTPRIO=",
                "LimitMEMLOCK="):
        assert key in text, key


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze is not installed here")
def test_a_typo_in_the_unit_is_caught(tmp_path):
    unit = _render_unit(tmp_path)
    unit.write_text(unit.read_text().replace("KillMode=mixed", "KillMod=mixed"))
    v = subprocess.run(["systemd-analyze", "verify", str(unit)], capture_output=True, text=True, timeout=60)
    assert "KillMod" in v.stderr
