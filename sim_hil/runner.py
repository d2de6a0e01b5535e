"""`sim-hil excavator`: the plant in real time on the configured bus.

Ticks are paced by a periodic timerfd on CLOCK_MONOTONIC; simulated time is the tick count,
so a late tick is caught up (several ticks back to back) rather than stretching time.
Ground truth goes to this process's own MCAP file, never onto the bus.
"""
from __future__ import annotations

import json
import math
import time

from drivers.can.bus import ForeignAlarm, QueueDropAlarm
from drivers.foxglove import FRAME_TRANSFORMS_SCHEMA, SCENE_UPDATE_SCHEMA, frame_transforms, scene_update
from drivers.mcap_log import json_schema
from drivers.process import CAN_CHANNELS, DegradedLogNotice, EventLog, StopFlag, start_node
from drivers.timing import CycleWaiter, TimingStats, apply_realtime
from sim_hil import __version__
from sim_hil.ecu.excavator_can import bus_names as ecu_names
from sim_hil.excavator_sim import SIM_STOPPING, ExcavatorSim
from sim_hil.plants.excavator import SWING

log_event = EventLog("sim-hil")

CHANNELS = {
    **CAN_CHANNELS,
    # Foxglove's 3D panel: the machine's frames at the sensor rate, its bodies once a second
    "/tf": FRAME_TRANSFORMS_SCHEMA,
    "/scene": SCENE_UPDATE_SCHEMA,
    "/sim/ground_truth": json_schema({"t_s": "number", "tip_x_m": "number", "tip_y_m": "number",
                                      "joint_angle_rad": "array:number", "joint_rate_rad_s": "array:number",
                                      "cyl_length_m": "array:number", "chamber_pressure_pa": "array:number",
                                      "spool_pos": "array:number", "pump_pressure_pa": "array:number",
                                      "coil_current_a": "array:number"}, "ExcavatorGroundTruth"),
    "/sim/timing": json_schema({"tick": "integer", "expirations": "integer", "wake_latency_us": "number",
                                "compute_us": "number"}, "SimTiming"),
    "/sim/valve_driver": json_schema({"t_s": "number", "setpoint_ma": "array:number", "armed": "array:boolean",
                                      "timed_out": "array:boolean"}, "ValveDriverState"),
    "/sim/faults": json_schema({"t_s": "number", "kind": "string", "message": "string", "source": "string",
                                "start_s": "number"}, "InjectedFault"),
    "/sim/plant": json_schema({"t_s": "number", "variant": "string", "after_run_s": "number"}, "PlantChange"),
}


def _fault_control(port: int):
    """The runtime fault channel: JSON datagrams on 127.0.0.1:port, e.g.
    {"kind": "drop", "message": "ANG_BOOM", "duration_s": 0.5}; each is answered with
    {"ok": true, "start_s": ...} or {"error": "..."}."""
    import socket
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", port))
    s.setblocking(False)
    return s


def _serve_faults(sock, sim, batch, now_ns):
    while True:
        try:
            data, addr = sock.recvfrom(4096)
        except BlockingIOError:
            return
        try:
            spec = json.loads(data)
            f = sim.faults.inject(spec, sim.t_ns)
            reply = {"ok": True, "start_s": f.start_ns / 1e9}
            batch.append(("/sim/faults", now_ns, {"t_s": sim.t_ns / 1e9, "kind": f.kind, "message": f.message or "",
                                                   "source": "control", "start_s": f.start_ns / 1e9}))
            log_event("warning", f"fault injected: {f.kind} {f.message or ''} from t = {f.start_ns / 1e9:.3f} s")
        except Exception as exc:          # a bad request is answered, never fatal
            reply = {"error": f"{type(exc).__name__}: {exc}"}
        sock.sendto(json.dumps(reply).encode(), addr)


