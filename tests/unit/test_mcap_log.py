import errno
import os
import signal
import time

from mcap.reader import make_reader

from drivers.mcap_log import McapLogger, json_schema
from drivers.mcap_read import read_mcap

CHANNELS = {"/x": json_schema({"k": "integer", "v": "number"}, "X")}


def test_records_round_trip_through_the_writer_process(tmp_path):
    path = tmp_path / "a.mcap"
    log = McapLogger(path, CHANNELS, {"config": {"resolved": {"a": 1}}}, flush_period_s=0.05)
    for k in range(500):
        log.log_batch([("/x", 1_000_000 * k, {"k": k, "v": k * 0.5})])
    res = log.finish({"note": "done"})
    assert res["records_written"] == 500 and res["records_dropped"] == 0 and not res["writer_error"]
    with open(path, "rb") as f:               # the mcap library's own reader
        msgs = list(make_reader(f).iter_messages())
    assert [m.log_time for _, _, m in msgs] == [1_000_000 * k for k in range(500)]
    contents = read_mcap(str(path))
    assert contents.complete and contents.metadata["run_summary"]["note"] == "done"
    assert contents.metadata["config"]["resolved"] == {"a": 1}


def test_a_full_queue_drops_and_counts_instead_of_blocking(tmp_path):
    log = McapLogger(tmp_path / "b.mcap", CHANNELS, {}, queue_records=100)
    os.kill(log._proc.pid, signal.SIGSTOP)    # a writer that cannot keep up at all
    t0 = time.monotonic()
    try:
        for k in range(2000):
            log.log_batch([("/x", k, {"k": k, "v": 0.0})])
    finally:
        os.kill(log._proc.pid, signal.SIGCONT)
    assert time.monotonic() - t0 < 5.0        # never waited on the writer
    res = log.finish()
    assert res["records_dropped"] > 0
    assert res["records_written"] + res["records_dropped"] == 2000


def test_kill_9_loses_at_most_the_last_flush_period(tmp_path):
    path = tmp_path / "c.mcap"
    log = McapLogger(path, CHANNELS, {}, flush_period_s=0.05)
    for k in range(300):
        log.log_batch([("/x", k, {"k": k, "v": 0.0})])
    time.sleep(0.5)                           # several flush periods pass
    os.kill(log._proc.pid, signal.SIGKILL)
    log._proc.join()
    contents = read_mcap(str(path))
    assert not contents.complete and ("truncated" in contents.warning or "no summary" in contents.warning)
    assert len(contents.topic("/x")) == 300   # everything flushed before the kill is readable


def _rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def test_chunk_indexes_live_on_disk_and_the_file_stays_fully_indexed(tmp_path):
    """One chunk per flush: 4,000 flushes (~7 minutes of production logging) must not grow the
    writer's memory by their indexes (~0.9 kB each when kept as objects: ~3.6 MB), and the
    summary must still index every chunk for a seeking reader."""
    from mcap.writer import Writer

    from drivers.mcap_index_spill import SpilledChunkIndexes, attach
    n_chunks = 4000
    path = tmp_path / "d.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        store = attach(w, str(tmp_path))
        assert isinstance(store, SpilledChunkIndexes)   # the mcap release still has the list we swap
        chans = [w.register_channel(f"/c{i}", "json", w.register_schema(f"s{i}", "jsonschema", b"{}"))
                 for i in range(10)]
        rss0 = _rss_mb(os.getpid())
        for k in range(n_chunks):
            for c in chans:
                w.add_message(c, log_time=k * 1000 + c, publish_time=k * 1000 + c, data=b"{}")
            w.flush()
        growth = _rss_mb(os.getpid()) - rss0
        w.finish()
        store.close()
    assert len(store) == n_chunks
    assert growth < 1.5, f"writer memory grew {growth:.2f} MB over {n_chunks} chunks"
    assert not [p for p in os.listdir(tmp_path) if p != "d.mcap"]    # the spill file was unlinked
    with open(path, "rb") as f:
        reader = make_reader(f)
        idx = reader.get_summary().chunk_indexes
        assert len(idx) == n_chunks
        assert [i.message_start_time for i in idx] == [k * 1000 + chans[0] for k in range(n_chunks)]
        assert all(len(i.message_index_offsets) == 10 for i in idx)
        # a time-range query goes through the chunk indexes
        got = [m.log_time for _, _, m in reader.iter_messages(starting_at=2_000_000, ending_before=2_001_000)]
    assert got == [2_000_000 + c for c in chans]


