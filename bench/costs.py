"""What one cycle costs, part by part, measured on the real objects in lockstep (no wall-clock
pacing, so nothing but the work is timed); and how fast the plants run.

Excavator controller: receive (draining the bus through the receiver: decode, checks, cache),
inputs (building the controller's inputs), control law (the state machine and the RUN step),
encode + send, log enqueue (building the cycle's records and one put on the real MCAP writer's
queue); compute is the first four together, what the live loop counts (it builds the log records
after its outputs are sent), whole cycle all five.  With the interpreted receiver
(`controller.compiled_step: false`) receive is also split into decode (the codec alone on the
same frames) and checks (the rest).  The live loop's rehearsal (`realtime.prewarm_us`) is not
mirrored: here a cycle follows the plant's tick with no sleep in between, so there is no idle
time to refill caches after (in lockstep a rehearsal and a 300 us sleep made it slower, 64 -> 85
us p50); the live loop's figures (`bench loop`) include it.  Garbage
collection as configured (`realtime.gc_scheduled`: after each cycle, outside the timed parts, as
the live loop does), but the plant shares the process here, so its garbage is collected too.
"""
from __future__ import annotations

import copy
import gc
import tempfile
import time

import firmware_py.core as core
from drivers import aerial_config, excavator_config
from drivers.mcap_log import McapLogger
from drivers.timing import ScheduledGc
from firmware_py.core import ControllerCore
from firmware_py.excavator import RUN
from firmware_py.service import CHANNELS, cycle_records
from rig.cells import DBC, ROOT

clock = time.perf_counter_ns
SLACK_S = 0.001          # idle time after each timed controller cycle (see _TimedCore.cycle)


def _pct(values, q):
    s = sorted(values)
    return s[min(len(s) - 1, int(q * (len(s) - 1) + 0.5))] if s else float("nan")


class _TimedCore(ControllerCore):
    """ControllerCore.cycle, with each part timed (same calls, same order)."""

    def __init__(self, cfg, bus, codec, logger, floor=(), state=RUN):
        super().__init__(cfg, bus, codec)
        self.state = state             # the controller state whose cycles are timed
        # floor: loop counts of fixed work timed in turn with the cycle (see excavator_cycle_costs)
        self.floor = tuple(floor)
        self.turn = 0
        self.codec = codec
        self.logger = logger
        self.collector = ScheduledGc(cfg["realtime"]["gc_scheduled"])
        self.parts = {k: [] for k in ("receive", "decode", "checks", "inputs", "control law", "encode + send",
                                      "log enqueue", "compute", "whole cycle")}
        for n in self.floor:
            self.parts[f"floor {n}"] = []
        self._seen = []
        if not self.hw.compiled:
            # the frames, to time the codec alone on them (decode); only the interpreted receiver
            # reports that split, so a compiled run's receive does not carry the tap's cost
            recv = bus.recv

            def tapped():
                f = recv()
                if f is not None:
                    self._seen.append(f)
                return f
            bus.recv = tapped

    def cycle(self, overrun: bool = False):
        hw, app = self.hw, self.app
        self._seen = []
        if self.floor:
            self.turn = (self.turn + 1) % (len(self.floor) + 1)
            if self.turn:                  # this cycle times the fixed work instead
                n = self.floor[self.turn - 1]
                t0 = clock()
                _busy(n)
                dt = clock() - t0
                if app.state == self.state:
                    self.parts[f"floor {n}"].append(dt)
                self.last = ControllerCore.cycle(self, overrun)
                self.logger.log_batch(cycle_records(app.k, *self.last, 1, t0, t0, clock(), False))
                self.collector.after_cycle()
                time.sleep(SLACK_S)
                return self.last
        t0 = clock()
        hw.poll()
        t1 = clock()
        inp, rx_frames = hw.read(overrun)
        t2 = clock()
        out = app.step(inp)
        t3 = clock()
        tx = hw.write(out)
        t4 = clock()
        self.logger.log_batch(cycle_records(app.k, inp, out, rx_frames, tx, 1, t0, t0, t4, False))
        t5 = clock()
        td0 = clock()
        for f in self._seen:                      # the codec alone on the same frames
            self.codec.decode(f.frame_id, f.data)
        decode = clock() - td0
        if app.state == self.state:
            p = self.parts
            p["receive"].append(t1 - t0)
            if not hw.compiled:       # the compiled receiver decodes and checks in one call
                p["decode"].append(decode)
                p["checks"].append(max(0, (t1 - t0) - decode))
            p["inputs"].append(t2 - t1)
            p["control law"].append(t3 - t2)
            p["encode + send"].append(t4 - t3)
            p["log enqueue"].append(t5 - t4)
            p["compute"].append(t4 - t0)          # what the live loop times: read, step, write
            p["whole cycle"].append(t5 - t0)
        self.last = (inp, out, rx_frames, tx)
        self.collector.after_cycle()              # as the live loop with gc_scheduled (not timed)
        # the live loop then waits for its next period; without that idle time the queue's feeder
        # thread (pickling this cycle's records, GIL-bound) runs inside the next cycle's timed
        # parts, which a lockstep run 50x faster than real time would otherwise make the rule
        time.sleep(SLACK_S)
        return self.last


