"""Lockstep harness: simulator and a controller node in one process, no wall clock.

The controller node is passed in (sim_hil never imports firmware_py): any object with
`period_s`, `finished` and `cycle()` that talks through the MemoryBus end it is given.
Control cycles run at a fixed phase after the sensor frames, like a controller whose
timer is not synchronised with the sensors; commands reach the valve driver at the
simulator's next tick, as they would over a bus.
"""
from __future__ import annotations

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