def test_a_failed_index_write_leaves_whole_records(tmp_path):
    """Disk full while spilling: the half-written record is cut off and the error surfaces."""
    from mcap.data_stream import RecordBuilder
    from mcap.records import ChunkIndex

    from drivers.mcap_index_spill import SpilledChunkIndexes
    store = SpilledChunkIndexes(str(tmp_path))
    rec = ChunkIndex(chunk_length=1, chunk_start_offset=2, compression="zstd", compressed_size=3, message_end_time=4,
                     message_index_length=5, message_index_offsets={1: 6}, message_start_time=7, uncompressed_size=8)
    store.append(rec)
    store.append(rec)
    real = store._file

    class Short:                      # a file that takes 5 bytes and then reports the disk full
        def write(self, data):
            real.write(data[:5])
            return 5

        def __getattr__(self, name):
            return getattr(real, name)
    class Full(Short):                # a file whose write fails as the kernel's does on a full disk
        def write(self, data):
            real.write(data[:3])
            raise OSError(errno.ENOSPC, "No space left on device")
    for broken in (Short(), Full()):
        store._file = broken
        try:
            store.append(rec)
            raise AssertionError("a short or failed write must raise")
        except OSError as exc:
            # the same words as any other write on the full disk: the journal names one cause
            assert exc.errno == errno.ENOSPC and "No space left on device" in str(exc), exc
    store._file = real
    rb = RecordBuilder()
    rec.write(rb)
    one = rb.end()
    assert len(store) == 2 and b"".join(r.data for r in store) == one * 2


def test_fast_add_writes_the_same_bytes_as_the_stock_add_message(tmp_path):
    """drivers/mcap_fast_add.py replaces Writer.add_message on the writer's hot path; the file it
    makes must be byte for byte the stock method's, across chunk boundaries (size and flush)."""
    import random

    from mcap.writer import CompressionType, Writer

    from drivers.mcap_fast_add import fast_adder
    rng = random.Random(7)
    msgs = [(rng.randrange(3), 1_000_000 + k * 1000 + rng.randrange(-5000, 5000), rng.randbytes(rng.randrange(1, 900)))
            for k in range(3000)]

    def write(path, fast):
        with open(path, "wb") as f:
            w = Writer(f, chunk_size=64 * 1024, compression=CompressionType.ZSTD)
            w.start(profile="", library="t")
            ids = [w.register_channel(f"/c{i}", "json", w.register_schema(f"s{i}", "jsonschema", b"{}")) for i in range(3)]
            add = fast_adder(w) if fast else None
            if fast:
                assert add is not None            # the mcap release still has what it needs
            for k, (c, t, data) in enumerate(msgs):
                if fast:
                    add(ids[c], t, data, k)
                else:
                    w.add_message(ids[c], log_time=t, publish_time=t, sequence=k, data=data)
                if k % 250 == 0:
                    w.flush()
            w.finish()
        return path.read_bytes()

    stock, fast = write(tmp_path / "stock.mcap", False), write(tmp_path / "fast.mcap", True)
    assert fast == stock
    with open(tmp_path / "fast.mcap", "rb") as f:
        got = [(m.channel_id, m.log_time, m.data) for _, _, m in make_reader(f).iter_messages(log_time_order=False)]
    assert len(got) == len(msgs)


# A process that owns a logger, logs a run's worth of batches and exits: it must exit, whatever
# became of its writer.  The owner's queue feeds a pipe; with nobody reading it the queue's feeder
# thread blocks on the full pipe, and the interpreter used to wait for that thread at exit for ever
# (a controller that had printed its summary and then hung: found 2026-12-16 with the disk full
# before the first record, where the writer died on the file's metadata).
OWNER = r'''
import json, sys, time
from drivers.mcap_log import McapLogger, json_schema
log = McapLogger(sys.argv[1], {"/x": json_schema({"k": "integer"}, "X")}, {"config": {"a": "b" * 4096}},
                 flush_period_s=0.05)
if sys.argv[2] == "kill":
    log._proc.kill()
    log._proc.join()
t0 = time.monotonic()
degraded_at = None
for k in range(3000):
    log.log_batch([("/x", k, {"k": k, "pad": "p" * 200})])
    if degraded_at is None and log.degraded:
        degraded_at = k
    time.sleep(0.0005)
res = log.finish()
print(json.dumps({"degraded_at": degraded_at, "error": log.error, "res": res, "finish_s": time.monotonic() - t0}))
'''