def run_excavator(config_path: str, dbc_path: str | None, duration_s: float | None, overrides: dict) -> int:
    node = start_node(config_path, dbc_path, overrides, "sim", {"name": "sim-hil", "version": __version__},
                      CHANNELS, log_event, ecu_names)
    if isinstance(node, int):
        return node
    cfg, logger, bus, log_path = node.cfg, node.logger, node.bus, node.logger.path
    duration = cfg["simulation"]["duration_s"] if duration_s is None else duration_s
    sim = ExcavatorSim(cfg, bus, node.codec)
    stop = StopFlag()
    s = cfg["simulation"]
    applied = apply_realtime({"sched_fifo_priority": s["sched_fifo_priority"], "cpu": s["cpu"], "mlockall": False,
                              "cpu_dma_latency_zero": False, "gc_freeze": s["sched_fifo_priority"] > 0}, log_event)
    tick_s = sim.tick_ns * 1e-9
    scale = cfg["realtime"]["time_scale"]        # wall seconds per simulated second
    waiter = CycleWaiter(tick_s * scale, [bus.fileno()], sim.poll)
    stats = TimingStats(waiter.period_ns)
    log_event("info", f"excavator running: bus {cfg['bus']['interface']} {cfg['bus']['channel']}, "
                      f"tick {tick_s * 1e3:.1f} ms, plant step {sim.h_s * 1e3:.2f} ms"
                      + (f", slow motion x{scale:g}" if scale != 1.0 else "") + f", log {log_path}"
                      + (f", rt: {', '.join(applied)}" if applied else ""))
    control = _fault_control(cfg["simulation"]["fault_control_port"]) if cfg["simulation"]["fault_control_port"] else None
    links = tuple(cfg["machine"]["links"][j]["length_m"] for j in ("boom", "arm", "bucket"))
    tr = cfg["trajectory"]
    a = math.radians(tr["incline_deg"])
    x0, y0 = tr["start_tip_m"]
    task_line = [(x0, y0), (x0 - tr["distance_m"] * math.cos(a), y0 - tr["distance_m"] * math.sin(a))]
    next_scene_ns = 0
    print("READY", flush=True)
    exit_code = 0
    foreign = ForeignAlarm()
    queue_drops = QueueDropAlarm(bus)
    log_notice = DegradedLogNotice(logger, log_event, int(round(1.0 / tick_s)))
    while not stop.signal_name and (duration <= 0 or sim.t_ns < duration * 1e9):
        n, wake, release = waiter.wait()
        batch = []
        if control is not None:
            _serve_faults(control, sim, batch, wake)
        try:
            for _ in range(n):   # catch up missed ticks: simulated time never stretches
                rx_log, tx_log, gt = sim.tick()
                batch += [("/can/rx", f["rx_ns"], f) for f in rx_log]
                now = time.monotonic_ns()
                batch += [("/can/tx", now, f) for f in tx_log]
                if sim.plant_events:
                    for ev in sim.plant_events:
                        batch.append(("/sim/plant", now, ev))
                        log_event("info", f"plant changed: {ev['variant']} at t = {ev['t_s']:.3f} s "
                                          f"({ev['after_run_s']:.2f} s after the controller's RUN)")
                    sim.plant_events.clear()
                if gt is not None:
                    batch.append(("/sim/ground_truth", now, gt))
                    batch.append(("/tf", now, frame_transforms(now, gt["joint_angle_rad"], sim.x[SWING], links)))
                    if now >= next_scene_ns:
                        batch.append(("/scene", now, scene_update(now, links, task_line)))
                        next_scene_ns = now + 1_000_000_000
                    d = sim.ecu.driver
                    batch.append(("/sim/valve_driver", now, {"t_s": sim.t_ns * 1e-9, "setpoint_ma": list(d.setpoint_ma),
                                                             "armed": list(d.armed), "timed_out": list(d.timed_out)}))
        except FloatingPointError as exc:
            log_event("error", str(exc))
            exit_code = 5
            break
        end = time.monotonic_ns()
        stats.record(n, wake, release, end)
        foreign.poll(bus.stats, wake, batch, log_event)
        queue_drops.poll(bus.stats, wake, batch, log_event)
        batch.append(("/sim/timing", wake, {"tick": sim.k, "expirations": n, "wake_latency_us": (wake - release) / 1e3,
                                            "compute_us": (end - wake) / 1e3}))
        logger.log_batch(batch)
        log_notice.poll(sim.k)
    sim.state = SIM_STOPPING
    # tell the controller we are going (logged too: every frame sent is in the log)
    logger.log_batch([("/can/tx", time.monotonic_ns(), sim.send(*sim.ecu.heartbeat_frame(SIM_STOPPING, sim.t_ns)))
                      for _ in range(2)])
    waiter.close()
    if control is not None:
        control.close()
    rx = sim.ecu.rx
    bus.update_queue_drops()
    summary = {"sim_time_s": sim.t_ns * 1e-9, "timing": stats.summary(),
               "frames": {"rx_accepted": rx.accepted, "rx_rejected": rx.rejected, "rejects": rx.rejects,
                          "bus": bus.stats.as_dict()},
               "valve_driver_timeouts": sim.ecu.driver.timeouts, "faults_applied": sim.faults.applied,
               "log": str(log_path),
               "stopped_by": stop.signal_name or "duration"}
    result = logger.finish(summary)
    summary["log_records"] = result
    bus.close()
    print(json.dumps(summary), flush=True)
    log_event("info", f"stopped after {sim.t_ns * 1e-9:.2f} s simulated; log {log_path}")
    return exit_code
