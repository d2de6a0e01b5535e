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

A node that runs for days (a daemon held safe after an unclean restart logs ~62 kB/s, 5.4 GB a
day) can cut its log into parts (`max_file_bytes`: each part a whole MCAP file with every channel,
the run's metadata and a `log_part` record naming the first and previous part) and keep the
directory's run logs under a total (`keep_total_bytes`: runs' middle parts first, then the
oldest files; never what a live writer holds, in this process or another: its current part and
its run's first part), as journald's SystemMaxUse does.
"""
from __future__ import annotations

import fcntl
import json
import multiprocessing as mp
import os
import queue
import re
import sys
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


RUN_LOG = re.compile(r"^\d{8}T\d{6}Z_.+\.mcap$")     # run_log_path's names and their parts
_PART_OF = re.compile(r"^(?P<stem>.+?)(?:\.part(?P<n>\d+))?\.mcap$")


def split_part(name: str) -> tuple[str, int]:
    """(stem, part number) of a run log's file name: 'X.mcap' is part 1 of X, 'X.part7.mcap' part 7."""
    m = _PART_OF.match(name)
    return (m["stem"], int(m["n"] or 1)) if m else (name, 1)


def part_path(path: str, part: int) -> str:
    """The file of a run's part (1: the run's own path; then <stem>.part<n>.mcap)."""
    if part == 1:
        return path
    stem, ext = os.path.splitext(path)
    return f"{stem}.part{part}{ext}"


def _unlink_unless_live(full: str) -> bool | None:
    """Delete a run log unless a live writer holds it (True: deleted; False: live; None: gone).
    A writer holds a shared flock on the part it writes and on its run's first part; the
    exclusive try here fails on either, whichever process (or this one) holds it, and the lock is
    gone the moment that writer dies, so a crashed run's files are deletable as any old run's."""
    try:
        fd = os.open(full, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return False
        os.unlink(full)
        return True
    except OSError:
        return None
    finally:
        os.close(fd)


def enforce_budget(directory: str, keep_total_bytes: int, writing: str) -> tuple[list, int]:
    """Delete run logs in directory until the run logs there take at most keep_total_bytes;
    returns (what was deleted, the run logs' total after).  First the middle parts of runs
    (neither a run's first part, with its start and configuration, nor its last, with its end
    and summary), oldest first by modification time, then whole files oldest first.  So a
    controller held safe for days after a crash eats its own middle parts before the start and
    the end of the run that crashed.  Never deleted: the file being written, and what any live
    writer holds (its current part and its run's first part), in this process or another one
    sharing the directory (the simulator beside the controller).  Only names run_log_path makes
    are touched, and nothing else in the directory."""
    if keep_total_bytes <= 0:
        return [], 0
    files, last_part = [], {}
    for name in os.listdir(directory):
        full = os.path.join(directory, name)
        if RUN_LOG.match(name) and os.path.isfile(full):
            try:
                st = os.stat(full)
            except OSError:
                continue
            stem, n = split_part(name)
            last_part[stem] = max(last_part.get(stem, 0), n)
            files.append((st.st_mtime_ns, name, full, st.st_size, stem, n))
    total = sum(f[3] for f in files)
    deleted = []
    # (an edge, oldest): the middle parts of every run go before any run's first or last part
    order = sorted(files, key=lambda f: (f[5] == 1 or f[5] == last_part[f[4]], f[0], f[1]))
    for _, _, full, size, _, _ in order:
        if total <= keep_total_bytes:
            break
        if os.path.abspath(full) == os.path.abspath(writing):
            continue
        gone = _unlink_unless_live(full)
        if gone is False:
            continue
        total -= size
        if gone:
            deleted.append(full)
    return deleted, total


def _say(priority: int, text: str) -> None:
    try:
        sys.stderr.write(f"<{priority}>mcap-writer: {text}\n")
        sys.stderr.flush()
    except (OSError, ValueError):
        pass            # no stderr to tell: the summary still lists parts and deletions


def _writer_main(path: str, channels: dict, metadata: dict, q, result_q, flush_period_s: float,
                 parent_pid: int = 0, degraded=None, error_text=None, max_file_bytes: int = 0,
                 keep_total_bytes: int = 0) -> None:
    import signal

    from mcap.writer import CompressionType, Writer

    from drivers.mcap_fast_add import fast_adder
    from drivers.mcap_index_spill import attach as attach_index_spill

    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the parent decides when we stop
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    written = 0
    error = ""
    f = writer = spill = add = None
    ids = {}
    parts: list = []
    deleted: list = []
    first_hold: list = []          # an fd holding the first part's lock once it is closed for writing
    directory = os.path.dirname(os.path.abspath(path))

    def fail(exc) -> str:
        # the reason first, in shared memory, then the flag: the owner reads both without waiting
        # (a notice on the result queue could still sit in this side's feeder thread)
        if error_text is not None:
            error_text.value = str(exc).encode(errors="replace")[:ERROR_TEXT_BYTES - 1]
        if degraded is not None:
            degraded.set()
        return str(exc)

    def open_part() -> None:
        """The next file of the run, self-describing: every channel, the run's metadata and
        which part of the run it is."""
        nonlocal f, writer, spill, add
        n = len(parts) + 1
        name = part_path(path, n)
        f = open(name, "wb")
        fcntl.flock(f.fileno(), fcntl.LOCK_SH)       # live: no budget deletes it (enforce_budget)
        parts.append(name)
        writer = Writer(f, chunk_size=256 * 1024, compression=CompressionType.ZSTD)
        writer.start(profile="", library="hil-excavator mcap_log")
        # one chunk per flush: keep their indexes on disk, not in memory (drivers/mcap_index_spill.py)
        spill = attach_index_spill(writer, directory)
        ids.clear()
        for cname, schema in channels.items():
            sid = writer.register_schema(name=schema.get("title", cname), encoding="jsonschema",
                                         data=json.dumps(schema).encode())
            ids[cname] = writer.register_channel(topic=cname, message_encoding="json", schema_id=sid)
        for mname, data in metadata.items():
            writer.add_metadata(mname, {k: (v if isinstance(v, str) else json.dumps(v)) for k, v in data.items()})
        if max_file_bytes:
            writer.add_metadata("log_part", {"part": str(n), "first": os.path.basename(path),
                                             "previous": os.path.basename(parts[-2]) if n > 1 else ""})
        add = fast_adder(writer) or (
            lambda cid, t, data, sq: writer.add_message(cid, log_time=t, publish_time=t, sequence=sq, data=data))
        if n == 1 and max_file_bytes:
            # the run's first part, with its start, stays while the run lives: held by its own fd
            first_hold.append(os.open(name, os.O_RDONLY))
            fcntl.flock(first_hold[0], fcntl.LOCK_SH)
        gone, left = enforce_budget(directory, keep_total_bytes, name)
        deleted.extend(gone)
        # journal lines (the node's stderr is the writer's): where the log goes on, what went
        if n > 1:
            _say(6, f"log continues in {name}")
        if gone:
            _say(5, f"logging.keep_total_mb {keep_total_bytes / 1e6:g}: deleted run logs (middle parts first, then the oldest) "
                    f"{', '.join(os.path.basename(g) for g in gone)}")
        if left > keep_total_bytes:
            _say(4, f"logging.keep_total_mb {keep_total_bytes / 1e6:g}: the run logs take {left / 1e6:.3g} MB: "
                    "what is left is held by live runs (their first and current parts), never deleted")

    def close_part(extra: dict) -> None:
        nonlocal f, writer, spill
        try:
            if writer is not None:
                for mname, data in extra.items():
                    writer.add_metadata(mname, {k: json.dumps(v) for k, v in data.items()})
                writer.finish()
        finally:
            if f is not None:
                f.close()
            if spill is not None:
                spill.close()
            f = writer = spill = None

    try:
        open_part()
    except OSError as exc:
        # the disk was full (or the file could not be made) before the first record: degraded from
        # the start, and still draining, or the owner's queue fills and it hangs at exit
        error = fail(exc)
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
                    if max_file_bytes and f.tell() >= max_file_bytes:
                        # a long-running daemon's log is cut into parts, each a whole MCAP file
                        close_part({"log_part_end": {"next": os.path.basename(part_path(path, len(parts) + 1))}})
                        open_part()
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
        if max_file_bytes:
            summary["parts"] = [os.path.basename(p) for p in parts]
        close_part({"run_summary": summary})
    except OSError as exc:
        error = error or str(exc)
    for fd in first_hold:
        os.close(fd)
    result_q.put({"records_written": written, "writer_error": error, "parts": parts, "deleted": deleted})


class McapLogger:
    def __init__(self, path: str | Path, channels: dict, metadata: dict, flush_period_s: float = 0.1,
                 queue_records: int = 20000, max_file_bytes: int = 0, keep_total_bytes: int = 0):
        """max_file_bytes: cut the run's log into parts of about this size (0: one file);
        keep_total_bytes: delete the directory's oldest run logs beyond this total (0: keep all)."""
        self.path = str(path)
        check_log_directory(Path(self.path).parent)
        ctx = mp.get_context("spawn")
        self._q = ctx.Queue(maxsize=queue_records)
        self._result_q = ctx.Queue()
        self._degraded = ctx.Event()
        self._error_text = ctx.Array("c", ERROR_TEXT_BYTES, lock=False)
        self._proc = ctx.Process(target=_writer_main, name="mcap-writer",
                                 args=(self.path, channels, metadata, self._q, self._result_q, flush_period_s,
                                       os.getpid(), self._degraded, self._error_text, int(max_file_bytes),
                                       int(keep_total_bytes)))
        self._proc.start()
        self.dropped = 0
        self.enqueued = 0
        self._finished = None
        self.error = ""

    @property
    def degraded(self) -> bool:
        """True once the writer could not write (disk full...); `error` then says why.  Cheap
        enough to ask once a second from the loop."""
        if self._degraded is None:            # finished: the answer was kept when the IPC was freed
            return self._degraded_at_finish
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
        except (queue.Full, AttributeError):     # AttributeError: after finish() the queue is gone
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
                f"the MCAP writer process exited with code {code}" if code is not None else "writer did not finish"),
                "parts": [self.path], "deleted": []}
        self._proc.join(timeout=timeout_s)
        if self._proc.is_alive():
            self._proc.kill()
        # nobody reads the queue any more: never let the exit wait on its feeder thread (with a dead
        # writer it blocks on a full pipe for ever)
        self._q.cancel_join_thread()
        self._finished = dict(result, records_dropped=self.dropped, path=self.path)
        self._release_ipc(wait_for_feeder=self._proc.exitcode == 0)
        return self._finished

    def _release_ipc(self, wait_for_feeder: bool) -> None:
        """Free the queues' and the event's semaphores now, in this thread, not at some unknown
        later moment.  `sim-hil excavator` warned after some SIGTERMs of '1 leaked semaphore' the
        resource tracker could not find (ENOENT): a semaphore unlinked but never unregistered.
        Two ways lead there, and both are closed by this:
        - freed by the cyclic collector (an owner in a reference cycle), in a collection that
          starts inside another semaphore's call into the tracker (at exit it unregisters them
          one by one): the tracker refuses the re-entrant call after the unlink;
        - freed by the record queue's feeder, a daemon thread that holds two of them until it
          ends: woken at exit, it can unlink one and be frozen by the interpreter's shutdown
          before it unregisters it.
        So the feeder is joined first, and then every reference is dropped."""
        self._degraded_at_finish = self.degraded
        q, self._q = self._q, None
        q.close()
        feeder = getattr(q, "_thread", None)      # mp.Queue's private feeder; None if never started
        if feeder is not None and wait_for_feeder:
            # a writer that finished read the pipe to the end, so the feeder has ended or ends at
            # once; a dead writer's full pipe keeps it blocked, and its two semaphores then live
            # to the exit as before
            feeder.join(timeout=1.0)
        self._result_q.close()
        self._result_q = self._degraded = None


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
        return {"records_written": 0, "writer_error": "", "records_dropped": 0, "path": "", "disabled": True,
                "parts": [], "deleted": []}


def log_budget(logging_cfg: dict) -> tuple[int, int]:
    """(max_file_bytes, keep_total_bytes) from a configuration's logging section."""
    return (int(logging_cfg.get("max_file_mb", 0.0) * 1e6), int(logging_cfg.get("keep_total_mb", 0.0) * 1e6))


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
