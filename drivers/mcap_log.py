"""MCAP logging that never blocks the caller.

The caller's side is one `multiprocessing.Queue.put_nowait` per batch; JSON encoding,
compression and disk writes happen in a separate writer *process* (a writer thread in the
controller's process would fight the loop for the GIL: see shared/reference/realtime.md).
Create the logger before raising the loop's priority: the queue's feeder thread starts on
the first put and inherits the scheduling policy of its creator.

Flushes at least every `flush_period_s` (a kill -9 of the writer loses at most that much);
`finish()` writes the summary so the file is complete; records that did not fit the queue are
counted as dropped, never waited for.  If the process that owns the logger dies (kill -9),
the writer notices within one flush period, writes what reached it and finishes the file
itself.  A write error (disk full), from the file's first bytes on, stops writing but never the
draining, and raises `degraded` for the caller to report; so does a writer that died.  Control
goes on, and the owner never waits at exit on a queue nobody reads.
"""
from __future__ import annotations

import json
import multiprocessing as mp
import os
import queue
import time
from pathlib import Path

_FINISH = "__finish__"
ERROR_TEXT_BYTES = 512


def json_schema(properties: dict, title: str) -> dict:
    """A JSON schema for a flat record; property values are JSON-schema type names."""
    props = {}
    for key, typ in properties.items():
        if isinstance(typ, dict):
            props[key] = typ
        elif typ.startswith("array:"):
            props[key] = {"type": "array", "items": {"type": typ.split(":", 1)[1]}}
        else:
            props[key] = {"type": typ}
    return {"title": title, "type": "object", "properties": props}


def _writer_main(path: str, channels: dict, metadata: dict, q, result_q, flush_period_s: float,
                 parent_pid: int = 0, degraded=None, error_text=None) -> None:
    import signal

    from mcap.writer import CompressionType, Writer

    from drivers.mcap_fast_add import fast_adder
    from drivers.mcap_index_spill import attach as attach_index_spill

    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the parent decides when we stop
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    written = 0
    error = ""
    f = writer = spill = None
    ids = {}

    def fail(exc) -> str:
        # the reason first, in shared memory, then the flag: the owner reads both without waiting
        # (a notice on the result queue could still sit in this side's feeder thread)
        if error_text is not None:
            error_text.value = str(exc).encode(errors="replace")[:ERROR_TEXT_BYTES - 1]
        if degraded is not None:
            degraded.set()
        return str(exc)

    try:
        f = open(path, "wb")
        writer = Writer(f, chunk_size=256 * 1024, compression=CompressionType.ZSTD)
        writer.start(profile="", library="hil-excavator mcap_log")
        # one chunk per flush: keep their indexes on disk, not in memory (drivers/mcap_index_spill.py)
        spill = attach_index_spill(writer, os.path.dirname(os.path.abspath(path)))
        for name, schema in channels.items():
            sid = writer.register_schema(name=schema.get("title", name), encoding="jsonschema",
                                         data=json.dumps(schema).encode())
            ids[name] = writer.register_channel(topic=name, message_encoding="json", schema_id=sid)
        for name, data in metadata.items():
            writer.add_metadata(name, {k: (v if isinstance(v, str) else json.dumps(v)) for k, v in data.items()})
    except OSError as exc:
        # the disk was full (or the file could not be made) before the first record: degraded from
        # the start, and still draining, or the owner's queue fills and it hangs at exit
        error = fail(exc)
    add = None if error else fast_adder(writer) or (
        lambda cid, t, data, sq: writer.add_message(cid, log_time=t, publish_time=t, sequence=sq, data=data))
    seq = 0
    encode = json.JSONEncoder(separators=(",", ":"), check_circular=False).encode   # ~17 % faster than dumps
    next_flush = time.monotonic() + flush_period_s
    summary = {}

    def write(batch) -> None:
        nonlocal seq, written, error
        for channel, log_ns, payload in batch:
            if error:
                return          # degraded: keep draining so the caller never blocks
            try:
                add(ids[channel], log_ns, encode(payload).encode(), seq)
                seq += 1
                written += 1
            except OSError as exc:  # disk full
                error = fail(exc)

    while True:
        timeout = max(0.0, next_flush - time.monotonic())
        try:
            item = q.get(timeout=timeout)
        except queue.Empty:
            item = None
        if item is not None:
            if item[0] == _FINISH:
                summary = item[1]
                break
            write(item)
        if time.monotonic() >= next_flush:
            next_flush = time.monotonic() + flush_period_s
            if not error:
                try:
                    writer.flush()
                    f.flush()
                    os.fsync(f.fileno())
                except OSError as exc:
                    error = fail(exc)
            if parent_pid and os.getppid() != parent_pid:
                # the owner is gone (kill -9): take what is still in the pipe, then finish
                while True:
                    try:
                        item = q.get(timeout=0.05)
                    except (queue.Empty, OSError, EOFError):
                        break
                    if item[0] == _FINISH:
                        break
                    write(item)
                summary = {"exit": f"the logging process {parent_pid} died; finished by the writer"}
                break
    try:
        summary = dict(summary, records_written=written, writer_error=error)
        if writer is not None:
            writer.add_metadata("run_summary", {k: json.dumps(v) for k, v in summary.items()})
            writer.finish()
    except OSError as exc:
        error = error or str(exc)
    if f is not None:
        try:
            f.close()
        except OSError as exc:
            error = error or str(exc)
    if spill is not None:
        spill.close()
    result_q.put({"records_written": written, "writer_error": error})


