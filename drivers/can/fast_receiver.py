"""The receiver's per-frame work compiled: length, CRC, unpack, range, alive counter and the
latest values, for the messages one node receives, in one numba call per frame.

`Receiver` (drivers/can/receiver.py) is the documented, reference form and stays the one the
simulator uses.  `FastReceiver` gives the same answers for every frame: the same outcome, the
same rejection kind and detail text, the same counts, the same cache of latest values; a test
feeds both the same streams, faults and garbage included, and compares everything.  The speed
comes from where the values go: not into a record object per frame but into one float array
(`values`, NaN until a message is first accepted), which the controller reads its inputs from.

Tables are built once from the codec (the DBC): per received message its length, CRC width,
counter position and signal range in `values`; per signal its bit field, scale, offset, SI
factor and raw range.  The arithmetic is the generated Python decoder's, term for term
((v * scale + offset) * si_factor for a physical signal, v for an integer one), so the floats
are bit-identical (no fast-math; generic x86-64 has no fused multiply-add to contract into).
"""
from __future__ import annotations

import numpy as np

from drivers.can import codec as c
from drivers.can.e2e import COUNTER_MODULO, TABLE8, TABLE16, crc8_tail_table
from drivers.can.receiver import CacheEntry, Receiver
from drivers.jit import njit

# kernel result codes
OK, R_DLC, R_CRC, R_RANGE, R_NEVER_SENT, R_REPEATED, R_JUMP = 0, 1, 2, 3, 4, 5, 6
_KIND = {R_DLC: c.DLC, R_CRC: c.CRC, R_RANGE: c.RANGE, R_NEVER_SENT: c.COUNTER_JUMP,
         R_REPEATED: c.COUNTER_REPEATED, R_JUMP: c.COUNTER_JUMP}

# The tables and the state live in two flat arrays, one of int64 (I) and one of float64 (F), so a
# call unboxes two arrays instead of eleven: numba's dispatch costs ~0.1 us per array argument,
# which for a frame is more than the work.  I[0:_H] holds where each block starts.
H_MSG, H_NBITS, H_TAIL8, H_T8, H_T16, H_ST, H_AUX, H_DELTA, H_SIG, H_V, H_TMP = range(11)
_H = 11
# message block columns
M_LEN, M_CRCB, M_CSTART, M_SLO, M_SHI, M_FID = range(6)
_NM = 6
# signal block columns (float; the integer fields are exact in a double)
G_START, G_MASK, G_SIGNED, G_SCALE, G_OFFSET, G_RMIN, G_RMAX, G_SI, G_INT = range(9)
_NG = 9
# per-message state columns
ST_LAST, ST_SEQ, ST_RXNS = range(3)
_NST = 3
# detail of the last rejection: signal index, raw value, last counter, counter
A_SIG, A_RAW, A_LAST, A_CNT = range(4)


@njit(cache=True)
def _field(data, start, nbits):
    """Bits start..start+nbits-1 of little-endian `data` (the table build keeps them in 64 bits)."""
    first = start >> 3
    shift = start & 7
    nbytes = (shift + nbits + 7) >> 3
    acc = np.uint64(0)
    for i in range(nbytes):
        acc |= np.uint64(data[first + i]) << np.uint64(8 * i)
    return np.int64((acc >> np.uint64(shift)) & np.uint64((1 << nbits) - 1))


@njit(cache=True)
def crc8_register(data, body, I, t8):
    """CRC-8 register after bytes 0..body-1 (table at I[t8:]); the per-id tail table finishes it."""
    reg = 0xFF
    for i in range(body):
        reg = I[t8 + (reg ^ data[i])]
    return reg


@njit(cache=True)
def crc16_frame(data, body, fid, I, t16):
    """CRC-16/CCITT-FALSE of bytes 0..body-1 then the id's four bytes (table at I[t16:])."""
    crc = 0xFFFF
    for i in range(body):
        crc = ((crc << 8) & 0xFFFF) ^ I[t16 + ((crc >> 8) ^ data[i])]
    for i in range(4):
        crc = ((crc << 8) & 0xFFFF) ^ I[t16 + ((crc >> 8) ^ ((fid >> (8 * i)) & 0xFF))]
    return crc


