"""Closed loop in one process (lockstep, no wall clock): faults on the bus side."""


from drivers.can import codec as cc
from drivers.can.bus import RawFrame
from drivers.can.e2e import frame_crc
from drivers.can.records import ValveCmd1
from firmware_py.core import ControllerCore
from firmware_py.excavator import F_MASQUERADE, F_SENSOR_TIMEOUT, FAULT, RUN
from sim_hil.lockstep import run_lockstep
from tests.conftest import DBC


class DroppingNode(ControllerCore):
    """Controller whose bus loses every ANG_BOOM frame after `drop_after` cycles in RUN."""

    def __init__(self, cfg, bus, codec, drop_after=20):
        super().__init__(cfg, bus, codec)
        self.drop_after = drop_after
        self.run_cycles = 0
        self.fault_cycle = None
        self.first_drop_cycle = None
        self.currents_after_fault = []
        boom = codec.frame_id("ANG_BOOM")
        original = bus.recv

        def recv():
            while True:
                f = original()
                if f is None or f.frame_id != boom or self.run_cycles < self.drop_after:
                    return f
                if self.first_drop_cycle is None:
                    self.first_drop_cycle = self.app.k

        bus.recv = recv

    def cycle(self, *a):
        out = super().cycle(*a)
        if self.app.state == RUN:
            self.run_cycles += 1
        if self.app.state == FAULT:
            if self.fault_cycle is None:
                self.fault_cycle = self.app.k
            self.currents_after_fault.append(out[1].currents_ma)
        return out

    @property
    def finished(self):
        return self.fault_cycle is not None and len(self.currents_after_fault) > 20


def test_missing_resolver_frame_faults_after_three_periods(cfg):
    res = run_lockstep(cfg, DBC, lambda bus, codec: DroppingNode(cfg, bus, codec), max_s=8.0)
    node, sim = res["node"], res["sim"]
    assert node.fault_cycle is not None, "controller never faulted"
    assert node.app.fault_bits & F_SENSOR_TIMEOUT
    # the frame stops arriving at first_drop_cycle; more than 3 missed periods -> FAULT on the 4th
    assert node.fault_cycle - node.first_drop_cycle == 4
    assert all(c == [0.0] * 6 for c in node.currents_after_fault)
    # and the valve driver on the other side really drives 0 mA
    assert sim.u == [0.0] * 6
    assert "ANG_BOOM missing for 4 cycles" in node.app.reason


class InjectingNode(ControllerCore):
    """Controller whose inbox gets crafted frames during RUN (as if another node sent them)."""

    def __init__(self, cfg, bus, codec, frames):
        super().__init__(cfg, bus, codec)
        self.frames = list(frames)
        self.bus_end = bus
        self.run_cycles = 0

    def cycle(self, *a):
        if self.app.state == RUN:
            self.run_cycles += 1
            if self.run_cycles == 10:
                now = self.bus_end.inbox[0].rx_ns if self.bus_end.inbox else 0
                for fid, data, kw in self.frames:
                    self.bus_end.inbox.append(RawFrame(fid, data, now, **kw))
        return super().cycle(*a)

    @property
    def finished(self):
        return self.run_cycles > 40 or self.app.state == FAULT


def _bad_frames(codec):
    boom = codec.frame_id("ANG_BOOM")
    good = codec.encode("PRESS_1", __import__("drivers.can.records", fromlist=["Pressures1"]).Pressures1(1e6, 1e6, 1e6), 3)[1]
    bad_crc = bytearray(good)
    bad_crc[1] ^= 0x01
    out_of_range = bytearray(8)
    out_of_range[0:3] = b"\xff\xff\xff"
    out_of_range[7] = frame_crc(boom, bytes(out_of_range[:7]))
    return [
        (codec.frame_id("PRESS_1"), bytes(bad_crc), {}),                  # bad CRC
        (boom, b"\x00" * 4, {}),                                           # wrong length (4)
        (boom, b"\x00" * 12, {}),                                          # wrong length (12)
        (0x0CFF9999, b"\x00" * 8, {}),                                     # unknown id
        (boom, bytes(out_of_range), {}),                                   # implausible: +262 deg
        (0x123, b"\x00" * 8, {"is_extended": False}),                     # 11-bit id
    ]


def test_bad_frames_are_rejected_by_kind_and_the_run_goes_on(cfg):
    codec = cc.Codec(DBC)
    res = run_lockstep(cfg, DBC, lambda bus, c: InjectingNode(cfg, bus, c, _bad_frames(codec)), max_s=8.0)
    node = res["node"]
    rej = node.hw.rx.rejects
    assert rej[cc.CRC] == 1 and rej[cc.DLC] == 2 and rej[cc.UNKNOWN_ID] == 1
    assert rej[cc.RANGE] == 1 and rej[cc.STANDARD_ID] == 1
    assert node.app.state == RUN and node.app.fault_bits == 0


def test_our_own_command_id_from_another_sender_faults_immediately(cfg):
    codec = cc.Codec(DBC)
    fid, data, _ = codec.encode("VALVE_CMD_1", ValveCmd1(500.0, 0.0, 0.0, 0xA), 0)
    res = run_lockstep(cfg, DBC, lambda bus, c: InjectingNode(cfg, bus, c, [(fid, data, {})]), max_s=8.0)
    node = res["node"]
    assert node.app.state == FAULT and node.app.fault_bits & F_MASQUERADE
    assert node.hw.rx.rejects[cc.MASQUERADE] == 1
    assert node.run_cycles == 10   # the cycle that saw it is the one that faulted


def test_k_overruns_in_a_row_latch_fault_but_isolated_ones_do_not(cfg):
    """Row 11: the loop reports an overrun on its own inputs; max_overruns_in_row in a row latch
    FAULT (and the service then stops petting the watchdog: firmware_py/service.py), while
    isolated overruns are tolerated."""
    from firmware_py.excavator import F_OVERRUN
    k_max = cfg["controller"]["max_overruns_in_row"]

    class Overrunning(ControllerCore):
        def cycle(self, overrun=False):
            if self.app.state == RUN and 150 <= self.app.k_run < 150 + 40:
                overrun = self.app.k_run % 2 == 0            # every other cycle: tolerated
            if self.app.state == RUN and self.app.k_run >= 300:
                overrun = True                                # a run of them: FAULT
            return super().cycle(overrun)

    res = run_lockstep(cfg, str(DBC), lambda bus, codec: Overrunning(cfg, bus, codec), max_s=12.0)
    app = res["node"].app
    assert app.state == FAULT and app.fault_bits == F_OVERRUN, (app.state, app.fault_bits, app.reason)
    k_fault = next(k for k, s, _ in app.transitions if s == FAULT)
    k_run = next(k for k, s, _ in app.transitions if s == RUN)
    assert k_fault - k_run == 300 + k_max - 1, (k_fault - k_run, k_max)
    assert f"{k_max} loop overruns in a row" in app.reason