class McapLogger:
    def __init__(self, path: str | Path, channels: dict, metadata: dict, flush_period_s: float = 0.1,
                 queue_records: int = 20000):
        self.path = str(path)
        check_log_directory(Path(self.path).parent)
        ctx = mp.get_context("spawn")
        self._q = ctx.Queue(maxsize=queue_records)
        self._result_q = ctx.Queue()
        self._degraded = ctx.Event()
        self._error_text = ctx.Array("c", ERROR_TEXT_BYTES, lock=False)
        self._proc = ctx.Process(target=_writer_main, name="mcap-writer",
                                 args=(self.path, channels, metadata, self._q, self._result_q, flush_period_s,
                                       os.getpid(), self._degraded, self._error_text))
        self._proc.start()
        self.dropped = 0
        self.enqueued = 0
        self._finished = None
        self.error = ""

    @property
    def degraded(self) -> bool:
        """True once the writer could not write (disk full...); `error` then says why.  Cheap
        enough to ask once a second from the loop."""
        if not self._degraded.is_set():
            if self._finished is not None or self._proc.is_alive():
                return False
            # the writer died without saying so (a bug, or killed): nothing more is written
            self.error = f"the MCAP writer process exited with code {self._proc.exitcode}"
            self._degraded.set()
            return True
        if not self.error:
            self.error = self._error_text.value.decode(errors="replace") or "write failed"
        return True

    def log(self, channel: str, log_ns: int, payload: dict) -> None:
        self.log_batch([(channel, log_ns, payload)])

    def log_batch(self, batch: list) -> None:
        """One queue put for a cycle's records; if the queue is full they are dropped and counted."""
        if not batch:
            return          # an empty list is not a record (and the writer reads item[0])
        try:
            self._q.put_nowait(batch)
            self.enqueued += len(batch)
        except queue.Full:
            self.dropped += len(batch)

    def finish(self, summary: dict | None = None, timeout_s: float = 10.0) -> dict:
        if self._finished is not None:
            return self._finished
        t_start = time.monotonic()
        summary = dict(summary or {}, records_dropped=self.dropped, records_enqueued=self.enqueued)
        result = {}
        try:
            if self._proc.is_alive():       # a dead writer's queue may be full: no 10 s wait to say so
                self._q.put((_FINISH, summary), timeout=timeout_s)
            while self._proc.is_alive() or not self._result_q.empty():
                try:
                    result = self._result_q.get(timeout=0.1)
                except queue.Empty:
                    if time.monotonic() - t_start > timeout_s:
                        break
                    continue
                if "records_written" in result:
                    break
        except queue.Full:
            pass
        if "records_written" not in result:
            code = self._proc.exitcode
            result = {"records_written": 0, "writer_error": self.error or (
                f"the MCAP writer process exited with code {code}" if code is not None else "writer did not finish")}
        self._proc.join(timeout=timeout_s)
        if self._proc.is_alive():
            self._proc.kill()
        # nobody reads the queue any more: never let the exit wait on its feeder thread (with a dead
        # writer it blocks on a full pipe for ever)
        self._q.cancel_join_thread()
        self._finished = dict(result, records_dropped=self.dropped, path=self.path)
        return self._finished


class NullLogger:
    """logging.enabled: false — the McapLogger surface, nothing written (benchmarks of the
    logger's own cost on the loop; never the default)."""

    def __init__(self, *_, **__):
        self.path = ""
        self.dropped = 0
        self.enqueued = 0

    def log(self, channel: str, log_ns: int, payload: dict) -> None:
        pass

    def log_batch(self, batch: list) -> None:
        pass

    degraded = False
    error = ""

    def finish(self, summary: dict | None = None, timeout_s: float = 10.0) -> dict:
        return {"records_written": 0, "writer_error": "", "records_dropped": 0, "path": "", "disabled": True}


def check_log_directory(directory: str | Path) -> None:
    """Make the directory if need be; raise ConfigError naming logging.directory when no log file
    can be made there (missing parent on a read-only or pseudo file system, no write permission),
    so a node refuses to start instead of running with a writer that dies on its first open."""
    from drivers.errors import ConfigError
    d = Path(directory)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError("logging.directory", str(directory),
                          f"a writable directory (cannot make it: {exc.strerror})") from None
    if not d.is_dir():
        raise ConfigError("logging.directory", str(directory), "a writable directory (this is not a directory)")
    if not os.access(d, os.W_OK | os.X_OK):
        raise ConfigError("logging.directory", str(directory), "a writable directory (not writable by this process)")


def run_log_path(directory: str | Path, role: str) -> Path:
    """logs/<UTC start time>_<role>.mcap"""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    base = Path(directory) / f"{stamp}_{role}_{os.getpid()}.mcap"
    return base
