"""`firmware-py run --config config/aerial.yaml`: the collaborative controller in real time.

One 20 ms loop (periodic timerfd + one epoll wait on the vehicles' sockets) drives every vehicle:
client i listens on host:client_base_port+i and talks to the vehicle at host:vehicle_base_port+i.
However the loop ends -- `--duration` seconds of the trajectory flown, SIGTERM, one vehicle's
FAULT, or the vehicles not coming up -- every vehicle it armed or flies is asked to Hold at once
(`hold_vehicles`), so none is left on the last setpoint for the offboard-loss failsafe.  It then
prints a JSON summary with the IAE/ITAE/ISE of the run (`at_stop`: each client's state when the
loop ended; `clients`: after the Hold); states and errors go to its MCAP file.

It speaks sd_notify as the excavator controller does (docs/systemd.md): READY=1 once every
vehicle has been heard (so `systemctl start` returns with the links up, or fails when they never
come), STATUS= once a second with each vehicle's state, WATCHDOG=1 from this loop itself (a hung
loop stops the pets and systemd kills it; the vehicles' offboard-loss failsafe then takes over),
STOPPING=1 when the loop ends, before the Hold requests.
"""
from __future__ import annotations

import json
import time

from drivers import aerial_config
from drivers.mavlink_link import pack_next
from drivers.mavlink_signing import now_timestamp
from drivers.mcap_log import json_schema
from drivers.process import DegradedLogNotice, EventLog, StopFlag
from drivers.run_marker import RunMarker
from drivers.sdnotify import Notifier
from drivers.socket_drops import QueueDropWatch
from drivers.timing import CycleWaiter, TimingStats
from firmware_py.aerial.app import AFTER_GAP, AerialApp
from firmware_py.aerial.links import VehicleLinks
from firmware_py.aerial.metrics import metrics

log_event = EventLog("firmware-py")
CHANNELS = {"/aerial/tracking": json_schema({"t_s": "number", "p_ned_m": "array:array:number",
                                             "p_ref_ned_m": "array:array:number", "sample_age_s": "array:number"},
                                            "AerialTracking"),
            "/aerial/client": json_schema({"t_s": "number", "sysid": "integer", "state": "string", "reason": "string"},
                                          "OffboardClientState"),
            # what replay needs to re-run the loop bit for bit (firmware_py/aerial/replay.py): every
            # datagram as received and as sent (hex), and every cycle's clock, with one sequence
            # number across the three so their interleaving is kept
            "/mavlink/rx": json_schema({"seq": "integer", "t_s": "number", "vehicle": "integer", "data": "string"},
                                       "MavlinkDatagram"),
            "/mavlink/tx": json_schema({"seq": "integer", "t_s": "number", "vehicle": "integer", "data": "string"},
                                       "MavlinkDatagram"),
            "/aerial/cycle": json_schema({"seq": "integer", "cycle": "integer", "t_s": "number", "overrun": "boolean"},
                                         "AerialCycle"),
            # a vehicle link's alarms: kind "rx_queue_dropped" (datagrams the kernel dropped from its
            # full receive queue, QueueDropWatch) or "foreign_source" (datagrams not from the vehicle)
            "/aerial/alarm": json_schema({"t_s": "number", "vehicle": "integer", "kind": "string", "count": "integer",
                                          "text": "string"}, "AerialAlarm"),
            # after the loop, outside the cycles replay re-runs: the Hold requests and where each vehicle ended
            "/aerial/stop": json_schema({"t_s": "number", "vehicle": "integer", "state": "string", "data": "string"},
                                        "AerialStop")}


def hold_vehicles(app, links, wait, t0: float, logger, limit_s: float = 0.6) -> None:
    """The loop has ended: every vehicle we armed or fly is asked to Hold until it accepts or its heartbeat
    says so (or limit_s runs out), so none is left on our last attitude setpoint for the
    offboard-loss failsafe's second.  The requests and the end state of each are logged.
    wait() is the loop's own cycle wait (timerfd + epoll), which drains replies as they come."""
    deadline = time.monotonic() + limit_s
    while True:
        now = time.monotonic() - t0
        links.drain()
        batch, pending = links.take(), False
        for i, c in enumerate(app.clients):
            for m in c.stop(now):
                data = pack_next(m, c.mav)
                links.send(i, data)
                batch.append(("/aerial/stop", time.monotonic_ns(), {"t_s": now, "vehicle": i, "state": c.state,
                                                                    "data": data.hex()}))
            pending = pending or c.hold_unanswered
        logger.log_batch(batch)
        if not pending or time.monotonic() > deadline:
            break
        wait()
    ends = [("/aerial/stop", time.monotonic_ns(), {"t_s": time.monotonic() - t0, "vehicle": i, "state": c.state,
                                                    "data": ""}) for i, c in enumerate(app.clients)]
    logger.log_batch(ends)
    for i, c in enumerate(app.clients):
        hold = ""
        if c.state == "FAULT" and (c.fault_hold is not None or c.fault_hold_answer is not None):
            # whether the vehicle said it holds: an operator must know which one may still be flying
            hold = (f" (its Hold request unanswered after {c.fault_hold[1]} tries)" if c.fault_hold is not None
                    else f" (Hold request answered: {c.fault_hold_answer})")
        log_event("info" if c.state in ("HOLD", "WAIT", "STREAM") or (c.state == "FAULT" and not c.fault_hold)
                  else "warning", f"vehicle {i + 1}: {c.state} at stop {c.reason}".rstrip() + hold)


