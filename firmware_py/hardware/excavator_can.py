"""Hardware interface: excavator CAN bus <-> typed controller inputs/outputs.

read() drains the bus without blocking, runs every frame through the receiver (DLC, id
whitelist, masquerade, CRC, range, alive counter), and builds the Inputs the control law
consumes; write() encodes the valve commands and the heartbeat.  Both return what they did
as log records, so the caller logs exactly what the controller saw and sent.
"""
from __future__ import annotations

import math
import time

import numpy as np

from drivers.can import codec as cc
from drivers.can.e2e import COUNTER_MODULO, next_counter
from drivers.can.fast_encoder import FastEncoder
from drivers.can.fast_receiver import ST_LAST, ST_SEQ, FastReceiver
from drivers.can.receiver import Receiver
from drivers.can.records import (COMMAND_MESSAGES, ENABLE_ENERGISE, SENSOR_MESSAGES, CtrlHeartbeat, ValveCmd1,
                                 ValveCmd2, ValveCmdFd, message_set)
from firmware_py.excavator import STOPPING, Inputs, Outputs

# the /can/rx result of a frame queued before the loop's first cycle (discard_backlog): logged, not
# a rejection, never fed to the receiver
STALE_AT_START = "stale_at_start"
RX_SLOW = ("VALVE_FB_1", "VALVE_FB_2", "SIM_HB")
# the valve driver's status, one frame per coil group, and the bits of Inputs.valve_fb it becomes
VALVE_FB = ("VALVE_FB_1", "VALVE_FB_2")
VALVE_FB_BITS = (("cmd_timeout", 1), ("not_armed", 2), ("e2e_error", 4))
RX = SENSOR_MESSAGES["classic"] + RX_SLOW          # the classic set (the default)
TX = COMMAND_MESSAGES["classic"] + ("CTRL_HB",)
_ANG = ("ANG_BOOM", "ANG_ARM", "ANG_BUCKET", "ANG_SWING")
_JOINTS = ("boom", "arm", "bucket", "swing")
_FD_ANGLES = tuple(f"{j}_angle_rad" for j in _JOINTS)    # SensorsFd fields, looked up every cycle
_FD_RATES = tuple(f"{j}_rate_rad_s" for j in _JOINTS)
_PRESSURES = ("boom_head_pa", "boom_rod_pa", "arm_head_pa", "arm_rod_pa", "bucket_head_pa", "bucket_rod_pa",
              "pump1_pa", "pump2_pa", "pilot_pa")


_CMD_LAYOUT = ("boom_up_ma", "boom_down_ma", "arm_in_ma", "arm_out_ma", "bucket_curl_ma", "bucket_dump_ma", "enable")


def names(kind: str) -> tuple[tuple, tuple]:
    """(received, sent) messages of the controller for a message set."""
    return SENSOR_MESSAGES[kind] + RX_SLOW, COMMAND_MESSAGES[kind] + ("CTRL_HB",)


def bus_names(cfg: dict) -> tuple:
    """Every message the controller receives or sends (its kernel filter on socketcan)."""
    rx, tx = names(message_set(cfg["bus"]))
    return rx + tx


def _input_slots(kind: str) -> tuple:
    """'MESSAGE.field' of each input value, in Inputs order: 4 angles, 4 rates, 9 pressures."""
    if kind == "fd":
        return tuple(f"SENSORS_FD.{f}" for f in _FD_ANGLES + _FD_RATES + _PRESSURES)
    press = ("PRESS_1",) * 3 + ("PRESS_2",) * 3 + ("PRESS_3",) * 3
    return (tuple(f"{n}.angle_rad" for n in _ANG) + tuple(f"{n}.rate_rad_s" for n in _ANG)
            + tuple(f"{m}.{f}" for m, f in zip(press, _PRESSURES)))