@njit(cache=True)
def feed_kernel(m, data, rx_ns, I, F):
    """One frame of received message m: OK (values and state updated) or a rejection code."""
    mo = I[H_MSG] + _NM * m
    n = I[mo + M_LEN]
    if len(data) != n:
        return R_DLC
    nb = I[mo + M_CRCB]
    body = n - nb
    if nb == 1:
        if I[I[H_TAIL8] + 256 * m + crc8_register(data, body, I, I[H_T8])] != data[body]:
            return R_CRC
    elif crc16_frame(data, body, I[mo + M_FID], I, I[H_T16]) != np.int64(data[body]) | (np.int64(data[body + 1]) << 8):
        return R_CRC
    lo, hi = I[mo + M_SLO], I[mo + M_SHI]
    sig, tmp, nbits, aux = I[H_SIG], I[H_TMP], I[H_NBITS], I[H_AUX]
    for s in range(lo, hi):
        g = sig + _NG * s
        v = _field(data, np.int64(F[g + G_START]), I[nbits + s])
        if F[g + G_SIGNED] != 0.0:
            mask = np.int64(F[g + G_MASK])
            if v > (mask >> 1):
                v -= mask + 1
        if not (F[g + G_RMIN] <= v <= F[g + G_RMAX]):
            I[aux + A_SIG], I[aux + A_RAW] = s, v
            return R_RANGE
        if F[g + G_INT] != 0.0:
            F[tmp + s] = v
        else:
            F[tmp + s] = (v * F[g + G_SCALE] + F[g + G_OFFSET]) * F[g + G_SI]
    counter = _field(data, I[mo + M_CSTART], 4)
    st = I[H_ST] + _NST * m
    last = I[st + ST_LAST]
    I[st + ST_LAST] = counter
    I[aux + A_LAST], I[aux + A_CNT] = last, counter
    if counter >= COUNTER_MODULO:
        return R_NEVER_SENT
    if last >= 0:
        delta = (counter - last) % COUNTER_MODULO
        if delta == 0:
            return R_REPEATED
        if delta > I[H_DELTA]:
            return R_JUMP
    v0 = I[H_V]
    for s in range(lo, hi):
        F[v0 + s] = F[tmp + s]
    I[st + ST_SEQ] += 1
    I[st + ST_RXNS] = rx_ns
    return OK


def _pack(blocks: list, dtype) -> tuple:
    """Concatenate flat blocks: (one array, the start offset of each block)."""
    starts, pos = [], 0
    for b in blocks:
        starts.append(pos)
        pos += len(b)
    return np.concatenate([np.asarray(b, dtype=dtype).ravel() for b in blocks]), starts


def message_tables(msgs) -> tuple:
    """(message rows, signal rows, signal widths, {"MESSAGE.si_field": signal index}) of codec
    messages, for the compiled receiver and encoder."""
    slot: dict[str, int] = {}
    sig_rows, nbits, msg_rows = [], [], []
    for m in msgs:
        lo = len(sig_rows)
        for s in m.signals:
            width = s.mask.bit_length()
            if (s.start & 7) + width > 64 or s.start + width > 8 * m.length:
                raise ValueError(f"{m.name}.{s.name}: a signal must fit 64 bits from its first byte")
            slot[f"{m.name}.{s.si_name}"] = len(sig_rows)
            sig_rows.append((s.start, s.mask, 1.0 if s.signed else 0.0, s.scale, s.offset, s.raw_min,
                             s.raw_max, s.si_factor, 1.0 if s.integer else 0.0))
            nbits.append(width)
        msg_rows.append((m.length, m.crc_bytes, m.counter_start, lo, len(sig_rows), m.frame_id))
    return msg_rows, sig_rows, nbits, slot


