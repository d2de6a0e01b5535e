"""Frames the socket queued before the controller's loop ran (ExcavatorCanHardware.discard_backlog).

A start-up that outlasts the socket's buffer (seconds in the emulated guest) leaves a queue with a
hole in it: the kernel drops the newest arrivals while the buffer is full.  A clean CI run on the
guest once saw exactly that: 7 counter jumps, one per sensor id, all in the first cycle's backlog.
Here the simulator fills the queue, a block in its middle is taken out as the kernel would, and
the controller starts on it, once with the backlog discarded and once without."""
import pytest

from drivers.can.bus import MemoryBus, RawFrame
from drivers.can.codec import Codec
from drivers.can.records import SENSOR_MESSAGES
from firmware_py.hardware.excavator_can import STALE_AT_START, ExcavatorCanHardware
from rig.cells import DBC
from sim_hil.excavator_sim import ExcavatorSim

SENSORS = SENSOR_MESSAGES["classic"]


def _start(base_cfg, compiled):
    codec = Codec(DBC)
    clock = {"t_ns": 0}
    sim_end, ctrl_end = MemoryBus.pair(lambda: clock["t_ns"])
    sim = ExcavatorSim(base_cfg, sim_end, codec)
    boom = codec.frame_id("ANG_BOOM")

    def tick_until(n_boom):        # until n_boom more ANG_BOOM frames are queued
        target = sum(f.frame_id == boom for f in ctrl_end.inbox) + n_boom
        while sum(f.frame_id == boom for f in ctrl_end.inbox) < target:
            sim.tick()
            clock["t_ns"] = sim.t_ns

    tick_until(6)
    kept = len(ctrl_end.inbox)
    tick_until(7)                  # these arrive while the buffer is full: lost
    del ctrl_end.inbox[kept:]
    tick_until(3)                  # room again: queued behind the hole
    queued = len(ctrl_end.inbox)
    hw = ExcavatorCanHardware(ctrl_end, codec, compiled=compiled)
    return hw, queued, tick_until


@pytest.mark.parametrize("compiled", [False, True], ids=["reference", "compiled"])
def test_the_backlog_is_logged_not_fed_and_the_first_cycles_reject_nothing(base_cfg, compiled):
    hw, queued, tick_until = _start(base_cfg, compiled)
    assert hw.discard_backlog(10**9) == queued and hw.discarded_at_start == queued
    tick_until(1)
    inp, frames = hw.read()
    stale = [f for f in frames if f[3] == STALE_AT_START]
    assert len(stale) == queued and frames[:queued] == stale          # logged first, in arrival order
    assert hw.rx.rejected == 0 and hw.rx.accepted == len(frames) - queued > 0
    assert all(inp.sample_index[n] == 0 for n in SENSORS)              # the first fresh frame seeds each
    for _ in range(5):
        tick_until(1)
        inp, frames = hw.read()
        assert all(f[3] == "ok" for f in frames), frames
    assert hw.rx.rejected == 0 and all(inp.sample_index[n] == 5 for n in SENSORS)


@pytest.mark.parametrize("compiled", [False, True], ids=["reference", "compiled"])
def test_without_the_discard_the_hole_is_a_counter_jump_per_sensor(base_cfg, compiled):
    hw, queued, tick_until = _start(base_cfg, compiled)
    inp, frames = hw.read()
    assert len(frames) == queued
    assert hw.rx.rejects["counter_jump"] == len(SENSORS), hw.rx.rejects


def test_the_discard_stops_at_its_budget():
    """A bus that never runs dry (a flood) cannot hold the loop's start back past the budget."""
    class Flood(MemoryBus):
        def recv(self):
            return RawFrame(0x123, b"\0" * 8, 0)
    hw = ExcavatorCanHardware(Flood(lambda: 0), Codec(DBC))
    n = hw.discard_backlog(2_000_000)
    assert n > 0 and hw.discarded_at_start == n == len(hw.pending_log)
