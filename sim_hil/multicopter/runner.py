"""`sim-hil multicopter`: N virtual PX4 vehicles in real time on UDP (PX4 SITL's ports).

Vehicle i listens on host:vehicle_base_port+i and talks to host:client_base_port+i until the
first datagram arrives; from then on it talks to that datagram's sender, for good, as PX4's UDP
link does (mavlink_receiver.cpp locks its partner on the first datagram on loopback and never
re-learns it; it still reads datagrams from anyone).  Loopback by default.  Ticks are paced by a periodic timerfd; the
sockets are drained as they become readable.  Ground truth and every mode/arming/failsafe
event go to this process's own MCAP file.
"""
from __future__ import annotations

import json
import socket
import time

from drivers import aerial_config
from drivers.mavlink_link import pack_next
from drivers.mcap_log import json_schema
from drivers.process import DegradedLogNotice, EventLog, StopFlag
from drivers.socket_drops import QueueDropWatch, set_receive_buffer
from drivers.timing import CycleWaiter, TimingStats
from sim_hil.multicopter.sim import MulticopterSim

log_event = EventLog("sim-hil")
CHANNELS = {
    "/sim/vehicle_truth": json_schema({"t_s": "number", "sysid": "integer", "p_ned_m": "array:number",
                                       "v_ned_m_s": "array:number", "q": "array:number", "armed": "boolean",
                                       "mode": "string"}, "VehicleTruth"),
    "/sim/events": json_schema({"t_s": "number", "sysid": "integer", "text": "string"}, "VehicleEvent"),
}


def run_multicopter(config_path: str, duration_s: float, overrides: dict) -> int:
    started = aerial_config.start(config_path, overrides, "multicopter", {"name": "sim-hil multicopter"}, CHANNELS, log_event)
    if isinstance(started, int):
        return started
    cfg, logger = started
    sim = MulticopterSim(cfg)
    host = cfg["link"]["host"]
    socks, remotes = [], []
    try:
        for i in range(len(sim.vehicles)):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind((host, cfg["link"]["vehicle_base_port"] + i))
            rcvbuf = set_receive_buffer(s, cfg["link"]["receive_buffer_bytes"])
            s.setblocking(False)
            socks.append(s)
            remotes.append((host, cfg["link"]["client_base_port"] + i))
    except OSError as exc:
        log_event("error", f"cannot bind the vehicle ports on {host}: {exc}")
        logger.finish({"exit": "bind failed"})
        return 4
    by_fd = {s.fileno(): i for i, s in enumerate(socks)}
    received, sent = [0] * len(socks), [0] * len(socks)
    partner, partners = [False] * len(socks), []       # partners: (vehicle, address) to announce

    def drain():
        for s in socks:
            i = by_fd[s.fileno()]
            while True:
                try:
                    data, addr = s.recvfrom(65536)
                except BlockingIOError:
                    break
                received[i] += 1
                if not partner[i]:
                    # PX4 locks its partner on the first datagram: a client that later writes from
                    # another address is still obeyed but never answered
                    partner[i] = True
                    remotes[i] = addr
                    partners.append((i, addr))
                for msg in sim.receive(i, data):
                    s.sendto(pack_next(msg, sim.vehicles[i].link.mav), remotes[i])
                    sent[i] += 1

    stop = StopFlag()
    log_notice = DegradedLogNotice(logger, log_event, int(round(1.0 / sim.period_s)))
    waiter = CycleWaiter(sim.period_s, [s.fileno() for s in socks], drain)
    stats = TimingStats(int(round(sim.period_s * 1e9)))
    n_events = [0] * len(socks)
    queue_drops = QueueDropWatch(socks)
    log_event("info", f"{len(sim.vehicles)} virtual PX4 vehicles on {host}:{cfg['link']['vehicle_base_port']}+i "
                      f"-> {cfg['link']['client_base_port']}+i, control {1 / sim.period_s:.0f} Hz, log {logger.path}")
    print("READY", flush=True)
    truth_every = max(1, int(round(0.02 / sim.period_s)))
    exit_code = 0
    held: list = []                 # the last tick's telemetry, sent at the next wake
    try:
        while not stop.signal_name and (duration_s <= 0 or sim.t < duration_s):
            n, wake, release = waiter.wait()
            batch = []
            for _ in range(n):
                # a tick integrates the period that starts now, so its telemetry describes the
                # state one period ahead: it leaves at the next wake, when that state is due,
                # never before (a vehicle cannot report its future)
                for i, msgs in held:
                    for m in msgs:
                        socks[i].sendto(pack_next(m, sim.vehicles[i].link.mav), remotes[i])
                    sent[i] += len(msgs)
                held = sim.tick()
                now = time.monotonic_ns()
                for i, addr in partners:
                    text = f"partner {addr[0]}:{addr[1]}"            # PX4: "partner IP: ..."
                    batch.append(("/sim/events", now, {"t_s": sim.t, "sysid": sim.vehicles[i].sysid, "text": text}))
                    log_event("info", f"vehicle {sim.vehicles[i].sysid}: {text}")
                partners.clear()
                for i, v in enumerate(sim.vehicles):
                    ev = v.link.events
                    for t_ev, text in ev[n_events[i]:]:
                        batch.append(("/sim/events", now, {"t_s": t_ev, "sysid": v.sysid, "text": text}))
                        log_event("info", f"vehicle {v.sysid}: {text}")
                    n_events[i] = len(ev)
                    if sim.k % truth_every == 0:
                        st = v.state
                        batch.append(("/sim/vehicle_truth", now, {"t_s": sim.t, "sysid": v.sysid, "p_ned_m": list(st.p),
                                                                  "v_ned_m_s": list(st.v), "q": list(st.q),
                                                                  "armed": v.link.armed, "mode": v.link.mode_name}))
            for i, dropped in queue_drops.poll(wake):
                text = (f"ALARM: the kernel dropped {dropped} datagram(s) from this vehicle's full receive queue "
                        f"(SO_RCVBUF {rcvbuf} bytes): the simulator did not read the link in time")
                batch.append(("/sim/events", wake, {"t_s": sim.t, "sysid": sim.vehicles[i].sysid, "text": text}))
                log_event("warning", f"vehicle {sim.vehicles[i].sysid}: {text}")
            stats.record(n, wake, release, time.monotonic_ns())
            logger.log_batch(batch)
            log_notice.poll(sim.k)
    except Exception as exc:       # whatever went wrong, the log is finished and the sockets closed
        log_event("error", f"simulator stopped by {type(exc).__name__}: {exc}")
        exit_code = 5
    waiter.close()
    queue_drops.poll(time.monotonic_ns(), force=True)
    summary = {"sim_time_s": sim.t, "timing": stats.summary(), "log": str(logger.path),
               "vehicles": [{"sysid": v.sysid, "counters": v.link.counters, "mode": v.link.mode_name,
                             "failsafes": v.link.failsafe_log,
                             "armed": v.link.armed, "datagrams_in": received[i], "datagrams_out": sent[i],
                             "datagrams_queue_dropped": queue_drops.counts[i], "receive_buffer_bytes": rcvbuf}
                            for i, v in enumerate(sim.vehicles)],
               "stopped_by": stop.signal_name or "duration"}
    summary["log_records"] = logger.finish(summary)
    for s in socks:
        s.close()
    print(json.dumps(summary), flush=True)
    return exit_code