class FastReceiver(Receiver):
    """Receiver with the data-frame path compiled; the rare refusals (error, remote, 11-bit,
    unknown, masquerade) stay on the inherited Python path.  `cache` is built on demand from
    the arrays, for readers outside the control cycle (tests, tools)."""

    def __init__(self, codec: c.Codec, rx_names, tx_names, max_counter_delta: int = 2):
        self._init_common(codec, rx_names, tx_names, max_counter_delta)
        self.names = tuple(rx_names)
        self.index = {codec.frame_id(n): i for i, n in enumerate(self.names)}
        msgs = [codec.by_name[n] for n in self.names]
        msg_rows, sig_rows, nbits, self.slot = message_tables(msgs)   # slot: "MESSAGE.si_field" -> values index
        self._msgs = msgs
        ns = len(sig_rows)
        tail8 = [crc8_tail_table(m.frame_id) for m in msgs]
        st0 = [(-1, 0, 0)] * len(msgs)
        # int blocks after the header: messages, signal widths, CRC tails, CRC-8 table, CRC-16 table,
        # state, rejection detail; float blocks: signals, values (NaN: none yet), scratch
        ints, ioff = _pack([np.zeros(_H), np.array(msg_rows).ravel(), nbits, np.array(tail8).ravel(), TABLE8,
                            TABLE16, np.array(st0).ravel(), np.zeros(4)], np.int64)
        flts, foff = _pack([np.array(sig_rows, dtype=np.float64).ravel(), np.full(ns, np.nan), np.zeros(ns)],
                           np.float64)
        ints[[H_MSG, H_NBITS, H_TAIL8, H_T8, H_T16, H_ST, H_AUX]] = ioff[1:]
        ints[H_DELTA] = self.max_delta
        ints[[H_SIG, H_V, H_TMP]] = foff
        self._I, self._F = ints, flts
        self.MSG = ints[ioff[1]:ioff[2]].reshape(-1, _NM)                  # views, for Python readers
        self.values = flts[foff[1]:foff[1] + ns]
        self.state = ints[ioff[6]:ioff[7]].reshape(-1, _NST)
        self._aux = ints[ioff[7]:ioff[7] + 4]
        feed_kernel(0, b"", 0, ints, flts)      # load the compiled code now (a DLC refusal, no state)
        # rehearse(): one frame per message that fails only at its CRC (the stored CRC inverted)
        self._rehearsal = []
        for i, m in enumerate(msgs):
            body = m.length - m.crc_bytes
            good = m.crc(m.frame_id, bytes(body))
            self._rehearsal.append((i, bytes(body) + (good ^ ((1 << (8 * m.crc_bytes)) - 1)).to_bytes(m.crc_bytes, "little")))

    def rehearse(self) -> None:
        """Run every message's length and CRC path on the real tables with a frame whose CRC is
        wrong, so nothing is written and nothing counted: warms the kernel and its tables before
        a cycle (drivers/timing.CycleWaiter prewarm)."""
        I, F = self._I, self._F
        for m, frame in self._rehearsal:
            feed_kernel(m, frame, 0, I, F)

    def feed_kind(self, frame_id: int, data: bytes, rx_ns: int, is_extended: bool = True,
                  is_error: bool = False, is_remote: bool = False) -> str:
        """The frame's outcome as the log names it: 'ok' or the rejection kind."""
        m = self.index.get(frame_id)
        if m is None or is_error or is_remote or not is_extended:
            return self._refuse(frame_id, is_extended, is_error, is_remote).kind
        if data.__class__ is not bytes:
            data = bytes(data)
        code = feed_kernel(m, data, rx_ns, self._I, self._F)
        if code == OK:
            self.accepted += 1
            return "ok"
        r = self._rejection(m, frame_id, data, code)
        self.rejects[r.kind] += 1
        self.recent_rejections.append(r)
        return r.kind

    def feed(self, frame_id: int, data: bytes, rx_ns: int, *, is_extended: bool = True,
             is_error: bool = False, is_remote: bool = False):
        """Receiver.feed's answer (Decoded or Rejection), for callers that want the record."""
        kind = self.feed_kind(frame_id, data, rx_ns, is_extended, is_error, is_remote)
        if kind != "ok":
            return self.recent_rejections[-1]
        m = self.index[frame_id]
        return c.Decoded(self.names[m], frame_id, self._record(m), int(self.state[m, ST_LAST]))

    def _rejection(self, m: int, frame_id: int, data: bytes, code: int) -> c.Rejection:
        """The rejection with the reference receiver's detail text."""
        msg = self._msgs[m]
        name = msg.name
        a = self._aux
        if code == R_DLC:
            detail = f"{name}: {len(data)} bytes, expected {msg.length}"
        elif code == R_CRC:
            detail = f"{name}: CRC mismatch"
        elif code == R_RANGE:
            s = msg.signals[int(a[A_SIG]) - int(self.MSG[m, M_SLO])]
            detail = f"{name}.{s.name}: raw {int(a[A_RAW])} outside [{s.raw_min}, {s.raw_max}]"
        elif code == R_NEVER_SENT:
            detail = f"{name}: counter {int(a[A_CNT])} is never sent"
        elif code == R_REPEATED:
            detail = f"{name}: counter {int(a[A_CNT])} repeated"
        else:
            detail = f"{name}: counter {int(a[A_LAST])} -> {int(a[A_CNT])}"
        return c.Rejection(_KIND[code], frame_id, detail)

    def _record(self, m: int):
        msg = self._msgs[m]
        lo = int(self.MSG[m, M_SLO])
        vals = self.values[lo:lo + len(msg.signals)].tolist()
        return msg.record_cls(*(int(v) if s.integer else v for v, s in zip(vals, msg.signals)))

    @property
    def cache(self) -> dict:
        out = {}
        for m, name in enumerate(self.names):
            seq = int(self.state[m, ST_SEQ])
            if seq:
                out[name] = CacheEntry(self._record(m), int(self.state[m, ST_RXNS]), seq)
        return out

    def seq(self, name: str) -> int:
        return int(self.state[self.names.index(name), ST_SEQ])

    def age_ns(self, name: str, now_ns: int) -> int | None:
        m = self.names.index(name)
        return None if not self.state[m, ST_SEQ] else now_ns - int(self.state[m, ST_RXNS])


def load() -> None:
    """Load (or compile) the kernel before a process opens its bus; see run_step.load."""
    I = np.zeros(_H + _NM, dtype=np.int64)
    I[H_MSG] = _H
    I[_H + M_LEN] = 8             # one 8-byte message: the empty frame is a DLC refusal
    feed_kernel(0, b"", 0, I, np.zeros(1))


__all__ = ["FastReceiver", "feed_kernel", "load"]
