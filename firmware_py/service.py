"""`firmware-py run`: the controller process.

Order matters: the MCAP writer process and its queue are created first (before any
real-time setting, so the queue's feeder thread is an ordinary thread), then the bus, then
the real-time options, then the loop.  Signal handlers only set flags; the loop sees them
at the next cycle boundary, makes the outputs safe, finishes the log and exits 0.
Events go to stderr one per line with sd-daemon severity prefixes (<3> error, <4>
warning, <6> info), which journald turns into priorities.
"""
from __future__ import annotations

import json
import sys
import threading
import time

from drivers.errors import ConfigError
from drivers.can import fast_encoder, fast_receiver
from drivers.can.bus import ForeignAlarm, QueueDropAlarm
from drivers.mcap_log import json_schema
from drivers.run_marker import RunMarker
from drivers.process import CAN_CHANNELS, DegradedLogNotice, EventLog, StopFlag, load_config, start_node
from drivers.sdnotify import Notifier
from drivers.timing import CycleWaiter, ScheduledGc, TimingStats, apply_realtime
from firmware_py import __version__
from firmware_py.control import run_step
from firmware_py.core import ControllerCore
from firmware_py.hardware.excavator_can import bus_names as hw_names, rx_record, tx_record
from firmware_py.excavator import (DONE, F_OVERRUN, F_RESTART, FAULT, READY, RUN, STATE_NAMES, STOPPING,
                                   ExcavatorController)

log_event = EventLog("firmware-py")

CHANNELS = {
    **CAN_CHANNELS,
    "/ctrl/inputs": json_schema({"cycle": "integer", "angle_rad": "array:number", "rate_rad_s": "array:number",
                                 "pressure_pa": "array:number", "missed_cycles": {"type": "object"},
                                 "sample_index": {"type": "object"}, "masquerade": "integer", "overrun": "boolean",
                                 "valve_fb": {"type": ["array", "null"], "items": {"type": "array"}}},
                                "ControllerInputs"),
    "/ctrl/command": json_schema({"cycle": "integer", "state": "integer", "currents_ma": "array:number",
                                  "energise": "boolean", "fault_bits": "integer"}, "ValveCommand"),
    "/ctrl/control": json_schema({"cycle": "integer", "t_run_s": "number", "l_ref_m": "array:number",
                                  "l_m": "array:number", "e_m": "array:number", "u": "array:number",
                                  "tip_ref_m": "array:number", "tip_meas_m": "array:number",
                                  "tip_normal_error_m": "number"}, "ControlLaw"),
    "/ctrl/timing": json_schema({"cycle": "integer", "expirations": "integer", "wake_latency_us": "number",
                                 "compute_us": "number", "overrun": "boolean"}, "LoopTiming"),
    "/ctrl/state": json_schema({"cycle": "integer", "state": "integer", "name": "string", "reason": "string",
                                "fault_bits": "integer"}, "StateChange"),
    "/ctrl/config": json_schema({"cycle": "integer", "event": "string", "detail": "string",
                                 "controller": {"type": "object"}, "read_ms": "number"}, "ConfigChange"),
    "/ctrl/payload": json_schema({"cycle": "integer", "t_run_s": "number", "mass_kg": "number",
                                  "moment_kg_m": "array:number", "groups": {"type": "object"}, "used": "integer",
                                  "rejected": "integer", "resets": "integer", "friction": {"type": "object"}},
                                 "PayloadEstimate"),
}


