"""Pure codec between CAN frames (8-byte classic, 64-byte FD) and typed records, driven by the DBC.

cantools reads the DBC (the single source of truth); the per-frame work is plain integer
bit operations, ~5x cheaper than cantools' encode and, unlike cantools' decode, it checks
length, id, CRC and every signal's [min|max] range.  Stateless: the alive-counter sequence
check lives in drivers.can.receiver.  Where the counter sits and how wide the CRC is (8 bits in
the last byte of classic frames, 16 bits in the last two of FD frames) come from the DBC's
`counter` and `crc` signals.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import cantools

from drivers.can.e2e import TABLE8, crc8_tail_table, frame_crc, frame_crc16
from drivers.can.records import RECORD_OF_MESSAGE, si_name

COUNTER_BITS = 4
FRAME_LENGTHS = (8, 64)          # classic frames, FD frames
_CRC_OF_WIDTH = {8: frame_crc, 16: frame_crc16}

# rejection kinds, reported and counted by name
DLC = "dlc"
UNKNOWN_ID = "unknown_id"
MASQUERADE = "masquerade"
CRC = "crc"
RANGE = "range"
COUNTER_REPEATED = "counter_repeated"
COUNTER_JUMP = "counter_jump"
ERROR_FRAME = "error_frame"
REMOTE_FRAME = "remote_frame"
STANDARD_ID = "standard_id"
REJECTION_KINDS = (DLC, UNKNOWN_ID, MASQUERADE, CRC, RANGE, COUNTER_REPEATED, COUNTER_JUMP,
                   ERROR_FRAME, REMOTE_FRAME, STANDARD_ID)


@dataclass(frozen=True, slots=True)
class Rejection:
    kind: str
    frame_id: int
    detail: str


@dataclass(frozen=True, slots=True)
class Decoded:
    name: str
    frame_id: int
    record: object
    counter: int


@dataclass(frozen=True, slots=True)
class _Signal:
    name: str          # DBC name (wire unit)
    si_name: str
    start: int
    mask: int
    signed: bool
    scale: float
    offset: float
    raw_min: int
    raw_max: int
    si_factor: float
    integer: bool


@dataclass(frozen=True, slots=True)
class _Message:
    name: str
    frame_id: int
    signals: tuple
    record_cls: type
    length: int
    counter_start: int
    crc_bytes: int
    crc: object              # crc(frame_id, bytes before the CRC) -> int
    is_fd: bool
    decode: object = None    # decode(frame_id, data) -> Decoded | Rejection: length, CRC, unpack (generated)
    encode: object = None    # encode(record, counter) -> (frame id, data, clamped) (generated)


class Codec:
    def __init__(self, dbc_path: str | Path):
        self.db = cantools.database.load_file(str(dbc_path), strict=True)
        self.by_id: dict[int, _Message] = {}
        self.by_name: dict[str, _Message] = {}
        for m in self.db.messages:
            if m.length not in FRAME_LENGTHS or not m.is_extended_frame or m.is_fd != (m.length > 8):
                raise ValueError(f"{m.name}: expected an 8-byte classic or a 64-byte FD extended frame")
            by_name = {s.name: s for s in m.signals}
            counter, crc = by_name.get("counter"), by_name.get("crc")
            if counter is None or counter.length != COUNTER_BITS or crc is None or crc.length not in _CRC_OF_WIDTH \
                    or crc.start != 8 * m.length - crc.length:
                raise ValueError(f"{m.name}: needs a 4-bit counter and an 8- or 16-bit crc in the last bytes")
            sigs = []
            for s in m.signals:
                if s.name in ("counter", "crc"):
                    continue
                if s.byte_order != "little_endian":
                    raise ValueError(f"{m.name}.{s.name}: only Intel byte order is supported")
                si, factor = si_name(s.name)
                scale, offset = float(s.scale), float(s.offset)
                lo = s.minimum if s.minimum is not None else offset
                hi = s.maximum if s.maximum is not None else offset + scale * ((1 << s.length) - 1)
                sigs.append(_Signal(s.name, si, s.start, (1 << s.length) - 1, s.is_signed, scale, offset,
                                    round((lo - offset) / scale), round((hi - offset) / scale), factor,
                                    scale == 1.0 and offset == 0.0))
            cls = RECORD_OF_MESSAGE[m.name]
            fields = tuple(cls.__dataclass_fields__)
            if tuple(s.si_name for s in sigs) != fields:
                raise ValueError(f"{m.name}: DBC signals {[s.si_name for s in sigs]} != {cls.__name__} {fields}")
            msg = _Message(m.name, m.frame_id, tuple(sigs), cls, m.length, counter.start, crc.length // 8,
                           _CRC_OF_WIDTH[crc.length], m.is_fd)
            msg = dataclasses.replace(msg, decode=_make_decode(msg, _make_unpack(msg)), encode=_make_encode(msg))
            self.by_id[m.frame_id] = msg
            self.by_name[m.name] = msg

    def frame_id(self, name: str) -> int:
        return self.by_name[name].frame_id

    def decode(self, frame_id: int, data: bytes) -> Decoded | Rejection:
        msg = self.by_id.get(frame_id)
        if msg is None:
            return Rejection(UNKNOWN_ID, frame_id, "id not in the DBC")
        return msg.decode(frame_id, data)

    def encode(self, name: str, record, counter: int) -> tuple[int, bytes, int]:
        """(frame id, data bytes, number of signals clamped to their DBC range)."""
        return self.by_name[name].encode(record, counter)

    def length(self, name: str) -> int:
        return self.by_name[name].length


def _make_unpack(msg: _Message):
    """Straight-line code for one message's signals, generated once from the DBC: the shifts,
    masks, range limits and unit factors are constants in it, so a frame costs no per-signal
    attribute lookups or loop (a resolver frame's whole decode 3.0 -> 2.6 us here; the CRC and
    the two record objects are the rest).  The arithmetic is the loop's it replaced, term for
    term: v, or (v * scale + offset) * si_factor."""
    lines = ["def unpack(frame_id, raw):"]
    args = []
    for i, s in enumerate(msg.signals):
        v = f"v{i}"
        lines.append(f"    {v} = (raw >> {s.start}) & {s.mask}")
        if s.signed:
            lines.append(f"    if {v} > {s.mask >> 1}:")
            lines.append(f"        {v} -= {s.mask + 1}")
        lines.append(f"    if not {s.raw_min} <= {v} <= {s.raw_max}:")
        lines.append(f"        return _range(frame_id, {s.name!r}, {v}, {s.raw_min}, {s.raw_max})")
        args.append(v if s.integer else f"({v} * {s.scale!r} + {s.offset!r}) * {s.si_factor!r}")
    lines.append(f"    return _Decoded({msg.name!r}, frame_id, _Record({', '.join(args)}), "
                 f"(raw >> {msg.counter_start}) & {(1 << COUNTER_BITS) - 1})")
    name = msg.name

    def _range(frame_id, signal, v, lo, hi):
        return Rejection(RANGE, frame_id, f"{name}.{signal}: raw {v} outside [{lo}, {hi}]")
    namespace = {"_Decoded": Decoded, "_Record": msg.record_cls, "_range": _range}
    exec(compile("\n".join(lines), f"<codec {msg.name}>", "exec"), namespace)   # noqa: S102 - our own DBC
    return namespace["unpack"]


def _crc8_expr(data: str, n: int) -> str:
    """The CRC-8 register after bytes 0..n-1 of `data`, the table lookups written out."""
    expr = f"0xFF ^ {data}[0]"
    for i in range(1, n):
        expr = f"_T[{expr}] ^ {data}[{i}]"
    return f"_T[{expr}]"


def _make_decode(msg: _Message, unpack):
    """Length check, CRC check and unpack of one message as one generated function.  Classic
    frames: the seven data-byte lookups written out and the id's four bytes folded into one
    per-id table (e2e.crc8_tail_table), the same CRC-8 as e2e.frame_crc.  FD frames keep the
    CRC-16 loop.  The rejections are the ones the generic path gave, word for word."""
    n, body, name = msg.length, msg.length - msg.crc_bytes, msg.name

    def _dlc(frame_id, got):
        return Rejection(DLC, frame_id, f"{name}: {got} bytes, expected {n}")

    def _crc(frame_id):
        return Rejection(CRC, frame_id, f"{name}: CRC mismatch")
    lines = ["def decode(frame_id, data):",
             f"    if len(data) != {n}:",
             "        return _dlc(frame_id, len(data))"]
    if msg.crc_bytes == 1:
        lines.append(f"    if _TAIL[{_crc8_expr('data', body)}] != data[{body}]:")
    else:
        lines.append(f"    if _crc16(frame_id, data[:{body}]) != int.from_bytes(data[{body}:], 'little'):")
    lines += ["        return _crc(frame_id)",
              "    return _unpack(frame_id, int.from_bytes(data, 'little'))"]
    namespace = {"_T": TABLE8, "_TAIL": crc8_tail_table(msg.frame_id), "_crc16": msg.crc, "_dlc": _dlc,
                 "_crc": _crc, "_unpack": unpack}
    exec(compile("\n".join(lines), f"<codec decode {name}>", "exec"), namespace)   # noqa: S102 - our own DBC
    return namespace["decode"]


def _make_encode(msg: _Message):
    """One message's encoder as straight-line code, the arithmetic the per-signal loop did, term
    for term: an integer signal as int(v); a physical one as round((v / si_factor - offset) /
    scale) with NaN -> the raw minimum; each clamped to its DBC range and counted."""
    lines = ["def encode(rec, counter):", "    clamped = 0",
             f"    raw = (counter & {(1 << COUNTER_BITS) - 1}) << {msg.counter_start}"]
    for i, s in enumerate(msg.signals):
        v = f"v{i}"
        if s.integer:
            lines.append(f"    {v} = int(rec.{s.si_name})")
        else:
            phys = f"rec.{s.si_name}" if s.si_factor == 1.0 else f"rec.{s.si_name} / {s.si_factor!r}"
            lines += [f"    p = {phys}",
                      f"    {v} = round((p - {s.offset!r}) / {s.scale!r}) if p == p else {s.raw_min}"]
        lines += [f"    if {v} < {s.raw_min}:",
                  f"        {v} = {s.raw_min}",
                  "        clamped += 1",
                  f"    elif {v} > {s.raw_max}:",
                  f"        {v} = {s.raw_max}",
                  "        clamped += 1",
                  f"    raw |= ({v} & {s.mask}) << {s.start}"]
    body = msg.length - msg.crc_bytes
    if msg.crc_bytes == 1:
        lines += [f"    b = raw.to_bytes({msg.length}, 'little')",
                  f"    return {msg.frame_id}, (raw | _TAIL[{_crc8_expr('b', body)}] << {8 * body}).to_bytes({msg.length}, 'little'), clamped"]
    else:
        lines += [f"    payload = raw.to_bytes({msg.length}, 'little')[:{body}]",
                  f"    return {msg.frame_id}, payload + _crc16({msg.frame_id}, payload).to_bytes({msg.crc_bytes}, 'little'), clamped"]
    namespace = {"_T": TABLE8, "_TAIL": crc8_tail_table(msg.frame_id), "_crc16": msg.crc}
    exec(compile("\n".join(lines), f"<codec encode {msg.name}>", "exec"), namespace)   # noqa: S102 - our own DBC
    return namespace["encode"]
