"""The hardware layer's sample numbers (Inputs.sample_index): how many sensor samples lie between
two readings, from the frames' alive counters.  The simulator sends the frames; the test counts
what it sent (its own count, not the controller's) and drops or bunches frames between reads as
a loaded host or a lossy link would."""
import pytest

from drivers.can.bus import MemoryBus
from drivers.can.codec import Codec
from drivers.can.records import SENSOR_MESSAGES
from firmware_py.hardware.excavator_can import ExcavatorCanHardware
from rig.cells import DBC
from sim_hil.excavator_sim import ExcavatorSim

SENSORS = SENSOR_MESSAGES["classic"]


def _pending(bus, codec, name):
    fid = codec.frame_id(name)
    return [f for f in bus.inbox if f.frame_id == fid]


@pytest.mark.parametrize("compiled", [False, True], ids=["reference", "compiled"])
def test_sample_numbers_count_what_was_sent(base_cfg, compiled):
    codec = Codec(DBC)
    clock = {"t_ns": 0}
    sim_end, ctrl_end = MemoryBus.pair(lambda: clock["t_ns"])
    sim = ExcavatorSim(base_cfg, sim_end, codec)
    hw = ExcavatorCanHardware(ctrl_end, codec, compiled=compiled)
    sent = {n: 0 for n in SENSORS}
    first = {}
    # per read: how many samples the sensors send before it, and which of them are lost on the way
    plan = [(1, ()), (1, ()), (0, ()), (2, ()), (1, ()), (3, (1,)), (0, ()), (20, ()), (1, ()), (17, (4,)), (1, ())]
    for samples, lost in plan:
        target = len(_pending(ctrl_end, codec, "ANG_BOOM")) + samples
        while len(_pending(ctrl_end, codec, "ANG_BOOM")) < target:
            sim.tick()
            clock["t_ns"] = sim.t_ns
        for n in SENSORS:
            frames = _pending(ctrl_end, codec, n)
            sent[n] += len(frames)
            for i in lost:                  # lost on the link: never reaches the controller
                ctrl_end.inbox.remove(frames[i])
        inp, _ = hw.read()
        for n in SENSORS:
            first.setdefault(n, sent[n])
            assert inp.sample_index[n] == sent[n] - first[n], (n, samples, lost)
    assert all(hw.missed[n] == 0 for n in SENSORS)
    assert sum(n for n, _ in plan) == sent["ANG_BOOM"]


def test_no_frame_yet_has_no_sample_number(base_cfg):
    codec = Codec(DBC)
    _, ctrl_end = MemoryBus.pair(lambda: 0)
    inp, _ = ExcavatorCanHardware(ctrl_end, codec).read()
    assert inp.sample_index == {n: None for n in SENSORS}


def test_delivery_summary_counts_the_cycles_by_new_samples():
    from firmware_py.analysis import sample_delivery
    seq = [0, 1, 2, 2, 4, 5, 6, 6, 6, 9, 10]           # steps 1 1 0 2 1 1 0 0 3 1
    recs = [{"sample_index": {"ANG_BOOM": i, "PRESS_1": i}} for i in seq]
    sd = sample_delivery([{"sample_index": None}] + recs)   # a cycle before any frame: skipped
    assert sd["cycles"] == 10 and sd["samples"] == 10 and sd["max"] == 3
    assert (sd["one"], sd["none"], sd["more"]) == pytest.approx((0.5, 0.3, 0.2))
    assert sample_delivery([{"cycle": 1}, {"cycle": 2}]) is None     # a log from before sample numbers
