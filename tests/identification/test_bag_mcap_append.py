"""The recorder's fast MCAP message path writes the file mcap's own ``add_message`` writes, byte
for byte: several chunks, channels declared between messages, log times out of order."""

from __future__ import annotations

import io

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from acld_bag import mcap_append


def _session(fast: bool, seed: int = 3) -> bytes:
    rng = np.random.default_rng(seed)
    stream = io.BytesIO()
    writer = Writer(stream, chunk_size=4096, compression=CompressionType.ZSTD)
    writer.start(profile="ros2", library="test")
    add = mcap_append.appender(writer) if fast else None
    if fast:  # the fast path is the one taken with the pinned mcap, not the fallback
        assert type(writer._Writer__chunk_builder) is mcap_append._ChunkBuilder
    schema = writer.register_schema(name="pkg/msg/T", encoding="ros2msg", data=b"float64 x")
    channels = [writer.register_channel(topic="/a", message_encoding="cdr", schema_id=schema)]
    log_time = 1_000_000_000
    for sequence in range(3000):
        if sequence in (700, 1900):  # a channel declared mid-chunk
            channels.append(
                writer.register_channel(topic=f"/t{sequence}", message_encoding="cdr", schema_id=schema)
            )
        channel = channels[int(rng.integers(len(channels)))]
        log_time += int(rng.integers(-2_000_000, 5_000_000))  # now and then earlier than the last
        data = rng.bytes(int(rng.integers(0, 120)))
        publish_time = log_time - int(rng.integers(0, 1000))
        if add is None:
            writer.add_message(
                channel_id=channel, log_time=log_time, data=data, publish_time=publish_time, sequence=sequence
            )
        else:
            add(channel, log_time, data, publish_time, sequence)
    writer.finish()
    return stream.getvalue()


def test_fast_path_writes_the_bytes_of_add_message():
    fast, reference = _session(fast=True), _session(fast=False)
    assert fast == reference
    summary = make_reader(io.BytesIO(fast)).get_summary()
    assert summary.statistics.message_count == 3000
    assert len(summary.chunk_indexes) > 10  # the chunk-size rule closed many chunks


def test_writer_of_another_layout_gets_its_own_add_message():
    class Other:
        def __init__(self) -> None:
            self.calls: list[dict] = []

        def add_message(self, **fields) -> None:
            self.calls.append(fields)

    other = Other()
    mcap_append.appender(other)(2, 10, b"x", 9, 4)
    assert other.calls == [dict(channel_id=2, log_time=10, data=b"x", publish_time=9, sequence=4)]