def _first_difference(a, b, path=""):
    """Dotted key of the first place two configurations differ, or None."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            d = _first_difference(a.get(k), b.get(k), f"{path}.{k}".lstrip("."))
            if d:
                return d
        return None
    return None if a == b else path


def reload_config(old: dict, path: str, overrides: dict) -> tuple:
    """(new cfg, '') if the file is valid and differs only where a running loop may change;
    else (None, what was wrong).  Geometry, bus, task, period and law need a restart."""
    try:
        new = load_config(path, overrides)
    except ConfigError as exc:
        return None, str(exc)
    live = set(ExcavatorController.LIVE_KEYS)
    strip = lambda c: {**c, "controller": {k: v for k, v in c["controller"].items() if k not in live}}  # noqa: E731
    diff = _first_difference(strip(old), strip(new))
    if diff:
        return None, (f"key '{diff}' changed: only the controller's gains and limits change while running "
                      f"({', '.join(sorted(live))}); restart the service for the rest")
    return new, ""


class BackgroundReload:
    """reload_config off the loop's thread.  Reading, merging and checking the YAML took 35-90 ms
    here, longer than the valve driver's command timeout (50 ms then): done inside a cycle, every SIGHUP
    in RUN stopped the commands long enough for the driver to drop its coils and disarm (found by
    the controller's driver-status check, 2026-12-16).  The loop starts one on SIGHUP and applies
    its result at the first cycle boundary after it is done; meanwhile the interpreter switches
    threads every 0.5 ms instead of 5 so the loop's wake-ups are not held behind the parser (the
    scheduled collector has automatic GC off, so the parser's garbage cannot stall it either)."""

    SWITCH_S = 0.0005

    def __init__(self, old: dict, path: str, overrides: dict):
        self.result = None
        self.t0_ns = time.monotonic_ns()
        self.took_ms = None              # from SIGHUP to a result, once done
        self._switch = sys.getswitchinterval()
        sys.setswitchinterval(self.SWITCH_S)
        self._thread = threading.Thread(target=self._run, args=(old, path, overrides), name="config-reload",
                                        daemon=True)
        self._thread.start()

    def _run(self, old, path, overrides):
        try:
            self.result = reload_config(old, path, overrides)
        except Exception as exc:          # anything unforeseen refuses the reload, never the loop
            self.result = (None, f"reload failed: {type(exc).__name__}: {exc}")

    def done(self) -> bool:
        if self._thread.is_alive():
            return False
        if self.took_ms is None:
            self.took_ms = (time.monotonic_ns() - self.t0_ns) / 1e6
            sys.setswitchinterval(self._switch)
        return True


def _jsonable(v):
    if isinstance(v, float) and v != v:
        return None
    return v


def cycle_records(k: int, inp, out, rx_frames: list, tx_frames: list, expirations: int, wake: int, release: int,
                  end: int, overrun: bool) -> list:
    """One cycle's log records: the frames, what the controller saw, sent and computed, its timing."""
    batch = [("/can/rx", f[2], rx_record(f)) for f in rx_frames]
    batch += [("/can/tx", end, tx_record(f)) for f in tx_frames]
    batch.append(("/ctrl/inputs", wake, {"cycle": k, "angle_rad": [_jsonable(v) for v in inp.angle_rad],
                                         "rate_rad_s": [_jsonable(v) for v in inp.rate_rad_s],
                                         "pressure_pa": [_jsonable(v) for v in inp.pressure_pa],
                                         "missed_cycles": inp.missed_cycles, "sample_index": inp.sample_index,
                                         "masquerade": inp.masquerade,
                                         "overrun": inp.overrun, "valve_fb": inp.valve_fb}))
    batch.append(("/ctrl/command", end, {"cycle": k, "state": out.state, "currents_ma": out.currents_ma,
                                         "energise": out.energise, "fault_bits": out.fault_bits}))
    if out.diag:
        batch.append(("/ctrl/control", wake, dict(out.diag, cycle=k)))
    batch.append(("/ctrl/timing", wake, {"cycle": k, "expirations": expirations,
                                         "wake_latency_us": (wake - release) / 1e3,
                                         "compute_us": (end - wake) / 1e3, "overrun": overrun}))
    return batch


def run(config_path: str, dbc_path: str | None, overrides: dict) -> int:
    # the compiled RUN step and receiver first: loading them takes seconds in the emulated guest, and a bus opened
    # before that would fill its socket unread and drop frames (counter jumps once the loop runs)
    run_step.load()
    fast_receiver.load()
    fast_encoder.load()
    node = start_node(config_path, dbc_path, overrides, "firmware",
                      {"name": "firmware-py", "version": __version__}, CHANNELS, log_event, hw_names)
    if isinstance(node, int):
        return node
    cfg, logger, bus, log_path = node.cfg, node.logger, node.bus, node.logger.path
    core = ControllerCore(cfg, bus, node.codec, exit_states=(DONE, FAULT, STOPPING))
    stop = StopFlag(reload=True)
    sd = Notifier()
    ready_sent = False
    status_every = max(1, int(round(1.0 / core.period_s)))
    reloads_seen = 0
    reload_job = None
    stopping_sent = False
    log_degraded = False
    log_notice = DegradedLogNotice(logger, log_event, 1)    # asked at the STATUS= period
    marker = RunMarker.from_environment()
    previous = marker.previous()
    marker.arm("running")
    if previous:
        # never re-energise after a crash, a watchdog kill or a FAULT exit: hold safe, stay up
        core.app.fault(F_RESTART, f"restarted after an unclean stop ({previous}); outputs held safe until "
                                  f"an operator stops and starts the service")
    applied = apply_realtime(cfg["realtime"], log_event)
    log_event("info", f"started: bus {cfg['bus']['interface']} {cfg['bus']['channel']}, period "
                      f"{core.period_s * 1e3:.1f} ms, log {log_path}, rt: {', '.join(applied) or 'none'}")
    wall_period_s = core.period_s * cfg["realtime"]["time_scale"]   # > 1: slow-motion rig (see config)
    period_ns = int(round(wall_period_s * 1e9))
    waiter = CycleWaiter(wall_period_s, [bus.fileno()], core.hw.poll, cfg["realtime"]["prewarm_us"] * 1000,
                         core.rehearse)
    stats = TimingStats(period_ns)
    collector = ScheduledGc(cfg["realtime"]["gc_scheduled"])
    exit_on_done = cfg["controller"]["exit_on_done"]
    seen_transitions = 0
    overrun = False
    linger = 0
    app = core.app
    # the queue empties in microseconds here, in about 1.3 s in the emulated guest (~300 frames at
    # python-can's 4 ms a frame under TCG); the budget only bounds a flooded bus
    foreign = ForeignAlarm()
    queue_drops = QueueDropAlarm(bus)
    stale = core.hw.discard_backlog(50 * period_ns)
    if stale:
        log_event("info", f"{stale} frames queued before the first cycle discarded (logged as stale_at_start)")
    while True:
        n, wake, release = waiter.wait()
        batch = []
        if stop.signal_name:
            if not stopping_sent:
                sd.stopping()
                stopping_sent = True
            app.stop(f"{stop.signal_name} received")
        if reload_job is None and stop.reload_requests != reloads_seen:   # SIGHUP: read it beside the loop
            reloads_seen = stop.reload_requests
            sd.reloading()
            reload_job = BackgroundReload(cfg, config_path, overrides)
        if reload_job is not None and reload_job.done():                  # applied at a cycle boundary
            (new, why), took_ms = reload_job.result, reload_job.took_ms
            reload_job = None
            if new is None:
                log_event("error", f"reload refused, the running configuration stays: {why}")
                batch.append(("/ctrl/config", wake, {"cycle": app.k, "event": "reload refused", "detail": why,
                                                     "controller": cfg["controller"], "read_ms": took_ms}))
            else:
                cfg = new
                app.reconfigure(cfg["controller"])
                exit_on_done = cfg["controller"]["exit_on_done"]
                log_event("info", f"configuration reloaded (read in {took_ms:.0f} ms beside the loop): "
                                  "gains and limits in effect from this cycle")
                batch.append(("/ctrl/config", wake, {"cycle": app.k, "event": "reloaded", "detail": config_path,
                                                     "controller": cfg["controller"], "read_ms": took_ms}))
            sd.ready(f"{STATE_NAMES[app.state]}; reload {'refused: ' + why if new is None else 'applied'}")
        inp, out, rx_frames, tx_frames = core.cycle(overrun=overrun)
        end = time.monotonic_ns()
        overrun = stats.record(n, wake, release, end)
        stats.record_parts(wake, core.read_done_ns, core.step_done_ns, end)
        k = app.k
        core.hw.overruns = stats.overruns
        core.hw.max_period_us = max(core.hw.max_period_us, int(stats.last_period_us))
        batch += cycle_records(k, inp, out, rx_frames, tx_frames, n, wake, release, end, overrun)
        if core.payload_record is not None:
            batch.append(("/ctrl/payload", wake, core.payload_record))
        foreign.poll(bus.stats, wake, batch, log_event)
        queue_drops.poll(bus.stats, wake, batch, log_event)
        while seen_transitions < len(app.transitions):
            kk, st, reason = app.transitions[seen_transitions]
            seen_transitions += 1
            batch.append(("/ctrl/state", wake, {"cycle": kk, "state": st, "name": STATE_NAMES[st], "reason": reason,
                                                "fault_bits": app.fault_bits}))
            log_event("error" if st == FAULT else "info", f"state {STATE_NAMES[st]}: {reason}")
        logger.log_batch(batch)
        if not ready_sent and app.state in (READY, RUN):
            sd.ready(f"{STATE_NAMES[app.state]}: sensors live")
            ready_sent = True
        elif not ready_sent and app.fault_bits & F_RESTART:
            # up and holding safe after an unclean restart: started, as far as systemd goes
            sd.ready(f"FAULT: {app.reason}")
            ready_sent = True
        if not app.fault_bits & F_OVERRUN and not stopping_sent:   # an overrunning loop stops petting
            sd.pet(end)
        collector.after_cycle()
        if k % status_every == 0 and not stopping_sent:
            log_degraded = log_notice.poll(k)              # disk full: say so, keep controlling
            sd.status(f"{STATE_NAMES[app.state]} cycle {k}, overruns {stats.overruns}, rx rejected {core.hw.rx.rejected}"
                      + (f", log drops {logger.dropped}" if logger.dropped else "")
                      + (f", FOREIGN DATAGRAMS {bus.stats.rx_foreign_dropped}" if bus.stats.rx_foreign_dropped else "")
                      + (f", RX QUEUE DROPS {bus.stats.rx_queue_dropped}" if bus.stats.rx_queue_dropped > 0 else "")
                      + (f", LOG DEGRADED: {logger.error}" if log_degraded else ""))
        if app.state == STOPPING or stop.signal_name or (exit_on_done and app.state in (DONE, FAULT)
                                                         and not app.fault_bits & F_RESTART):
            linger += 1
            if app.state == STOPPING or linger > 10:   # keep sending safe outputs for 10 cycles first
                break
    # the last commands (every coil 0 mA, driver disabled) go into the log like every other frame
    logger.log_batch([("/can/tx", time.monotonic_ns(), tx_record(f)) for f in core.hw.safe()])
    if not stopping_sent:
        sd.stopping()
    waiter.close()
    timing = stats.summary()
    timing["prewarms"] = waiter.prewarms
    bus.update_queue_drops()
    rx = core.hw.rx
    summary = {"final_state": STATE_NAMES[app.state], "reason": app.reason, "fault_bits": app.fault_bits,
               "transitions": [(k, STATE_NAMES[s], r) for k, s, r in app.transitions],
               "timing": timing, "frames": {"rx_accepted": rx.accepted, "rx_rejected": rx.rejected,
                                            "rejects": rx.rejects, "rx_stale_at_start": core.hw.discarded_at_start,
                                            "bus": bus.stats.as_dict(),
                                            "tx_clamped_signals": core.hw.clamped},
               "log": str(log_path), "sd_notify": {"sent": sd.sent, "errors": sd.errors, "watchdog_pets": sd.pets}}
    result = logger.finish(summary)
    sd.close()
    summary["log_records"] = result
    bus.close()
    print(json.dumps(summary), flush=True)
    log_event("info", f"stopped in {STATE_NAMES[app.state]}; log {log_path} "
                      f"({result['records_written']} records, {result['records_dropped']} dropped)")
    if stop.signal_name or app.state != FAULT:      # an operator's stop, or the task done: clean
        marker.clear()
        return 0
    marker.arm(f"exited in FAULT: {app.reason}")
    return 3