def _owner(path: str, mode: str) -> dict:
    import json
    import subprocess
    import sys
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    r = subprocess.run([sys.executable, "-c", OWNER, path, mode], capture_output=True, text=True, timeout=60,
                       cwd=root, env=dict(os.environ, PYTHONPATH=root))
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_an_owner_whose_writer_died_says_so_and_still_exits(tmp_path):
    out = _owner(str(tmp_path / "k.mcap"), "kill")
    assert out["degraded_at"] == 0 and "exited with code -9" in out["error"], out
    assert out["res"]["records_written"] == 0 and "exited with code -9" in out["res"]["writer_error"], out


def test_an_owner_on_a_disk_full_from_the_start_says_so_and_still_exits(tmp_path):
    import subprocess
    if os.geteuid() != 0:
        import pytest
        pytest.skip("mounting a small tmpfs needs root")
    d = tmp_path / "full"
    d.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(d)], check=True)
    try:
        with open(d / "filler", "wb") as f:
            try:
                f.write(bytes(128 * 1024))
            except OSError:
                pass
        out = _owner(str(d / "f.mcap"), "run")
    finally:
        subprocess.run(["umount", "-l", str(d)])
    assert out["degraded_at"] is not None and "No space left on device" in out["error"], out
    assert "No space left on device" in out["res"]["writer_error"], out


# The leaked-semaphore warning (`sim-hil excavator`, 2 of ~9 demo runs): multiprocessing's resource
# tracker refuses a re-entrant call, and a semaphore freed by a garbage collection that starts inside
# another semaphore's tracker call (at exit they are unregistered one by one) stays registered after
# its unlink.  So finish() frees every semaphore of the logger itself, while its owner still holds
# it: none is left for a later collection or for the record queue's feeder thread to drop.  The
# owner counts them, then collects only inside the tracker's locked section up to its exit, the
# timing that made the warning.
TRACKER_OWNER = r"""
import gc, sys
from multiprocessing import resource_tracker
from multiprocessing.synchronize import SemLock
from drivers.mcap_log import McapLogger, json_schema
gc.disable()
log = McapLogger(sys.argv[1], {"/x": json_schema({"k": "integer"}, "X")}, {})
print(sum(isinstance(o, SemLock) for o in gc.get_objects()))
for k in range(200):
    log.log_batch([("/x", k, {"k": k})])
print(log.finish()["records_written"], log.degraded)
print(sum(isinstance(o, SemLock) for o in gc.get_objects()))
log.log_batch([("/x", 200, {"k": 200})])      # after finish: counted as dropped, no error
print(log.dropped)
owner_cycle = [log]
owner_cycle.append(owner_cycle)
del log, owner_cycle
alive = resource_tracker.ResourceTracker._check_alive
def collect_then_check(self):
    gc.collect()
    return alive(self)
resource_tracker.ResourceTracker._check_alive = collect_then_check
"""


def test_finish_frees_the_loggers_semaphores_so_the_exit_leaks_none(tmp_path):
    import subprocess
    import sys
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    r = subprocess.run([sys.executable, "-c", TRACKER_OWNER, str(tmp_path / "t.mcap")], capture_output=True,
                       text=True, timeout=60, cwd=root, env=dict(os.environ, PYTHONPATH=root))
    out = r.stdout.split()
    assert r.returncode == 0 and len(out) == 5, (r.stdout, r.stderr[-2000:])
    # a record queue (3), a result queue (3) and an event (5: its lock, its condition's three, its
    # flag) while it runs; none once finished
    assert out == ["11", "200", "False", "0", "1"], (r.stdout, r.stderr[-2000:])
    assert "leaked" not in r.stderr and "resource_tracker" not in r.stderr, r.stderr[-2000:]
