"""The codec's encoder compiled: a message's signals from a float array into the frame's bytes,
counter and CRC included, in one numba call.

The generated Python encoder (drivers/can/codec.py) is the reference; this gives the same
bytes and the same count of clamped signals for every finite or NaN input (a test encodes
random, half-way, out-of-range and NaN values of every DBC message both ways and compares).
The one difference: an infinite physical value, on which the reference raises OverflowError
(Python's round), is clamped here like any other out-of-range value.

The caller's values come from one array laid out as it likes (the controller's six coil
currents and the enable nibble, say): each message is built with the name of the array slot
each of its signals reads, so VALVE_CMD_1 and VALVE_CMD_2 are both encoded from the same array
without building a record.
"""
from __future__ import annotations

import numpy as np

from drivers.can import codec as c
from drivers.can.e2e import TABLE8, TABLE16, crc8_tail_table
from drivers.can.fast_receiver import (_NG, _NM, G_INT, G_MASK, G_OFFSET, G_RMAX, G_RMIN, G_SCALE, G_SI, G_START,
                                       M_CRCB, M_CSTART, M_FID, M_LEN, M_SHI, M_SLO, _pack, crc8_register,
                                       crc16_frame, message_tables)
from drivers.jit import njit

# where each block of the int array starts (I[0:_H]); the float array is the signal table alone
E_MSG, E_NBITS, E_TAIL8, E_T8, E_T16, E_SRC = range(6)
_H = 6


@njit(cache=True)
def _put(out, start, nbits, v):
    """OR the low nbits of v into little-endian `out` at bit `start` (within 64 bits of its first byte)."""
    u = np.uint64(v) & np.uint64((1 << nbits) - 1)
    first = start >> 3
    shift = np.uint64(start & 7)
    u <<= shift
    nbytes = (np.int64(shift) + nbits + 7) >> 3
    for i in range(nbytes):
        out[first + i] |= np.uint8((u >> np.uint64(8 * i)) & np.uint64(0xFF))


@njit(cache=True)
def encode_kernel(m, vals, counter, I, F, out):
    """Message m's frame into out[:length]; returns the number of signals clamped to their range."""
    mo = I[E_MSG] + _NM * m
    n = I[mo + M_LEN]
    body = n - I[mo + M_CRCB]
    for i in range(n):
        out[i] = 0
    _put(out, I[mo + M_CSTART], 4, counter & 0xF)
    clamped = 0
    src, nbits = I[E_SRC], I[E_NBITS]
    for s in range(I[mo + M_SLO], I[mo + M_SHI]):
        g = _NG * s
        x = vals[I[src + s]]
        rmin, rmax = np.int64(F[g + G_RMIN]), np.int64(F[g + G_RMAX])
        if F[g + G_INT] != 0.0:
            v = np.int64(x)                                   # int(): toward zero
        else:
            p = x / F[g + G_SI]                               # / 1.0 is exact: the reference skips it
            if p != p:
                v = rmin
            else:
                y = (p - F[g + G_OFFSET]) / F[g + G_SCALE]
                # far outside: clamped either way, and no int64 overflow on the way
                if y < rmin - 1.0:
                    v = rmin - 1
                elif y > rmax + 1.0:
                    v = rmax + 1
                else:
                    v = round(y)                              # half to even, as Python's
        if v < rmin:
            v = rmin
            clamped += 1
        elif v > rmax:
            v = rmax
            clamped += 1
        _put(out, np.int64(F[g + G_START]), I[nbits + s], v & np.int64(F[g + G_MASK]))
    if I[mo + M_CRCB] == 1:
        out[body] |= np.uint8(I[I[E_TAIL8] + 256 * m + crc8_register(out, body, I, I[E_T8])])
    else:
        crc = crc16_frame(out, body, I[mo + M_FID], I, I[E_T16])
        out[body] = np.uint8(crc & 0xFF)
        out[body + 1] = np.uint8(crc >> 8)
    return clamped


class FastEncoder:
    """layouts: {message name: the slot names of the value array it is encoded from}; each
    signal reads the slot named like its SI field (`boom_up_ma`, `enable`, ...)."""

    def __init__(self, codec: c.Codec, layouts: dict):
        self.names = tuple(layouts)
        self.index = {n: i for i, n in enumerate(self.names)}
        msgs = [codec.by_name[n] for n in self.names]
        msg_rows, sig_rows, nbits, _ = message_tables(msgs)
        src = []
        for m in msgs:
            layout = tuple(layouts[m.name])
            for s in m.signals:
                if s.si_name not in layout:
                    raise ValueError(f"{m.name}.{s.si_name}: not in the value layout {layout}")
                src.append(layout.index(s.si_name))
        self.frame_ids = tuple(m.frame_id for m in msgs)
        self.lengths = tuple(m.length for m in msgs)
        ints, ioff = _pack([np.zeros(_H), np.array(msg_rows).ravel(), nbits,
                            np.array([crc8_tail_table(m.frame_id) for m in msgs]).ravel(), TABLE8, TABLE16, src],
                           np.int64)
        ints[:_H] = ioff[1:]
        self._I = ints
        self._F = np.array(sig_rows, dtype=np.float64).ravel()
        self._out = np.zeros(max(self.lengths), dtype=np.uint8)
        encode_kernel(0, np.zeros(len(layouts[self.names[0]])), 0, self._I, self._F, self._out)   # load it now

    def encode(self, m: int, vals: np.ndarray, counter: int) -> tuple[int, bytes, int]:
        """(frame id, data bytes, signals clamped) of message m from the value array."""
        clamped = encode_kernel(m, vals, counter, self._I, self._F, self._out)
        return self.frame_ids[m], self._out[:self.lengths[m]].tobytes(), clamped


def load() -> None:
    """Load (or compile) the kernel before a process opens its bus; see run_step.load."""
    msg = np.zeros(_NM, dtype=np.int64)
    msg[M_LEN], msg[M_CRCB], msg[M_CSTART] = 8, 1, 48       # an 8-byte message without signals
    ints, ioff = _pack([np.zeros(_H), msg, [], np.zeros(256), TABLE8, TABLE16, []], np.int64)
    ints[:_H] = ioff[1:]
    encode_kernel(0, np.zeros(1), 0, ints, np.zeros(_NG), np.zeros(8, dtype=np.uint8))


__all__ = ["FastEncoder", "encode_kernel", "load"]