def excavator_cycle_costs(config="excavator.yaml", max_s=12.0, overrides: dict | None = None, floor=(),
                          state=RUN) -> dict:
    """Each part's p50 / p99 / max over the RUN cycles (state=READY: over the cycles before the
    run, whose state step is a few checks: what the receive, inputs and send cost around almost
    no control law).  floor: loop counts of fixed interpreter
    work (_busy) to time in turn with the cycle in the same run ("floor <n>" parts): after the
    same plant tick and the same idle time, so their spread is the machine's alone (no variation
    in the work), side by side with the compute's."""
    from rig.cells import with_overrides
    from sim_hil.lockstep import run_lockstep
    cfg = with_overrides(excavator_config.load(ROOT / "config" / config), overrides or {})
    with tempfile.TemporaryDirectory() as d:
        logger = McapLogger(f"{d}/costs.mcap", CHANNELS, {}, 0.1, 20000)
        try:
            res = run_lockstep(cfg, str(DBC), lambda bus, codec: _TimedCore(cfg, bus, codec, logger, floor, state),
                               max_s=max_s)
        finally:
            gc.enable()                               # ScheduledGc turned it off
            logger.finish()
    parts = res["node"].parts
    return {k: {"p50_us": _pct(v, 0.5) / 1e3, "p99_us": _pct(v, 0.99) / 1e3, "max_us": max(v) / 1e3, "n": len(v)}
            for k, v in parts.items() if v}


def payload_tracker_cost() -> dict:
    """The online payload tracker's update (identification.recursive.online) on the readings of
    the configured slow motion with its payload change, in lockstep: p50 / p99 / max.  The live
    loop runs it after the cycle's command is sent, so it is not part of the compute."""
    from firmware_py.ident.gravity import true_parameters
    from rig.identify import track_payload
    cfg = excavator_config.load(ROOT / "config" / "excavator.yaml")
    rc = cfg["identification"]["recursive"]
    made = core.payload_tracker
    times = []

    def timed_tracker(*args, **kw):
        tr = made(*args, **kw)
        update = tr.update

        def timed(*a):
            t0 = clock()
            ok = update(*a)
            times.append(clock() - t0)
            return ok
        tr.update = timed
        return tr

    core.payload_tracker = timed_tracker       # rig.identify imports it at the call
    try:
        track_payload(cfg, cfg, true_parameters(cfg["machine"]), cfg["plant_variants"][rc["change_variant"]],
                      rc["change_at_s"])
    finally:
        core.payload_tracker = made
    return {"p50_us": _pct(times, 0.5) / 1e3, "p99_us": _pct(times, 0.99) / 1e3, "max_us": max(times) / 1e3,
            "n": len(times)}


def _busy(n: int) -> int:
    """Fixed interpreter work: the same instructions every call."""
    acc = 0
    for i in range(n):
        acc += i * i
    return acc


def floor_iterations(target_us: float, max_s: float = 5.0) -> int:
    """Loop count of _busy whose median in situ (timed where the compute is) is target_us: two
    counts measured alternately in one lockstep run, a straight line through them.  In situ the
    work costs a fixed cold-cache part plus a part per iteration, hence the line."""
    counts = (300, 2400)
    res = excavator_cycle_costs(max_s=max_s, floor=counts)
    (n1, t1), (n2, t2) = [(n, res[f"floor {n}"]["p50_us"]) for n in counts]
    per = (t2 - t1) / (n2 - n1)
    return max(10, int(round(n1 + (target_us - t1) / per))) if per > 0 else n2


def excavator_plant_speed(seconds=10.0) -> dict:
    """Real-time factor of the simulator's tick (plant RK4 at the production step, sensors,
    ECUs, codec) with the valve driver fed commands from a lockstep controller: the lockstep
    run's wall time less the controller's own cycles."""
    from sim_hil.lockstep import run_lockstep
    cfg = excavator_config.load(ROOT / "config" / "excavator.yaml")
    ctrl_ns = [0]

    class TimedCore(ControllerCore):
        def cycle(self, overrun: bool = False):
            t0 = clock()
            out = super().cycle(overrun)
            ctrl_ns[0] += clock() - t0
            return out

    t0 = clock()
    res = run_lockstep(cfg, str(DBC), lambda bus, codec: TimedCore(cfg, bus, codec), max_s=seconds)
    plant_s = (clock() - t0 - ctrl_ns[0]) / 1e9
    sim_s = res["sim"].t_ns / 1e9
    return {"simulated_s": sim_s, "wall_s": plant_s, "rt_factor": sim_s / plant_s,
            "step_s": 1.0 / cfg["simulation"]["plant_rate_hz"]}


