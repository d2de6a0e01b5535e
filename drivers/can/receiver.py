"""Receive side of one node: codec + alive-counter check + a latest-value cache.

Every frame ends as exactly one of: accepted (cache updated) or rejected (counted by kind,
the last few kept for the log).  Never raises on bus input.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from drivers.can import codec as c
from drivers.can.e2e import COUNTER_MODULO


# error classes in the id of a SocketCAN error frame (linux/can/error.h)
_ERROR_CLASSES = ((0x001, "tx-timeout"), (0x002, "lost-arbitration"), (0x004, "controller"), (0x008, "protocol"),
                  (0x010, "transceiver"), (0x020, "no-ack"), (0x040, "bus-off"), (0x080, "bus-error"),
                  (0x100, "restarted"))


def error_classes(frame_id: int) -> str:
    names = [n for bit, n in _ERROR_CLASSES if frame_id & bit]
    return ",".join(names) or "unspecified"


@dataclass(slots=True)
class CacheEntry:
    record: object
    rx_ns: int       # monotonic receive time
    seq: int         # accepted frames of this message so far


class Receiver:
    def __init__(self, codec: c.Codec, rx_names, tx_names, max_counter_delta: int = 2):
        self._init_common(codec, rx_names, tx_names, max_counter_delta)
        # a received id -> its message's generated decoder: the whitelist and the codec's lookup in one
        self._decoders = {fid: codec.by_id[fid].decode for fid in self.rx_ids}
        self.last_counter: dict[int, int] = {}
        self.cache: dict[str, CacheEntry] = {}

    def _init_common(self, codec: c.Codec, rx_names, tx_names, max_counter_delta: int) -> None:
        """The ids, limits and counts every receiver has (drivers/can/fast_receiver.py too)."""
        self.codec = codec
        self.rx_ids = {codec.frame_id(n): n for n in rx_names}
        self.tx_ids = {codec.frame_id(n): n for n in tx_names}
        self.max_delta = max_counter_delta
        self.rejects = {k: 0 for k in c.REJECTION_KINDS}
        self.accepted = 0
        self.recent_rejections: deque = deque(maxlen=32)

    @property
    def rejected(self) -> int:
        return sum(self.rejects.values())

    def _reject(self, kind: str, frame_id: int, detail: str) -> c.Rejection:
        self.rejects[kind] += 1
        r = c.Rejection(kind, frame_id, detail)
        self.recent_rejections.append(r)
        return r

    def feed(self, frame_id: int, data: bytes, rx_ns: int, *, is_extended: bool = True,
             is_error: bool = False, is_remote: bool = False):
        decode = self._decoders.get(frame_id)
        if decode is None or is_error or is_remote or not is_extended:
            return self._refuse(frame_id, is_extended, is_error, is_remote)
        out = decode(frame_id, data)
        if out.__class__ is c.Rejection:
            self.rejects[out.kind] += 1
            self.recent_rejections.append(out)
            return out
        counter = out.counter
        last = self.last_counter.get(frame_id)
        self.last_counter[frame_id] = counter
        if counter >= COUNTER_MODULO:
            return self._reject(c.COUNTER_JUMP, frame_id, f"{out.name}: counter {counter} is never sent")
        if last is not None:
            delta = (counter - last) % COUNTER_MODULO
            if delta == 0:
                return self._reject(c.COUNTER_REPEATED, frame_id, f"{out.name}: counter {counter} repeated")
            if delta > self.max_delta:
                return self._reject(c.COUNTER_JUMP, frame_id, f"{out.name}: counter {last} -> {counter}")
        entry = self.cache.get(out.name)
        if entry is None:
            self.cache[out.name] = CacheEntry(out.record, rx_ns, 1)
        else:
            entry.record, entry.rx_ns, entry.seq = out.record, rx_ns, entry.seq + 1
        self.accepted += 1
        return out

    def feed_kind(self, frame_id: int, data: bytes, rx_ns: int, is_extended: bool = True,
                  is_error: bool = False, is_remote: bool = False) -> str:
        """The frame's outcome as the log names it: 'ok' or the rejection kind."""
        out = self.feed(frame_id, data, rx_ns, is_extended=is_extended, is_error=is_error, is_remote=is_remote)
        return "ok" if out.__class__ is c.Decoded else out.kind

    def _refuse(self, frame_id: int, is_extended: bool, is_error: bool, is_remote: bool) -> c.Rejection:
        """Why a frame that is not a data frame of a received message is refused, in this order."""
        if is_error:
            return self._reject(c.ERROR_FRAME, frame_id, f"error frame: {error_classes(frame_id)}")
        if is_remote:
            return self._reject(c.REMOTE_FRAME, frame_id, "remote frame")
        if not is_extended:
            return self._reject(c.STANDARD_ID, frame_id, "11-bit id")
        if frame_id in self.tx_ids:
            return self._reject(c.MASQUERADE, frame_id, f"{self.tx_ids[frame_id]} sent by another node")
        return self._reject(c.UNKNOWN_ID, frame_id, "not a message this node receives")

    def age_ns(self, name: str, now_ns: int) -> int | None:
        e = self.cache.get(name)
        return None if e is None else now_ns - e.rx_ns

    def seq(self, name: str) -> int:
        e = self.cache.get(name)
        return 0 if e is None else e.seq