class ExcavatorCanHardware:
    def __init__(self, bus, codec: cc.Codec, heartbeat_every: int = 10, kind: str = "classic",
                 compiled: bool = False):
        """compiled: receive through the compiled receiver (drivers/can/fast_receiver.py) and encode
        the valve commands with the compiled encoder (fast_encoder.py), whose outcomes, counts,
        values and bytes are the reference receiver's and codec's to the bit."""
        self.bus = bus
        self.codec = codec
        self.fd = kind == "fd"
        rx, tx = names(kind)
        self.required = SENSOR_MESSAGES[kind]
        self.compiled = compiled
        if compiled:
            self.rx = FastReceiver(codec, rx, tx)
            self._in_idx = np.array([self.rx.slot[s] for s in _input_slots(kind)], dtype=np.intp)
            self._req_idx = tuple((n, self.rx.names.index(n)) for n in self.required)
            self._seq_view = self.rx.state[:, ST_SEQ]
            self._cnt_view = self.rx.state[:, ST_LAST]
            self._fb_idx = tuple((self.rx.names.index(n),
                                  tuple((self.rx.slot[f"{n}.{f}"], b) for f, b in VALVE_FB_BITS)) for n in VALVE_FB)
            self._enc = FastEncoder(codec, {n: _CMD_LAYOUT for n in COMMAND_MESSAGES[kind]})
            self._cmd = np.zeros(len(_CMD_LAYOUT))      # six coil currents (mA), the enable nibble
        else:
            self.rx = Receiver(codec, rx, tx)
        self.counters = {n: 0 for n in tx}
        self.heartbeat_every = heartbeat_every
        self.last_seq = {n: 0 for n in self.required}
        self.missed: dict = {n: None for n in self.required}
        self.sample_index: dict = {n: None for n in self.required}
        self._last_counter: dict = {n: None for n in self.required}
        self._fids = {n: codec.frame_id(n) for n in self.required}
        self._fb_seq = [0, 0]                 # accepted VALVE_FB frames per group at the last read
        self._fb_age = [None, None]           # cycles run since each group's last one (None: never)
        self._fb_bits = [0, 0]
        self.pending_log: list = []    # raw frames received since the last read()
        self.masquerade_seen = 0
        self.discarded_at_start = 0
        self.clamped = 0
        self.cycle = 0
        self.max_period_us = 0
        self.overruns = 0

    def poll(self) -> None:
        """Drain the bus into the receiver (called whenever the bus fd is readable).  Each frame
        is kept for the log as (id, data, rx_ns, result); rx_record() makes the log record later,
        outside the cycle's deadline."""
        bus, feed, log = self.bus, self.rx.feed_kind, self.pending_log
        while True:
            f = bus.recv()
            if f is None:
                return
            kind = feed(f.frame_id, f.data, f.rx_ns, f.is_extended, f.is_error, f.is_remote)
            if kind == cc.MASQUERADE:
                self.masquerade_seen += 1
            log.append((f.frame_id, f.data, f.rx_ns, kind))

    def discard_backlog(self, budget_ns: int) -> int:
        """Once, just before the loop's first cycle: the frames the socket queued while the process
        was still starting.  They describe the plant as it was then, and where start-up outlasted
        the socket's buffer (seconds under emulation: a few hundred frames) the kernel dropped the
        newest arrivals, so the queue has a hole in every sensor's alive counter.  Fed to the
        receiver they would be used as current and rejected as counter jumps in a clean start; as
        a CAN driver resets its receive FIFO at init, they are read and logged (result
        stale_at_start) but never fed, so the first frame after them seeds each counter.  Reads
        for at most budget_ns, so a flooded bus cannot hold the loop back.  Returns the count."""
        bus, log = self.bus, self.pending_log
        deadline = time.monotonic_ns() + budget_ns
        n = 0
        while time.monotonic_ns() < deadline:
            f = bus.recv()
            if f is None:
                break
            log.append((f.frame_id, f.data, f.rx_ns, STALE_AT_START))
            n += 1
        self.discarded_at_start += n
        return n

    def read(self, overrun: bool = False) -> tuple[Inputs, list]:
        """Drain the bus and build this cycle's inputs; returns them with [(id, data, rx_ns, result)]
        of the frames received since the last read.  Freshness counts control cycles the loop
        actually ran without a new frame: a stall of the controller itself (timer expirations it
        slept through) is not evidence of a lost sensor — the overrun detector deals with it."""
        self.poll()
        if self.compiled:
            seqs, cnts = self._seq_view.tolist(), self._cnt_view.tolist()
            for n, m in self._req_idx:
                self._freshness(n, seqs[m], cnts[m])
            v = self.rx.values.take(self._in_idx).tolist()     # NaN where a message never arrived
            angles, rates, pressures = v[0:4], v[4:8], v[8:17]
        else:
            last = self.rx.last_counter
            for n in self.required:
                self._freshness(n, self.rx.seq(n), last.get(self._fids[n], -1))
            angles, rates, pressures = self._values(self.rx.cache)
        inp = Inputs(angles, rates, pressures, dict(self.missed), self.masquerade_seen, overrun,
                     dict(self.sample_index), self._valve_fb())
        self.masquerade_seen = 0
        frames, self.pending_log = self.pending_log, []
        return inp, frames

    def _valve_fb(self) -> list:
        """[[cycles since the group's last VALVE_FB frame (0: one came this cycle; None: never),
        its status bits]] per coil group, for Inputs.valve_fb.  Like the sensors' freshness, the
        age counts cycles the loop ran, so a stall of the loop itself does not age it."""
        for g in (0, 1):
            seq = int(self._seq_view[self._fb_idx[g][0]]) if self.compiled else self.rx.seq(VALVE_FB[g])
            if seq == self._fb_seq[g]:
                if self._fb_age[g] is not None:
                    self._fb_age[g] += 1
                continue
            if self.compiled:
                vals = self.rx.values
                self._fb_bits[g] = sum(b for i, b in self._fb_idx[g][1] if vals[i] != 0.0)
            else:
                r = self.rx.cache[VALVE_FB[g]].record
                self._fb_bits[g] = sum(b for f, b in VALVE_FB_BITS if getattr(r, f))
            self._fb_seq[g] = seq
            self._fb_age[g] = 0
        return [[self._fb_age[0], self._fb_bits[0]], [self._fb_age[1], self._fb_bits[1]]]

    def rehearse(self) -> None:
        """The cycle's receive, encode and packing paths on scratch data: no frame sent, no state
        or count changed (CycleWaiter prewarm)."""
        if self.compiled:
            self.rx.rehearse()
            for m in range(len(self._enc.names)):
                self._enc.encode(m, self._cmd, 0)
        warm = getattr(self.bus, "rehearse", None)
        if warm is not None:
            warm()

    def _freshness(self, n: str, seq: int, counter: int) -> None:
        """counter: the alive counter of the message's last frame.  Besides the cycles without a
        frame (missed), it keeps the sensor's own sample number of the frame in use (sample_index):
        over the bus the loop's phase against the sensors drifts, so a cycle can find no new frame
        and the next one two (the cache keeps the newer), and only the counters say how much plant
        time lies between two readings.  The counter gives the count modulo 15, the accepted
        frames (seq) a lower bound: the smallest count that fits both."""
        if seq != self.last_seq[n]:
            new_frames = seq - self.last_seq[n]
            self.last_seq[n] = seq
            self.missed[n] = 0
            last = self._last_counter[n]
            self._last_counter[n] = counter
            if last is None:
                self.sample_index[n] = 0
            else:
                d = (counter - last) % COUNTER_MODULO
                if d < new_frames:
                    d += COUNTER_MODULO * -(-(new_frames - d) // COUNTER_MODULO)
                self.sample_index[n] += d
        elif self.missed[n] is not None:
            self.missed[n] += 1

    def _values(self, cache) -> tuple:
        if self.fd:
            return self._fd_values(cache.get("SENSORS_FD"))
        return self._classic_values(cache)

    @staticmethod
    def _classic_values(cache) -> tuple:
        angles, rates = [], []
        for n in _ANG:
            e = cache.get(n)
            angles.append(e.record.angle_rad if e else math.nan)
            rates.append(e.record.rate_rad_s if e else math.nan)
        p1, p2, p3 = cache.get("PRESS_1"), cache.get("PRESS_2"), cache.get("PRESS_3")
        nan3 = (math.nan,) * 3
        pressures = list((p1.record.boom_head_pa, p1.record.boom_rod_pa, p1.record.arm_head_pa) if p1 else nan3) + \
            list((p2.record.arm_rod_pa, p2.record.bucket_head_pa, p2.record.bucket_rod_pa) if p2 else nan3) + \
            list((p3.record.pump1_pa, p3.record.pump2_pa, p3.record.pilot_pa) if p3 else nan3)
        return angles, rates, pressures

    @staticmethod
    def _fd_values(entry) -> tuple:
        if entry is None:
            return [math.nan] * 4, [math.nan] * 4, [math.nan] * 9
        r = entry.record
        return [getattr(r, n) for n in _FD_ANGLES], [getattr(r, n) for n in _FD_RATES], [getattr(r, n) for n in _PRESSURES]

    def write(self, out: Outputs) -> list:
        """Encode and send the cycle's commands; returns (id, data, ok, tx_ns) per frame sent."""
        self.cycle += 1
        c = out.currents_ma
        en = ENABLE_ENERGISE if out.energise else 0
        sent = []
        if self.compiled:                  # both command frames straight from one array
            cmd = self._cmd
            cmd[:6] = c
            cmd[6] = en
            for m, name in enumerate(self._enc.names):
                fid, data, clamped = self._enc.encode(m, cmd, self.counters[name])
                sent.append(self._sent(name, fid, data, clamped))
        elif self.fd:
            sent.append(self._send("VALVE_CMD_FD", ValveCmdFd(*c, en)))
        else:
            for name, rec in (("VALVE_CMD_1", ValveCmd1(c[0], c[1], c[2], en)),
                              ("VALVE_CMD_2", ValveCmd2(c[3], c[4], c[5], en))):
                sent.append(self._send(name, rec))
        if self.cycle % self.heartbeat_every == 0:
            hb = CtrlHeartbeat(out.state, out.fault_bits & 0xFFF, min(self.max_period_us, 65535),
                               min(self.overruns, 65535))
            sent.append(self._send("CTRL_HB", hb))
        return sent

    def _send(self, name: str, rec) -> tuple:
        return self._sent(name, *self.codec.encode(name, rec, self.counters[name]))

    def _sent(self, name: str, fid: int, data: bytes, clamped: int) -> tuple:
        self.counters[name] = next_counter(self.counters[name])
        self.clamped += clamped
        ok = self.bus.send(fid, data)
        # tx_ns: monotonic time just after the send, for latency figures only (never read back)
        return fid, data, ok, time.monotonic_ns()

    def safe(self, repeats: int = 3) -> list:
        """Every coil to 0 mA, driver disabled; sent a few times so one lost frame can't matter.
        Returns what write() returns for each frame, for the log."""
        sent = []
        for _ in range(repeats):
            sent += self.write(Outputs([0.0] * 6, False, STOPPING, 0))
        return sent


def rx_record(frame: tuple) -> dict:
    """The /can/rx log record of a frame poll() kept."""
    fid, data, rx_ns, result = frame
    return {"id": fid, "data": data.hex(), "rx_ns": rx_ns, "result": result}


def tx_record(frame: tuple) -> dict:
    """The /can/tx log record of a frame write() sent."""
    fid, data, ok, tx_ns = frame
    return {"id": fid, "data": data.hex(), "ok": ok, "tx_ns": tx_ns}
