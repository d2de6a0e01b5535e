"""Read our MCAP logs back with the mcap library's own reader, tolerating a cut-off file.

A file left by kill -9 has no summary section; reading it in stream order yields every
complete record up to the cut, and the caller is told how it ended.  A run logged in parts
(logging.max_file_mb) is read whole from its first file: each part names the next
(`log_part_end`).  Parts that are gone (the budget, logging.keep_total_mb, deletes a long run's
middle parts and keeps its first) are said, and the reading goes on with the next part that is
still there, so the run's end and its summary are read too.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader

from drivers.mcap_log import split_part


@dataclass
class McapContents:
    messages: dict = field(default_factory=dict)   # topic -> list of (log_time_ns, payload dict)
    metadata: dict = field(default_factory=dict)   # name -> dict (JSON values decoded where possible)
    complete: bool = True
    warning: str = ""
    parts: list = field(default_factory=list)      # the files read, in order
    missing_parts: list = field(default_factory=list)   # the run's parts named but gone, in order
    # (last log time before, first log time after) each run of missing parts: nothing is known
    # of what happened in between, so no analysis may read the silence there as a stall
    unlogged_ns: list = field(default_factory=list)

    def topic(self, name: str) -> list:
        return self.messages.get(name, [])

    @property
    def topics(self) -> set:
        return set(self.messages)


def _decode_meta(data: dict) -> dict:
    out = {}
    for k, v in data.items():
        try:
            out[k] = json.loads(v)
        except (TypeError, ValueError):
            out[k] = v
    return out


def read_mcap(path: str, follow_parts: bool = True) -> McapContents:
    out = _read_one(path)
    out.parts = [path]
    while follow_parts and isinstance(out.metadata.get("log_part_end"), dict):
        nxt = os.path.join(os.path.dirname(path), str(out.metadata.pop("log_part_end").get("next", "")))
        gone = []
        if not os.path.isfile(nxt):
            out.complete = False
            later, gone = _next_surviving_part(nxt)
            out.missing_parts += gone
            what = (f"{gone[0]} to {os.path.basename(gone[-1])}: {len(gone)} parts of the run are missing"
                    if len(gone) > 1 else f"{gone[0]}: the next part of the run is missing")
            out.warning = (out.warning + "; " if out.warning else "") + what + \
                (f" (deleted by the log budget?); read on from {later}" if later else "")
            if later is None:
                break
            nxt = later
        part = _read_one(nxt)
        if gone and later is not None:
            out.unlogged_ns.append((_last_ns(out.messages), _first_ns(part.messages)))
        for topic, records in part.messages.items():
            out.messages.setdefault(topic, []).extend(records)
        out.metadata.update(part.metadata)          # the run's own metadata is the same in each part
        out.complete = out.complete and part.complete
        out.warning = "; ".join(w for w in (out.warning, part.warning) if w)
        out.parts.append(nxt)
    return out


def _last_ns(messages: dict) -> int | None:
    return max((recs[-1][0] for recs in messages.values() if recs), default=None)


def _first_ns(messages: dict) -> int | None:
    return min((recs[0][0] for recs in messages.values() if recs), default=None)


def _next_surviving_part(missing: str) -> tuple[str | None, list]:
    """The first part after `missing` (<stem>.partN.mcap) still on disk, and the parts gone
    before it (paths, from `missing` on)."""
    d = os.path.dirname(missing)
    stem, n = split_part(os.path.basename(missing))
    later = sorted(k for s, k in (split_part(x) for x in os.listdir(d or ".") if x.endswith(".mcap"))
                   if s == stem and k > n)
    if n == 1 or not later:
        return None, [missing]
    return os.path.join(d, f"{stem}.part{later[0]}.mcap"), \
        [os.path.join(d, f"{stem}.part{k}.mcap") for k in range(n, later[0])]


def _read_one(path: str) -> McapContents:
    out = McapContents()
    with open(path, "rb") as f:
        try:
            reader = make_reader(f)
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                out.messages.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
            for meta in reader.iter_metadata():
                out.metadata[meta.name] = _decode_meta(meta.metadata)
            return out
        except (McapError, EOFError, ValueError, OSError) as exc:
            first_error = exc
    # truncated: stream through what is there
    out = McapContents(complete=False)
    n = 0
    with open(path, "rb") as f:
        try:
            reader = NonSeekingReader(f)
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                out.messages.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
                n += 1
        except (McapError, EOFError, ValueError, OSError) as exc:
            out.warning = f"{path}: truncated after {n} messages ({type(exc).__name__}: {exc}); " \
                          f"first read failed with {type(first_error).__name__}"
        else:
            out.warning = f"{path}: no summary section ({first_error}); read {n} messages in stream order"
    return out
