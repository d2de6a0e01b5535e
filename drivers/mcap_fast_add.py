"""`Writer.add_message` in one struct.pack: the MCAP writer's per-record cost, halved.

The mcap library's add_message builds a `Message` dataclass, writes it field by field (six
`struct.pack` calls and a seek back to patch the length) and updates the statistics and the
chunk's message index.  At the production log rate that was ~60 % of the writer process's time
and kept it near 100,000 records/s.  `fast_adder(writer)` returns a function that does the same
bookkeeping on the writer's own objects and writes the identical record bytes in one go;
`tests/unit/test_mcap_log.py` holds it to byte-identical files against the stock method.

It reaches into mcap 1.x private state (`_Writer__statistics`, `_Writer__chunk_builder`, the
chunk's RecordBuilder buffer).  If those are not there (another release), `fast_adder` returns
None and the caller uses `writer.add_message`: correct, only slower.
"""
from __future__ import annotations

import struct

from mcap.records import MessageIndex

_MESSAGE_OPCODE = 0x05
_HEADER = struct.Struct("<BQHIQQ")      # opcode, record length, channel, sequence, log, publish time
_FIXED = 2 + 4 + 8 + 8                  # the record's fields before the data


def fast_adder(writer):
    """add(channel_id, log_time_ns, data, sequence) with publish_time = log_time, or None."""
    try:
        stats = writer._Writer__statistics
        chunk = writer._Writer__chunk_builder
        finalize = writer._Writer__maybe_finalize_chunk
        chunk_size = writer._Writer__chunk_size
        chunk.record_writer._buffer.tell()
        counts = stats.channel_message_counts
        stats.message_count, chunk.num_messages, chunk.message_indices   # noqa: B018 - presence check
    except AttributeError:
        return None
    if chunk is None:
        return None
    pack = _HEADER.pack
    indices = chunk.message_indices

    def add(channel_id: int, log_time: int, data: bytes, sequence: int) -> None:
        # file statistics, as Writer.add_message keeps them
        if stats.message_count == 0:
            stats.message_start_time = log_time
        elif log_time < stats.message_start_time:
            stats.message_start_time = log_time
        if log_time > stats.message_end_time:
            stats.message_end_time = log_time
        counts[channel_id] += 1
        stats.message_count += 1
        # the chunk: time range, message index entry (offset before the record), the record
        if chunk.num_messages == 0:
            chunk.message_start_time = log_time
        elif log_time < chunk.message_start_time:
            chunk.message_start_time = log_time
        if log_time > chunk.message_end_time:
            chunk.message_end_time = log_time
        buf = chunk.record_writer._buffer       # a new BytesIO after each chunk: look it up each time
        index = indices.get(channel_id)
        if index is None:
            index = indices[channel_id] = MessageIndex(channel_id=channel_id, records=[])
        index.records.append((log_time, buf.tell()))
        chunk.num_messages += 1
        buf.write(pack(_MESSAGE_OPCODE, _FIXED + len(data), channel_id, sequence, log_time, log_time))
        buf.write(data)
        if buf.tell() > chunk_size:
            finalize()

    return add