def _status(app, t: float, duration_s: float, stats, stopping: bool = False) -> str:
    """One STATUS= line for `systemctl status`: each vehicle's state, the flight's progress, what
    the loop lost."""
    vehicles = ", ".join(f"vehicle {i + 1} {c.state}" for i, c in enumerate(app.clients))
    flight = ("trajectory not started" if app.t_exp0 is None
              else f"trajectory {min(t - app.t_exp0, duration_s):.0f} of {duration_s:g} s")
    return (f"{'stopping: ' if stopping else ''}{vehicles}; {flight}; loop gaps {app.loop_gaps['count']}, "
            f"overruns {stats.overruns}")


def _why_not_up(app) -> str:
    """What the links dropped, when that explains silence: frames refused by signing are the
    usual one (a wrong key, or this controller's clock more than a minute ahead of the vehicles':
    MAVLink refuses a new stream that far behind its own timestamp)."""
    said = []
    for i, d in enumerate(app.rx_dropped):
        parts = [f"{n} {kind.replace('_', ' ')}" for kind, n in d.items() if n]
        if parts:
            said.append(f"vehicle {i + 1}: " + ", ".join(parts))
    if not said:
        return ": nothing was heard from them" if all(c.hb is None for c in app.clients) else ""
    hint = (" (frames refused by signing: a key other than the vehicles', or a wall clock more than a "
            "minute ahead of theirs)") if any(d["signature_refused"] for d in app.rx_dropped) else ""
    return "; dropped from the links: " + "; ".join(said) + hint


