"""The chunk reader against the mcap library's reader: order, filters, read-ahead, fallbacks."""

import io
import random
import threading

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer

from netrobot.recording.chunk_reader import iter_messages
from netrobot.recording.chunked_writer import ChunkedWriter

T0 = 1_700_000_000 * 10**9
TOPICS = [f"netrobot/t/k/{i}" for i in range(3)]


def _disjoint_chunks(writer, chunks: int = 40, per_chunk: int = 25, seed: int = 1) -> None:
    """Chunks whose time ranges do not overlap, messages shuffled within each chunk."""
    rng = random.Random(seed)
    writer.start(profile="netrobot", library="test")
    schema = writer.register_schema("netrobot.X", "jsonschema", b'{"type": "object"}')
    channels = [writer.register_channel(t, "json", schema, {}) for t in TOPICS]
    seq = 0
    for c in range(chunks):
        times = rng.sample(range(T0 + c * 10**6, T0 + (c + 1) * 10**6), per_chunk)
        for t in times:  # out of log-time order inside the chunk
            cid = channels[rng.randrange(len(channels))]
            writer.add_message(cid, t, b'{"seq": %d}' % seq, t - 5, seq)
            seq += 1
        if isinstance(writer, ChunkedWriter):
            writer.flush()  # closes the chunk
    writer.finish()


def _ours(data: bytes, **kwargs) -> list[tuple]:
    return [
        (m.channel.topic, m.log_ns, m.publish_ns, m.sequence, m.data)
        for m in iter_messages(io.BytesIO(data), **kwargs)
    ]


def _library(data: bytes, topics=None, start=None, end=None) -> list[tuple]:
    reader = make_reader(io.BytesIO(data))
    return [
        (c.topic, m.log_time, m.publish_time, m.sequence, m.data)
        for _, c, m in reader.iter_messages(
            topics=topics, starting_at=start, ending_before=end, log_time_order=True
        )
    ]


@pytest.fixture(scope="module")
def recording() -> bytes:
    stream = io.BytesIO()
    _disjoint_chunks(ChunkedWriter(stream, compression="zstd"))
    return stream.getvalue()


def test_index_ordered_chunks_read_like_the_library(recording):
    ours = _ours(recording, read_ahead_bytes=1)  # read ahead one chunk at a time
    assert len(ours) == 40 * 25
    assert ours == _library(recording)
    assert [t for _, t, *_ in ours] == sorted(t for _, t, *_ in ours)


def test_time_and_topic_filters(recording):
    start, end = T0 + 7 * 10**6 + 500_000, T0 + 31 * 10**6 + 123
    kept = {TOPICS[0], TOPICS[2]}
    ours = _ours(recording, start_ns=start, end_ns=end, keep_topic=kept.__contains__)
    assert ours == _library(recording, topics=sorted(kept), start=start, end=end)
    assert ours and all(start <= t < end and topic in kept for topic, t, *_ in ours)


def test_chunks_without_message_index_are_parsed_whole():
    stream = io.BytesIO()
    writer = Writer(
        stream, chunk_size=600, compression=CompressionType.LZ4, index_types=IndexType.CHUNK
    )
    _disjoint_chunks(writer, chunks=1, per_chunk=300)  # the library closes chunks by size
    data = stream.getvalue()
    summary = make_reader(io.BytesIO(data)).get_summary()
    assert len(summary.chunk_indexes) > 10
    assert all(not c.message_index_offsets for c in summary.chunk_indexes)
    assert _ours(data) == _library(data)


def test_overlapping_chunks_fall_back_to_the_library_order():
    stream = io.BytesIO()
    writer = ChunkedWriter(stream, compression="")
    writer.start()
    cid = writer.register_channel("netrobot/t/k/0", "json", 0)
    for t in (5, 1, 9):  # chunk [1, 9]
        writer.add_message(cid, T0 + t, b"a", T0, t)
    writer.flush()
    for t in (3, 7):  # chunk [3, 7] overlaps it
        writer.add_message(cid, T0 + t, b"b", T0, t)
    writer.finish()
    data = stream.getvalue()
    assert [m[1] - T0 for m in _ours(data)] == [1, 3, 5, 7, 9]


def test_equal_log_times_keep_file_order():
    stream = io.BytesIO()
    writer = ChunkedWriter(stream, compression="zstd")
    writer.start()
    channels = [writer.register_channel(t, "json", 0) for t in TOPICS]
    for i in range(30):
        writer.add_message(channels[i % 3], T0 + (i // 10), b"%d" % i, T0, i)
    writer.finish()
    assert [m[3] for m in _ours(stream.getvalue())] == list(range(30))


def test_a_consumer_that_stops_early_leaves_no_read_ahead_thread(recording):
    messages = iter_messages(io.BytesIO(recording))
    assert next(messages) is not None
    assert any(t.name.startswith("mcap-read-ahead") for t in threading.enumerate())
    messages.close()
    assert not any(t.name.startswith("mcap-read-ahead") for t in threading.enumerate())
