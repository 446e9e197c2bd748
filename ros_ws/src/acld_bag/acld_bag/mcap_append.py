"""The recorder's per-message path into an MCAP chunk: the same bytes as ``mcap``'s writer, fewer calls.

``mcap.writer.Writer.add_message`` (mcap 1.6) builds a ``Message`` record object, then writes
its six fields through six method calls and two seeks, and keeps the chunk's message index
as a list of tuples that the chunk's close writes two ``struct.pack`` calls per message. At
the recorder's rate (five messages per 5 ms sample in lockstep, many thousands per second)
that is most of the recorder's time. :func:`appender` gives a function that appends one
message to the writer's open chunk with one ``struct.pack`` and one buffer write, keeps the
writer's statistics and the chunk's index exactly as ``add_message`` does, and writes the
index in one ``struct.pack`` when the chunk closes. The file is byte for byte the one
``add_message`` writes (``tests/identification/test_bag_mcap_append.py``).

It reaches into the writer's private state (name-mangled attributes of mcap 1.6); with any
other layout :func:`appender` returns the writer's own ``add_message``, so a different mcap
version is slower, never wrong.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from io import BytesIO
from typing import Any

from mcap._chunk_builder import ChunkBuilder
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode

#: A message record's head: opcode, record length, channel id, sequence, log time, publish time.
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
#: A message record's length without its data, bytes (channel 2, sequence 4, two times 8 each).
_MESSAGE_FIELDS = 22
_MESSAGE = int(Opcode.MESSAGE)

#: Appends one message: (channel id, log time ns, data, publish time ns, sequence).
Append = Callable[[int, int, bytes, int, int], None]


class _MessageIndex:
    """One channel's message index in a chunk (the writer calls ``write`` when the chunk closes):
    ``records`` is flat, log time and offset in turn, packed in one call."""

    __slots__ = ("channel_id", "records")

    def __init__(self, channel_id: int) -> None:
        self.channel_id = channel_id
        self.records: list[int] = []

    def write(self, stream: RecordBuilder) -> None:
        records = self.records
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write(struct.pack(f"<HI{len(records)}Q", self.channel_id, 8 * len(records), *records))
        stream.finish_record()


class _ChunkBuilder(ChunkBuilder):
    """mcap's chunk builder with the message path of :func:`appender` (``add_message`` of a
    ``Message`` record still works, for any caller of the writer's own method)."""

    def append(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int) -> None:
        if self.num_messages == 0:
            self.message_start_time = log_time
            self.message_end_time = log_time
        elif log_time < self.message_start_time:
            self.message_start_time = log_time
        if log_time > self.message_end_time:
            self.message_end_time = log_time
        index = self.message_indices.get(channel_id)
        if index is None:
            index = self.message_indices[channel_id] = _MessageIndex(channel_id)
        buffer: BytesIO = self.record_writer._buffer
        index.records += (log_time, buffer.tell())
        self.num_messages += 1
        buffer.write(
            _MESSAGE_HEAD.pack(
                _MESSAGE, _MESSAGE_FIELDS + len(data), channel_id, sequence, log_time, publish_time
            )
        )
        buffer.write(data)

    def add_message(self, message: Any) -> None:
        self.append(
            message.channel_id, message.log_time, message.data, message.publish_time, message.sequence
        )


def appender(writer: Any) -> Append:
    """The fast message path of ``writer`` (an ``mcap.writer.Writer`` just started, chunked, no
    message written yet), or its own ``add_message`` when its layout is not mcap 1.6's.

    Returns
    -------
    callable (channel_id, log_time, data, publish_time, sequence) -> None
        Appends one message; times in ns.
    """
    names = (
        "_Writer__statistics",
        "_Writer__chunk_builder",
        "_Writer__chunk_size",
        "_Writer__finalize_chunk",
    )
    builder = getattr(writer, "_Writer__chunk_builder", None)
    if (
        not all(hasattr(writer, name) for name in names)
        or type(builder) is not ChunkBuilder
        or builder.num_messages
        or not isinstance(getattr(builder.record_writer, "_buffer", None), BytesIO)
    ):
        return lambda channel_id, log_time, data, publish_time, sequence: writer.add_message(
            channel_id=channel_id, log_time=log_time, data=data, publish_time=publish_time, sequence=sequence
        )
    fast = _ChunkBuilder()
    fast.record_writer = builder.record_writer  # the schemas and channels written so far stay
    writer._Writer__chunk_builder = fast
    statistics = writer._Writer__statistics
    counts = statistics.channel_message_counts
    chunk_size = writer._Writer__chunk_size
    finalize = writer._Writer__finalize_chunk
    append = fast.append

    def add(channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int) -> None:
        # Writer.add_message's statistics, then ChunkBuilder.add_message's record, then its
        # chunk-size check, in that order.
        if statistics.message_count == 0:
            statistics.message_start_time = log_time
        elif log_time < statistics.message_start_time:
            statistics.message_start_time = log_time
        if log_time > statistics.message_end_time:
            statistics.message_end_time = log_time
        counts[channel_id] += 1
        statistics.message_count += 1
        append(channel_id, log_time, data, publish_time, sequence)
        if fast.record_writer._buffer.tell() > chunk_size:
            finalize()

    return add
