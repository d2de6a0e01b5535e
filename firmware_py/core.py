"""One controller cycle, transport-agnostic: read -> step -> write.

Used by the real-time service (which adds the timer, logging and signals) and by the
lockstep harness, so both run exactly the same code between the bus and the law.
"""
from __future__ import annotations

from time import monotonic_ns

from drivers.can.codec import Codec
from drivers.can.records import message_set
from firmware_py.excavator import DONE, FAULT, ExcavatorController
from firmware_py.hardware.excavator_can import ExcavatorCanHardware


class ControllerCore:
    def __init__(self, cfg: dict, bus, codec: Codec, exit_states=(DONE,), reference=None):
        self.app = ExcavatorController(cfg, reference)
        self.period_s = self.app.period_s
        heartbeat_every = max(1, round(0.1 / self.period_s))       # CTRL_HB every 100 ms at any rate
        self.hw = ExcavatorCanHardware(bus, codec, heartbeat_every, kind=message_set(cfg["bus"]),
                                       compiled=cfg["controller"]["compiled_step"])
        self.exit_states = exit_states
        self.last = None
        self.read_done_ns = self.step_done_ns = 0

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
        out = self.app.step(inp)
        self.step_done_ns = monotonic_ns()
        tx_frames = self.hw.write(out)
        self.last = (inp, out, rx_frames, tx_frames)
        return self.last
