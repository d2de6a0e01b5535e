"""Lockstep harness: simulator and a controller node in one process, no wall clock.

The controller node is passed in (sim_hil never imports firmware_py): any object with
`period_s`, `finished` and `cycle()` that talks through the MemoryBus end it is given.
Control cycles run at a fixed phase after the sensor frames, like a controller whose
timer is not synchronised with the sensors; commands reach the valve driver at the
simulator's next tick, as they would over a bus.
"""
from __future__ import annotations

import random

from drivers.can.bus import MemoryBus
from drivers.can.codec import Codec
from sim_hil.excavator_sim import ExcavatorSim


def run_lockstep(cfg: dict, dbc_path: str, make_node, max_s: float, phase_s: float = 0.005,
                 stop_after_finished_s: float = 0.0, make_sim=None) -> dict:
    clock = {"t_ns": 0}
    sim_end, ctrl_end = MemoryBus.pair(lambda: clock["t_ns"])
    codec = Codec(dbc_path)
    sim = (make_sim or ExcavatorSim)(cfg, sim_end, codec)
    node = make_node(ctrl_end, codec)
    period_ns = int(round(node.period_s * 1e9))
    next_ctrl = int(round(phase_s * 1e9))
    truth = []
    finished_at = None
    while sim.t_ns < max_s * 1e9:
        _, _, gt = sim.tick()
        clock["t_ns"] = sim.t_ns
        if gt is not None:
            truth.append(gt)
        while next_ctrl <= sim.t_ns:
            clock["t_ns"] = next_ctrl
            node.cycle()
            next_ctrl += period_ns
        clock["t_ns"] = sim.t_ns
        if node.finished and finished_at is None:
            finished_at = sim.t_ns
        if finished_at is not None and sim.t_ns - finished_at >= stop_after_finished_s * 1e9:
            break
    return {"truth": truth, "sim": sim, "node": node}


class LateDelivery:
    """The controller's end of the lockstep link, delivering as a loaded host does over the bus:
    a drain (the controller's reads until the bus is empty) finds nothing with probability
    p_none, so the next one finds two samples and the cache keeps the newer; with p_partial it
    finds only the first frame of the sample (the boom's resolver), the rest coming with the
    next.  Never two short drains in a row (the loop's phase drifts, it does not stop: the
    controller's sensor timeout is not what this exercises).  Seeded: a run is still exact.
    (Over udp_multicast on this VM, one HIL run: 10.6 % of the cycles found no frame, 1.2 % the
    boom's alone; docs/excavator-experiments.md, payload tracking.)"""

    def __init__(self, bus: MemoryBus, seed: int, p_none: float, p_partial: float):
        self.bus = bus
        self.rng = random.Random(seed)
        self.p_none, self.p_partial = p_none, p_partial
        self._left = None          # frames this drain may still deliver (None: between drains)
        self._was_short = False
        self.short_drains = 0      # drains that found nothing or only the first frame

    def recv(self):
        if self._left is None:
            u = self.rng.random()
            short = not self._was_short
            self._left = 0 if short and u < self.p_none else 1 if short and u < self.p_none + self.p_partial else -1
            self._was_short = self._left >= 0
            self.short_drains += self._was_short
        if self._left == 0:
            self._left = None
            return None
        f = self.bus.recv()
        if f is None:
            self._left = None
            return None
        if self._left > 0:
            self._left -= 1
        return f

    def __getattr__(self, name):
        return getattr(self.bus, name)
