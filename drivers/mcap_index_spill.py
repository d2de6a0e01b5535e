"""Chunk indexes kept on disk instead of in the writer's memory.

The mcap `Writer` keeps one `ChunkIndex` object per chunk until `finish()` writes the summary.
Our logs flush (= close a chunk) every 100 ms so a kill -9 loses little, which makes 36,000
chunks an hour and ~0.9 kB of Python objects each: the writer process grew ~31 MB/h in the
soak.  This store serialises each index the moment the writer appends it to an unlinked
temporary file beside the log, and hands the raw records back when the summary is written,
so the file is indexed exactly as before while the writer's memory stays flat.

It replaces the Writer's private list (`_Writer__chunk_indices`, mcap 1.x: the writer only
appends to it and iterates it in `finish()`).  If a future mcap release renames that list,
`attach()` returns None and the writer keeps its own in-memory list: correct files, the old
memory growth.
"""
from __future__ import annotations

import errno
import os
import tempfile

from mcap.data_stream import RecordBuilder

_ATTR = "_Writer__chunk_indices"
_READ_BLOCK = 1 << 20


class _RawRecords:
    """Already-serialised summary records; `write()` is what the Writer calls on an index."""
    __slots__ = ("data",)

    def __init__(self, data: bytes):
        self.data = data

    def write(self, builder: RecordBuilder) -> None:
        builder.write(self.data)


class SpilledChunkIndexes:
    def __init__(self, directory: str):
        # unlinked at once: nothing is left behind whatever way the process ends.  Unbuffered,
        # so a failed write (disk full) is seen at once and cut back to whole records
        self._file = tempfile.TemporaryFile(dir=directory, prefix=".mcap-chunk-index-", buffering=0)
        self._count = 0
        self._good_bytes = 0

    def append(self, index) -> None:
        rb = RecordBuilder()
        index.write(rb)
        data = rb.end()
        failure = None
        try:
            n = self._file.write(data)
        except OSError as exc:
            n, failure = -1, exc
        if n != len(data):
            # the summary must never hold half a record: drop this one and report the error
            # to the writer's flush(), which degrades the log.  The error is the kernel's own
            # (a short write is the disk filling up, reported as such), so the journal and the
            # summary name the cause the same way whichever write meets the full disk first
            self._file.truncate(self._good_bytes)
            self._file.seek(self._good_bytes)
            if failure is not None:
                raise failure
            raise OSError(errno.ENOSPC, f"{os.strerror(errno.ENOSPC)} (chunk index: {n} of {len(data)} bytes written)")
        self._good_bytes += n
        self._count += 1

    def __len__(self) -> int:
        return self._count

    def __iter__(self):
        """The records in append order, in blocks (records are contiguous, so a block boundary
        inside a record is harmless: the summary is their concatenation)."""
        left = self._good_bytes
        self._file.seek(0)
        while left > 0:
            block = self._file.read(min(_READ_BLOCK, left))
            if not block:
                break
            left -= len(block)
            yield _RawRecords(block)
        self._file.seek(self._good_bytes)

    def close(self) -> None:
        self._file.close()


def attach(writer, directory: str) -> SpilledChunkIndexes | None:
    """Swap the writer's chunk-index list for a spill file; None if this mcap has no such list."""
    current = getattr(writer, _ATTR, None)
    if not isinstance(current, list) or current:
        return None
    try:
        store = SpilledChunkIndexes(directory)
    except OSError:
        return None
    setattr(writer, _ATTR, store)
    return store