def tip_integration_error() -> dict:
    """Open-loop tip error of the production RK4 step against a 4x finer one (sim_hil.accuracy)."""
    from sim_hil.accuracy import tip_error_vs_fine
    cfg = excavator_config.load(ROOT / "config" / "excavator.yaml")
    seq = [(0.45, 0, 0.40, 0, 0, 0.35), (0, 0.42, 0, 0.45, 0.40, 0), (0.50, 0, 0, 0.40, 0, 0.42), (0, 0, 0, 0, 0, 0)]
    return tip_error_vs_fine(cfg, seq, hold_s=1.5)


def aerial_config_for(n: int) -> dict:
    cfg = aerial_config.load(ROOT / "config" / "aerial.yaml")
    cfg = copy.deepcopy(cfg)
    v0 = cfg["vehicles"]
    cfg["vehicles"] = [{"mass_kg": v0[i % len(v0)]["mass_kg"], "start_ned_m": [0.0, 1.5 * i, 0.0]} for i in range(n)]
    ctl = cfg["controller"]
    for k in ("nominal_mass_kg", "ntsm", "pid"):
        ctl[k] = [copy.deepcopy(ctl[k][i % len(ctl[k])]) for i in range(n)]
    return aerial_config.load_dict(cfg)


def aerial_costs(n: int, duration_s: float = 10.0) -> dict:
    from rig.aerial import run
    from sim_hil.multicopter.sim import MulticopterSim
    cfg = aerial_config_for(n)
    MulticopterSim(cfg, signing_timestamp=1).tick()     # load the compiled stepping before timing
    r = run(cfg, cfg["controller"], "ntsm", True, duration_s=duration_s)
    c = r["cycle_ns"]
    sim_s = r["sim"].t
    return {"vehicles": n, "cycle_p50_us": _pct(c, 0.5) / 1e3, "cycle_p99_us": _pct(c, 0.99) / 1e3,
            "cycle_max_us": max(c) / 1e3, "cycles": len(c), "sim_rt_factor": sim_s / r["sim_wall_s"],
            "clients": r["clients"],
            "parts": {k: {"p50_us": _pct(v, 0.5) / 1e3, "p99_us": _pct(v, 0.99) / 1e3} for k, v in r["parts_ns"].items()}}


def aerial_drain_cost(stalls_s=(0.5, 1.5, 4.0), per_s: int = 300, repeats: int = 3) -> list:
    """What the first drain after a stall of the controller costs: each of two vehicles' queues
    holding stall x per_s datagrams of its telemetry mix (LOCAL_POSITION_NED and ATTITUDE at
    100 Hz, ATTITUDE_QUATERNION at 50 Hz, the rest heartbeats' share), read by the controller's
    own links (firmware_py/aerial/links.py: recv, decode, client bookkeeping, record) over real
    loopback sockets.  The median of `repeats` per stall; the queues must hold it all
    (link.receive_buffer_bytes), or what is lost is counted."""
    import socket
    import statistics
    from pymavlink.dialects.v20 import common as mavlink2
    from drivers.mavlink_link import pack_next
    from drivers.socket_drops import socket_drops
    from firmware_py.aerial.app import AerialApp
    from firmware_py.aerial.links import VehicleLinks
    cfg = aerial_config_for(2)
    cfg["link"]["vehicle_base_port"], cfg["link"]["client_base_port"] = 24580 + 190, 24540 + 190
    app = AerialApp(cfg, signing_timestamp=10**9)
    links = VehicleLinks(app, cfg["link"], time.monotonic(), lambda *a: None)
    vehicles = []
    for i in range(2):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", cfg["link"]["vehicle_base_port"] + i))
        vehicles.append((s, mavlink2.MAVLink(None, srcSystem=i + 1, srcComponent=1)))
    out, ms = [], 0
    try:
        for stall in stalls_s:
            n = int(stall * per_s)
            times, lost = [], 0
            for _ in range(repeats):
                for i, (s, mav) in enumerate(vehicles):
                    to = ("127.0.0.1", cfg["link"]["client_base_port"] + i)
                    for k in range(n):
                        ms += 3
                        kind = k % 6
                        if kind in (0, 3):
                            m = mav.local_position_ned_encode(ms, 1.0, 2.0, -2.0, 0.1, 0.0, 0.0)
                        elif kind in (1, 4):
                            m = mav.attitude_encode(ms, 0.01, 0.02, 0.0, 0.0, 0.0, 0.0)
                        elif kind == 2:
                            m = mav.attitude_quaternion_encode(ms, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
                        else:
                            m = mav.heartbeat_encode(2, 12, 1 | 128, 6 << 16, 4)
                        s.sendto(pack_next(m, mav), to)
                before = [socket_drops(x) or 0 for x in links.socks]
                t0 = time.perf_counter()
                links.drain()
                times.append(time.perf_counter() - t0)
                links.take()
                lost += sum((socket_drops(x) or 0) - b for x, b in zip(links.socks, before))
            dt = statistics.median(times)
            out.append({"stall_s": stall, "datagrams": 2 * n, "drain_ms": dt * 1e3, "us_per_datagram": dt * 1e6 / (2 * n),
                        "lost": lost, "receive_buffer_bytes": links.receive_buffer_bytes})
    finally:
        for s, _ in vehicles:
            s.close()
        links.close()
    return out
