"""Damaged recordings: every CRC is checked, damage is named or skipped with a warning (never
served as if good), recover salvages around damaged chunks, and no reader ends in a traceback.

The mutation test is bench/corruption.py at a few dozen mutants instead of 300."""

from __future__ import annotations

import importlib.util
import io
import random
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

from netrobot.recording.chunk_reader import iter_messages
from netrobot.recording.integrity import DamageError
from netrobot.recording.recover import RECOVER_META, recover

BENCH = Path(__file__).resolve().parents[1] / "bench" / "corruption.py"


def _bench():
    spec = importlib.util.spec_from_file_location("corruption_bench", BENCH)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


corruption = _bench()


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    """One simulated interaction, rewritten in 16 KiB chunks (about 40 of them)."""
    [path] = corruption.make_recordings(tmp_path_factory.mktemp("rec"), 1, (1,))
    return path


def _messages(data: bytes, **kwargs) -> list[tuple]:
    return [(m.channel.topic, m.log_ns, m.publish_ns, m.sequence, m.data)
            for m in iter_messages(io.BytesIO(data), **kwargs)]


def _middle_chunk(data: bytes):
    chunks = sorted(make_reader(io.BytesIO(data)).get_summary().chunk_indexes,
                    key=lambda c: c.chunk_start_offset)
    return chunks[len(chunks) // 2]


def test_a_flipped_bit_in_a_chunk_is_named_or_skipped_never_served(recording):
    data = recording.read_bytes()
    chunk = _middle_chunk(data)
    damaged = bytearray(data)
    damaged[chunk.chunk_start_offset + chunk.chunk_length - 100] ^= 0x10  # compressed bytes
    with pytest.raises(DamageError) as raised:
        _messages(bytes(damaged))
    damage = raised.value.damage
    assert (damage.part, damage.offset) == ("chunk", chunk.chunk_start_offset)
    assert (damage.start_ns, damage.end_ns) == (chunk.message_start_time, chunk.message_end_time)
    skipped = []
    got = _messages(bytes(damaged), on_damage=skipped.append)
    assert skipped == [damage]
    whole = _messages(data)
    lost = [m for m in whole if chunk.message_start_time <= m[1] <= chunk.message_end_time]
    assert len(lost) >= damage.messages > 0
    assert set(got) < set(whole) and len(got) == len(whole) - damage.messages


def test_a_damaged_message_index_costs_a_parse_not_wrong_messages(recording):
    data = recording.read_bytes()
    chunk = _middle_chunk(data)
    damaged = bytearray(data)
    first_entry = chunk.chunk_start_offset + chunk.chunk_length + 15  # after the record head
    damaged[first_entry + 8] ^= 0x04  # the first entry's offset into the chunk
    assert _messages(bytes(damaged)) == _messages(data)


def test_a_damaged_summary_is_refused_or_read_around(recording):
    """Its indexes cannot be believed: an error, or (skipping) a record-by-record read."""
    original = recording.read_bytes()
    data = bytearray(original)
    data[-60] ^= 0x01  # inside the summary section
    with pytest.raises(DamageError, match="summary CRC mismatch"):
        _messages(bytes(data))
    skipped = []
    assert _messages(bytes(data), on_damage=skipped.append) == _messages(original)
    assert skipped[0].part == "summary"


def test_a_cut_file_read_with_skipping_is_a_prefix(recording):
    original = recording.read_bytes()
    skipped = []
    got = _messages(original[: len(original) * 2 // 3], on_damage=skipped.append)
    whole = _messages(original)
    assert got and got == whole[: len(got)]
    assert [d.part for d in skipped] == ["summary", "records"]


def test_recover_keeps_every_chunk_around_a_damaged_one(recording, tmp_path):
    data = recording.read_bytes()
    chunk = _middle_chunk(data)
    damaged = bytearray(data)
    start = chunk.chunk_start_offset
    damaged[start + 1 : start + 9] = b"\xff" * 8  # its record length: framing broken
    src = tmp_path / "damaged.mcap"
    src.write_bytes(bytes(damaged))
    report = recover(src, tmp_path / "fixed.mcap")
    whole = _messages(data)
    others = {m for span, rows in corruption.original_messages(data).items()
              if span[0] != start for m in rows}
    fixed = (tmp_path / "fixed.mcap").read_bytes()
    kept = set(_messages(fixed))
    assert others <= kept <= set(whole) and len(kept) == report.messages
    assert report.messages_lost == len(whole) - len(kept) > 0
    assert [d.part for d in report.lost] == ["records"]
    [meta] = [m for m in make_reader(io.BytesIO(fixed)).iter_metadata()
              if m.name == RECOVER_META]
    assert meta.metadata["messages_lost"] == str(report.messages_lost)
    assert "damaged records at byte" in meta.metadata["lost"]


def test_commands_say_one_line_or_warn(recording, tmp_path):
    data = bytearray(recording.read_bytes())
    chunk = _middle_chunk(bytes(data))
    data[chunk.chunk_start_offset + chunk.chunk_length - 100] ^= 0x10
    path = tmp_path / "damaged.mcap"
    path.write_bytes(bytes(data))
    code, out, err = corruption.invoke(["cat", str(path)])
    assert code == 2
    [line] = err.splitlines()
    assert line.startswith(f"error: {path}: damaged chunk at byte {chunk.chunk_start_offset}, "
                           "log time ")
    assert "--skip-damaged" in line and "netrobot recover" in line
    code, out, err = corruption.invoke(["cat", "--skip-damaged", str(path)])
    assert code == 0 and out
    warning, total = err.splitlines()
    assert warning.startswith(f"warning: {path}: skipped damaged chunk at byte ")
    assert total.startswith("warning: skipped 1 damaged chunk: ") and " messages lost" in total


def test_mutated_recordings_never_traceback_nor_differ_silently(recording, tmp_path):
    """Eight mutants of each kind through info, cat, recover and cat --skip-damaged; one of
    each kind through train."""
    data = recording.read_bytes()
    spans = corruption.chunk_spans(data)
    by_chunk = corruption.original_messages(data)
    rng = random.Random(22)
    commands = ["info", "cat", "recover", "cat --skip-damaged", "train"]
    expected = {}
    for command in commands:
        code, out, err = corruption.invoke(corruption.command_args(command, recording,
                                                                   tmp_path / "orig"))
        assert code == 0, err
        expected[command] = corruption._comparable(command, out, err, recording.parent)
    outcomes = []
    for i in range(32):
        kind = corruption.KINDS[i % 4]
        mutant = corruption.mutate(data, kind, rng, spans)
        here = tmp_path / f"m{i}"
        here.mkdir()
        target = here / recording.name
        target.write_bytes(mutant.data)
        for command in commands if i < 4 else commands[:-1]:
            scratch = here / command.replace(" ", "_")
            scratch.mkdir()
            code, out, err = corruption.invoke(corruption.command_args(command, target, scratch))
            if command == "recover":
                category, opens = corruption.classify_recover(
                    code, out, err, scratch / "fixed.mcap", mutant, by_chunk)
                assert opens or category in ("clean_error",), (i, kind, out)
            else:
                category = corruption.classify(command, code, out, err, expected[command], here)
            outcomes.append((i, kind, command, category, err[-400:]))
    bad = [o for o in outcomes if o[3] in ("traceback", "silently_different", "lost_intact")]
    assert not bad
    recovered = [o[3] for o in outcomes if o[2] == "recover"]
    assert set(recovered) <= {"success", "warned"}, recovered
    assert {o[3] for o in outcomes if o[2] == "cat"} <= {"success", "clean_error"}
