"""Our lean MCAP writer against the mcap library's writer and two independent readers."""

import random

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from mcap_core import check_with_mcap_core

from netrobot.recording.chunked_writer import ChunkedWriter

LIBRARY_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "": CompressionType.NONE,
}


def _write(writer, rng_seed=3):
    rng = random.Random(rng_seed)
    writer.start(profile="netrobot", library="test")
    schema = writer.register_schema("netrobot.X", "jsonschema", b'{"type": "object"}')
    channels = [
        writer.register_channel(f"netrobot/t/k/{i}", "json", schema, {"i": str(i)})
        for i in range(4)
    ]
    raw = writer.register_channel("netrobot/t/raw", "application/octet-stream", 0, {})
    t = 1_700_000_000 * 10**9
    for i in range(3000):
        t += rng.randint(0, 2_000_000)
        cid = raw if i % 97 == 0 else channels[rng.randrange(4)]
        writer.add_message(
            cid, t, b'{"i": %d, "pad": "%s"}' % (i, b"x" * rng.randrange(200)), t - 1000, i
        )
        if i == 1500:
            writer.add_metadata("netrobot.drops", {"count": "3"})
            writer.flush()
    writer.finish()


def _read(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        messages = [
            (
                c.topic,
                c.message_encoding,
                s.name if s else "",
                dict(c.metadata),
                m.log_time,
                m.publish_time,
                m.sequence,
                m.data,
            )
            for s, c, m in reader.iter_messages(log_time_order=True)
        ]
        metadata = [(m.name, m.metadata) for m in reader.iter_metadata()]
    stats = summary.statistics
    return (
        messages,
        metadata,
        (
            stats.message_count,
            stats.message_start_time,
            stats.message_end_time,
            sorted(stats.channel_message_counts.values()),
        ),
    )


@pytest.mark.parametrize(
    ("compression", "background"), [("zstd", True), ("zstd", False), ("lz4", True), ("", False)]
)
def test_same_file_content_as_the_mcap_library_writer(tmp_path, compression, background):
    ours, theirs = tmp_path / "ours.mcap", tmp_path / "theirs.mcap"
    with open(ours, "wb") as f:
        _write(ChunkedWriter(f, chunk_size=16_000, compression=compression, background=background))
    with open(theirs, "wb") as f:
        _write(Writer(f, chunk_size=16_000, compression=LIBRARY_COMPRESSION[compression]))
    assert _read(ours) == _read(theirs)
    [js_ours, js_theirs] = check_with_mcap_core(ours, theirs)
    assert js_ours["ok"], js_ours
    for key in ("messageCount", "statisticsMessageCount", "startTime", "endTime"):
        assert js_ours[key] == js_theirs[key]
    assert [c["count"] for c in js_ours["channels"]] == [c["count"] for c in js_theirs["channels"]]
    [streamed] = check_with_mcap_core(ours, stream=True)
    assert streamed["ok"] and streamed["messageCount"] == 3000


@pytest.mark.parametrize("workers", [1, 2])
def test_chunks_compressed_in_parallel_stay_in_file_order(tmp_path, workers):
    """Hundreds of small chunks through the compression pool (one worker falls behind, so
    chunks switch to the fast level): every message, in order, in both readers."""
    path = tmp_path / f"pool-{workers}.mcap"
    rng = random.Random(workers)
    with open(path, "wb") as f:
        writer = ChunkedWriter(
            f, chunk_size=4_000, compression="zstd", background=True, compress_workers=workers
        )
        writer.start()
        cid = writer.register_channel("netrobot/t/k/0", "json", 0)
        t = 1_700_000_000 * 10**9
        for i in range(20_000):
            t += rng.randint(1, 1000)
            writer.add_message(cid, t, b'{"i": %d, "pad": "%s"}' % (i, b"y" * (i % 50)), t, i)
        writer.finish()
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert len(reader.get_summary().chunk_indexes) > 300
        assert [m.sequence for _, _, m in reader.iter_messages(log_time_order=False)] == list(
            range(20_000)
        )
    [js] = check_with_mcap_core(path)
    assert js["ok"] and js["messageCount"] == 20_000, js
