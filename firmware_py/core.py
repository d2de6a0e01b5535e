"""One controller cycle, transport-agnostic: read -> step -> write.

Used by the real-time service (which adds the timer, logging and signals) and by the
lockstep harness, so both run exactly the same code between the bus and the law.
"""
from __future__ import annotations

from time import monotonic_ns

from drivers.can.codec import Codec
from drivers.can.records import message_set
from firmware_py.excavator import DONE, FAULT, RUN, ExcavatorController
from firmware_py.hardware.excavator_can import ExcavatorCanHardware


def payload_tracker(cfg: dict, groups0: dict | None = None):
    """The online payload tracker (identification.recursive.online), starting from groups0 or
    the controller's identified groups (controller.load_ff.gravity_groups / groups_file)."""
    from drivers.errors import ConfigError
    from firmware_py.ident.payload import PayloadTracker
    groups = groups0 or cfg["controller"]["load_ff"]["gravity_groups"]
    if not groups:
        raise ConfigError("identification.recursive.online", True, "false, or the empty machine's identified groups "
                          "in controller.load_ff.gravity_groups or groups_file (firmware-py identify writes them)")
    idc = cfg["identification"]
    return PayloadTracker(cfg["machine"], groups, cfg["controller"]["period_s"], idc["recursive"],
                          idc["pressure_full_scale_pa"])


class ControllerCore:
    def __init__(self, cfg: dict, bus, codec: Codec, exit_states=(DONE,), reference=None, tracker=None):
        """tracker: a payload tracker fed each RUN cycle's readings after the command is out
        (default: built when identification.recursive.online is set); its estimate is in
        payload_record every record_every cycles."""
        self.app = ExcavatorController(cfg, reference)
        self.period_s = self.app.period_s
        heartbeat_every = max(1, round(0.1 / self.period_s))       # CTRL_HB every 100 ms at any rate
        self.hw = ExcavatorCanHardware(bus, codec, heartbeat_every, kind=message_set(cfg["bus"]),
                                       compiled=cfg["controller"]["compiled_step"])
        self.exit_states = exit_states
        self.last = None
        self.read_done_ns = self.step_done_ns = 0
        self.tracker = tracker if tracker is not None else (
            payload_tracker(cfg) if cfg["identification"]["recursive"]["online"] else None)
        self.record_every = max(1, round(0.1 / self.period_s))
        self.payload_record = None
        self._track_sample = None
        self._track_clock = self.hw.required[0]     # the resolver's frame (ANG_BOOM; SENSORS_FD on FD)

    @property
    def finished(self) -> bool:
        return self.app.state in self.exit_states

    @property
    def faulted(self) -> bool:
        return self.app.state == FAULT

    def rehearse(self) -> None:
        """Shortly before a cycle: its compiled paths on scratch data, so the cycle itself finds
        them in cache (realtime.prewarm_us; drivers/timing.CycleWaiter)."""
        self.hw.rehearse()
        self.app.rehearse()

    def cycle(self, overrun: bool = False):
        inp, rx_frames = self.hw.read(overrun)
        self.read_done_ns = monotonic_ns()        # the parts of the compute time (service summary)
        k_run = self.app.k_run if self.app.state == RUN else None
        out = self.app.step(inp)
        self.step_done_ns = monotonic_ns()
        tx_frames = self.hw.write(out)
        self.last = (inp, out, rx_frames, tx_frames)
        self.payload_record = None
        if self.tracker is not None and k_run is not None:
            self._track(k_run, inp)
        return self.last

    def _track(self, k_run: int, inp) -> None:
        """After the command is on the bus: the tracker's 0.2-0.3 ms does not delay it."""
        tr = self.tracker
        # the tracker steps on the sensors' samples: the resolver's count since the last cycle
        # tracked (0 or 2 as the loop's phase drifts, more after a stall; 1 in lockstep)
        now = (inp.sample_index or {}).get(self._track_clock)
        samples = 1 if now is None or self._track_sample is None else now - self._track_sample
        self._track_sample = now
        tr.update(tuple(inp.angle_rad[:3]), tuple(inp.rate_rad_s[:3]), tuple(inp.pressure_pa[:6]), samples)
        if k_run % self.record_every == 0:
            pl = tr.payload()
            self.payload_record = {"cycle": self.app.k, "t_run_s": k_run * self.period_s, "mass_kg": pl["mass_kg"],
                                   "moment_kg_m": pl["moment_kg_m"], "groups": tr.groups(), "used": tr.used,
                                   "rejected": tr.rejected, "resets": tr.resets, "filled": tr.filled,
                                   "friction": tr.friction()}
