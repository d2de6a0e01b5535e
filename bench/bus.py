"""The bus between the two processes (udp_multicast on loopback): one-way frame latency
sim -> controller and controller -> sim, the sensor-to-command path without the wait for the
next cycle, loss at the production rate (all from one HIL run's two MCAP logs, both processes
stamping CLOCK_MONOTONIC on the same host), and the frame rate a receiver keeps up with."""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

from drivers.mcap_read import read_mcap
from rig.cells import ROOT
from drivers.children import popen_child

PORT = 43151


def _pct(v, q):
    s = sorted(v)
    return s[min(len(s) - 1, int(q * (len(s) - 1) + 0.5))] if s else float("nan")


def latency_from_logs(fw_log: str, sim_log: str) -> dict:
    fw, sim = read_mcap(fw_log), read_mcap(sim_log)
    sent_by_sim = {(r["id"], r["data"]): r["tx_ns"] for _, r in sim.topic("/can/tx") if "tx_ns" in r}
    sent_by_fw = {(r["id"], r["data"]): r["tx_ns"] for _, r in fw.topic("/can/tx") if "tx_ns" in r}
    down, arrivals = [], []                       # sim -> controller
    for _, r in fw.topic("/can/rx"):
        if r["result"] == "stale_at_start":       # queued before the loop ran: no flight time
            continue
        t = sent_by_sim.get((r["id"], r["data"]))
        if t is not None:
            down.append(r["rx_ns"] - t)
            arrivals.append((r["rx_ns"], r["rx_ns"] - t))
    up = {}                                       # controller -> sim, by frame
    for _, r in sim.topic("/can/rx"):
        t = sent_by_fw.get((r["id"], r["data"]))
        if t is not None:
            up[(r["id"], r["data"])] = r["rx_ns"] - t
    # sensor-to-command: newest sensor frame's flight + the cycle's work until its command left
    # + that command's flight; the wait from the frame's arrival to the cycle's wake is left out
    wakes = [t for t, _ in fw.topic("/ctrl/timing")]
    cmds = {}
    for t, r in fw.topic("/can/tx"):
        cmds.setdefault(t, []).append(r)
    cmd_times = sorted(cmds)
    s2c, j, newest = [], 0, None
    ci = 0
    for wake in wakes:
        while j < len(arrivals) and arrivals[j][0] <= wake:
            newest = arrivals[j]
            j += 1
        while ci < len(cmd_times) and cmd_times[ci] < wake:
            ci += 1
        if newest is None or ci >= len(cmd_times):
            continue
        first = cmds[cmd_times[ci]][0]
        flight = up.get((first["id"], first["data"]))
        if flight is not None:
            s2c.append(newest[1] + (first["tx_ns"] - wake) + flight)
    sensor_ids = {r["id"] for _, r in sim.topic("/can/tx")}
    fw_rx = fw.topic("/can/rx")
    t0, t1 = fw_rx[0][1]["rx_ns"], fw_rx[-1][1]["rx_ns"]
    sent_window = sum(1 for _, r in sim.topic("/can/tx") if t0 <= r.get("tx_ns", 0) <= t1 - 50_000_000)
    got = sum(1 for _, r in fw_rx if r["id"] in sensor_ids and t0 <= r["rx_ns"])
    return {"sim_to_ctrl_p50_us": _pct(down, 0.5) / 1e3, "sim_to_ctrl_p99_us": _pct(down, 0.99) / 1e3,
            "ctrl_to_sim_p50_us": _pct(list(up.values()), 0.5) / 1e3,
            "ctrl_to_sim_p99_us": _pct(list(up.values()), 0.99) / 1e3,
            "sensor_to_command_p50_us": _pct(s2c, 0.5) / 1e3, "sensor_to_command_p99_us": _pct(s2c, 0.99) / 1e3,
            "frames_matched": len(down) + len(up), "sim_frames_sent": sent_window,
            "loss": max(0.0, 1.0 - got / sent_window) if sent_window else float("nan")}


def hil_latency() -> dict:
    from firmware_py.demo import run_demo
    with tempfile.TemporaryDirectory(prefix="bench-bus-") as d:
        rc, r = run_demo(str(ROOT / "config" / "excavator.yaml"), [f"logging.directory={d}", f"bus.port={PORT}"],
                         quiet=True)
        return latency_from_logs(r["firmware"]["log"], r["sim"]["log"])


_RECEIVER = r"""
import sys, time
from drivers.can.bus import UdpMulticastBus
bus = UdpMulticastBus(sys.argv[1], int(sys.argv[2]), 1 << 24)
print("READY", flush=True)
n, quiet_since = 0, None
while True:
    f = bus.recv()
    if f is None:
        now = time.monotonic()
        quiet_since = quiet_since or now
        if n and now - quiet_since > 0.5:
            break
        if not n and now - quiet_since > 10:
            break
        time.sleep(0.0002)
        continue
    quiet_since = None
    n += 1
print(n, flush=True)
"""


def sustainable_rate(group: str = "239.74.163.2", rates=(5_000, 10_000, 20_000, 40_000), seconds: float = 1.0) -> dict:
    """Paced bursts of `rate` frames/s for `seconds` (bounded: at most 40,000 frames each) from
    this process to a receiver process on the same host; loss per rate."""
    from drivers.can.bus import UdpMulticastBus
    out = {}
    for rate in rates:
        rx = popen_child([sys.executable, "-c", _RECEIVER, group, str(PORT + 1)], stdout=subprocess.PIPE, text=True,
                              cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)))
        assert rx.stdout.readline().strip() == "READY"
        tx = UdpMulticastBus(group, PORT + 1, 1 << 20)
        total = int(rate * seconds)
        t0 = time.monotonic()
        data = bytes(8)
        for i in range(total):
            target = t0 + i / rate
            while time.monotonic() < target:
                pass
            tx.send(0x0CFF1090, data)
        tx.close()
        got = int(rx.communicate(timeout=30)[0].strip().splitlines()[-1])
        out[rate] = {"sent": total, "received": got, "loss": 1.0 - got / total}
    ok = [r for r, v in out.items() if v["loss"] == 0.0]
    return {"per_rate": out, "sustainable_frames_s": max(ok) if ok else 0}