def run_aerial(config_path: str, overrides: dict, law: str = "ntsm", dcc: bool = True, duration_s: float = 40.0) -> int:
    signing_ts = now_timestamp()     # recorded: replay signs with the same timestamps
    started = aerial_config.start(config_path, overrides, "aerial", {"name": "firmware-py aerial", "law": law, "dcc": dcc,
                                                                    "signing_initial_timestamp": signing_ts,
                                                                    # replay numbers its frames as this run did
                                                                    "mavlink_seq": "counted",
                                                                    "estimates_after_a_missed_cycle": AFTER_GAP[0],
                                                                    "offboard_loss_timeout": "from_vehicle"},
                                  CHANNELS, log_event)
    if isinstance(started, int):
        return started
    cfg, logger = started
    app = AerialApp(cfg, law, dcc, signing_timestamp=signing_ts, after_gap=AFTER_GAP[0])
    t0 = time.monotonic()
    try:
        links = VehicleLinks(app, cfg["link"], t0, log_event)
    except OSError as exc:
        log_event("error", f"cannot bind the client ports on {cfg['link']['host']}: {exc}")
        logger.finish({"exit": "bind failed"})
        return 4
    rcvbuf = links.receive_buffer_bytes

    period = cfg["controller"]["period_s"]
    waiter = CycleWaiter(period, [s.fileno() for s in links.socks], links.drain)
    stats = TimingStats(int(round(period * 1e9)))
    stop = StopFlag()
    sd = Notifier()
    ready_sent = False
    cycles_per_s = int(round(1.0 / period))             # STATUS= and the degraded-log notice, once a second
    log_notice = DegradedLogNotice(logger, log_event, cycles_per_s)
    seen = [None] * app.n
    overrun = False
    queue_drops = QueueDropWatch(links.socks)

    def queue_drop_alarms(now_ns: int, t: float, batch: list, force: bool = False) -> None:
        for i, n in queue_drops.poll(now_ns, force):
            text = (f"ALARM: vehicle {i + 1}: the kernel dropped {n} datagram(s) from this node's full receive "
                    f"queue (SO_RCVBUF {rcvbuf} bytes): it did not read the link in time")
            batch.append(("/aerial/alarm", now_ns, {"t_s": t, "vehicle": i, "kind": "rx_queue_dropped", "count": n, "text": text}))
            log_event("warning", text)
    log_event("info", f"aerial controller: {app.n} vehicles, law {law}{' + DCC' if dcc and law == 'ntsm' else ''}, "
                      f"{period * 1e3:.0f} ms loop, log {logger.path}")
    exit_code = 0
    marker = RunMarker.from_environment()
    previous = marker.previous()
    marker.arm("running")
    if previous:
        # after a crash or a watchdog kill, never arm the vehicles again by ourselves
        for c in app.clients:
            c.state, c.reason = "FAULT", f"restarted after an unclean stop ({previous}); not arming"
        log_event("error", f"restarted after an unclean stop ({previous}): the vehicles are not armed; "
                           f"stop and start the service to fly again")
    k = 0
    at_stop = None
    flown = False                                       # the trajectory has started
    try:
        while not stop.signal_name:
            n, wake, release = waiter.wait()
            t = time.monotonic() - t0
            links.drain()
            batch = links.take()
            batch.append(("/aerial/cycle", wake, {"seq": links.next_seq(), "cycle": k, "t_s": t, "overrun": overrun}))
            for i, out in enumerate(app.cycle(t, overrun)):
                for m in out:
                    data = pack_next(m, app.clients[i].mav)
                    links.send(i, data)
                    batch.append(("/mavlink/tx", wake, {"seq": links.next_seq(), "t_s": t, "vehicle": i,
                                                        "data": data.hex()}))
                c = app.clients[i]
                if seen[i] != c.state:
                    seen[i] = c.state
                    batch.append(("/aerial/client", wake, {"t_s": t, "sysid": i + 1, "state": c.state, "reason": c.reason}))
                    log_event("warning" if c.state == "FAULT" else "info", f"vehicle {i + 1}: {c.state} {c.reason}".rstrip())
            if app.t_exp0 is not None and not flown:
                flown = True
                log_event("info", f"trajectory started ({duration_s:g} s to fly)")
            if app.rows:
                r = app.rows[-1]
                batch.append(("/aerial/tracking", wake, {"t_s": r["t_s"], "p_ned_m": [list(x) for x in r["p"]],
                                                         "p_ref_ned_m": [list(x) for x in r["p_d"]],
                                                         "sample_age_s": list(r["age_s"])}))
            queue_drop_alarms(wake, t, batch)
            end = time.monotonic_ns()
            overrun = stats.record(n, wake, release, end)       # the next cycle's input, as on the excavator
            logger.log_batch(batch)
            log_notice.poll(k)
            if not ready_sent and all(c.hb is not None for c in app.clients):
                sd.ready(_status(app, t, duration_s, stats))
                ready_sent = True
            sd.pet(end)
            if k % cycles_per_s == 0:
                sd.status(_status(app, t, duration_s, stats))
            k += 1
            if app.faulted:
                exit_code = 3
                break
            if app.t_exp0 is not None and t - app.t_exp0 >= duration_s:
                break
            if app.t_exp0 is None and t > 60.0:
                log_event("error", "the vehicles did not come up within 60 s" + _why_not_up(app))
                exit_code = 3
                break
        at_stop = [(c.state, c.reason) for c in app.clients]
        # the watchdog ends here: systemd now allows TimeoutStopSec for the Hold and the log
        sd.status(_status(app, time.monotonic() - t0, duration_s, stats, stopping=True))
        sd.stopping()
        # a FAULT on one vehicle already asked that one to Hold; the others are still flying
        hold_vehicles(app, links, waiter.wait, t0, logger)
    finally:
        waiter.close()
        last: list = []                                 # drops since the last reading
        queue_drop_alarms(time.monotonic_ns(), time.monotonic() - t0, last, force=True)
        logger.log_batch(last)
        queue_dropped = queue_drops.counts              # datagrams lost in our full queues
        for i, n in enumerate(queue_dropped):
            if n > 0:
                log_event("warning", f"vehicle {i + 1}: {n} datagram(s) in all dropped from this node's full "
                                     "receive queue")
        for i, n in enumerate(app.rx_seq_lost):
            if n > 0:
                log_event("warning", f"vehicle {i + 1}: {n} frame(s) missing from its numbering (lost on the "
                                     "link or in the receive queue; modulo 256 per run of losses)")
        summary = {"law": law, "dcc": dcc, "experiment_s": (app.rows[-1]["t_s"] if app.rows else 0.0),
                   "at_stop": at_stop,
                   "clients": [(c.state, c.reason) for c in app.clients], "attitude_lead_s": app.leads(),
                   "rx_dropped": app.rx_dropped, "rx_queue_dropped": queue_dropped, "rx_seq_lost": app.rx_seq_lost,
                   "receive_buffer_bytes": rcvbuf,
                   "loop_gaps": app.loop_gaps,
                   "timing": stats.summary(),
                   "metrics": metrics(app.rows, app.n, period), "log": str(logger.path),
                   "stopped_by": stop.signal_name or ("fault" if exit_code else "duration"),
                   "sd_notify": {"sent": sd.sent, "errors": sd.errors, "watchdog_pets": sd.pets}}
        summary["log_records"] = logger.finish(summary)
        links.close()
        sd.close()
    print(json.dumps(summary), flush=True)
    if exit_code == 0 or stop.signal_name:
        marker.clear()
    return exit_code
