"""Corruption benchmark (issue 22): damaged copies of recordings through every reader.

Two recordings are simulated (``netrobot simulate``, seeds 1 and 2) and rewritten with 16 KiB
chunks (what a live recorder flushing every half second writes at a quiet shop's rate), into
``--workdir`` (kept, so a second run, of another checkout, reads the very same bytes).
``--mutants`` seeded mutated copies are made of them, a quarter of each kind:

- ``bitflip``: 1 to 8 random bits flipped anywhere in the file;
- ``truncate``: cut at a random offset;
- ``zero``: one to three 4 KiB-aligned 4 KiB blocks zeroed (a lost disk sector);
- ``swap``: two chunk records exchanged (a broken copy or defragmenter).

Each mutant is given to ``info --json``, ``cat``, ``recover`` and ``train`` (in this process,
through the same entry point as the ``netrobot`` program, so a traceback is an exception
escaping it), and to ``cat --skip-damaged``. Each run is one of:

- ``success``: exit 0 and the same output as the original file gives;
- ``clean_error``: a non-zero exit with one ``error:`` line;
- ``traceback``: an exception escaped;
- ``silently_different``: exit 0, output unlike the original's, and no warning;
- ``warned``: exit 0, output unlike the original's, with a warning saying what was skipped.

For ``recover``, the output is read back: ``success`` when it holds every original message,
``warned`` when it lacks only messages of damaged chunks and its line says what was lost,
``lost_intact`` when it lacks a message of an undamaged chunk (by key, log and publish time,
sequence and payload), ``silently_different`` when it holds a message the original does
not, or lost messages without saying so.
``recovered_open`` counts recovered files that ``info`` then reads.

Baseline, same run: the same mutants read by the ``mcap`` library's own reader with CRC
checks on (``make_reader(validate_crcs=True).iter_messages``): ``error``, ``success`` or
``silently_different``.

``--src DIR`` runs another checkout's ``netrobot`` (its ``src``; ``cat --skip-damaged`` left
out) on the same files: the "before" table of the closing note comes from ``--src`` pointing
at the commit before issue 22 (``git archive afd4e33 src sites scenarios | tar -x -C
/tmp/before``, then ``--src /tmp/before/src``). The last stdout line is one JSON object;
progress goes to stderr.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import io
import json
import logging
import os
import random
import re
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

KINDS = ("bitflip", "truncate", "zero", "swap")
CATEGORIES = ("success", "clean_error", "traceback", "silently_different", "warned",
              "lost_intact")
COMMANDS = ("info", "cat", "recover", "train", "cat --skip-damaged")
BLOCK = 4096
CHUNK_BYTES = 16 << 10
_VOLATILE = re.compile(r"version [0-9a-f]+; |; [0-9.]+ s$")


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


# -- the recordings ---------------------------------------------------------------------------
def rechunk(src: Path, dst: Path, chunk_bytes: int = CHUNK_BYTES) -> None:
    """``src`` rewritten by netrobot's chunk writer with small chunks, metadata kept."""
    from mcap.reader import make_reader

    from netrobot.recording.chunked_writer import ChunkedWriter

    with open(src, "rb") as f, open(dst, "wb") as out:
        reader = make_reader(f)
        summary = reader.get_summary()
        header = reader.get_header()
        writer = ChunkedWriter(out, chunk_size=chunk_bytes)
        writer.start(header.profile, header.library)
        for record in reader.iter_metadata():
            writer.add_metadata(record.name, dict(record.metadata))
        schemas = {i: writer.register_schema(s.name, s.encoding, s.data)
                   for i, s in summary.schemas.items()}
        channels = {i: writer.register_channel(c.topic, c.message_encoding,
                                               schemas.get(c.schema_id, 0), c.metadata)
                    for i, c in summary.channels.items()}
        for _, channel, message in reader.iter_messages(log_time_order=True):
            writer.add_message(channels[channel.id], message.log_time, message.data,
                               message.publish_time, message.sequence)
        writer.finish()


def make_recordings(workdir: Path, interactions: int, seeds: tuple[int, ...]) -> list[Path]:
    out = []
    for seed in seeds:
        path = workdir / f"recording-{seed}.mcap"
        if not path.exists():
            raw = workdir / f"simulated-{seed}.mcap"
            raw.unlink(missing_ok=True)
            code, _, err = invoke(["simulate", "-n", str(interactions), "--seed", str(seed),
                                   "-o", str(raw)])
            if code != 0:
                raise SystemExit(f"simulate failed: {err}")
            rechunk(raw, path)
            raw.unlink()
        out.append(path)
    return out


# -- mutations --------------------------------------------------------------------------------
@dataclass(frozen=True)
class Mutant:
    kind: str
    data: bytes
    damaged: tuple[tuple[int, int], ...]
    """Byte ranges of the original that the mutation changed (a swap moves, not damages)."""


def chunk_spans(data: bytes) -> list[tuple[int, int]]:
    """(start, end) of every chunk record, from the file's chunk index."""
    from mcap.reader import make_reader

    summary = make_reader(io.BytesIO(data)).get_summary()
    return sorted((c.chunk_start_offset, c.chunk_start_offset + c.chunk_length)
                  for c in summary.chunk_indexes)


def mutate(data: bytes, kind: str, rng: random.Random, spans: list[tuple[int, int]]) -> Mutant:
    size = len(data)
    if kind == "bitflip":
        out = bytearray(data)
        offsets = sorted(rng.randrange(size) for _ in range(rng.randint(1, 8)))
        for offset in offsets:
            out[offset] ^= 1 << rng.randrange(8)
        return Mutant(kind, bytes(out), tuple((o, o + 1) for o in offsets))
    if kind == "truncate":
        cut = rng.randrange(8, size)
        return Mutant(kind, data[:cut], ((cut, size),))
    if kind == "zero":
        out = bytearray(data)
        blocks = sorted(rng.sample(range(size // BLOCK + 1), rng.randint(1, 3)))
        ranges = []
        for b in blocks:
            start, end = b * BLOCK, min(size, (b + 1) * BLOCK)
            out[start:end] = bytes(end - start)
            ranges.append((start, end))
        return Mutant(kind, bytes(out), tuple(ranges))
    if kind == "swap":
        (a0, a1), (b0, b1) = sorted(rng.sample(spans, 2))
        return Mutant(kind, data[:a0] + data[b0:b1] + data[a1:b0] + data[a0:a1] + data[b1:], ())
    raise ValueError(kind)


def original_messages(data: bytes) -> dict[tuple[int, int], list[tuple]]:
    """Every message of each chunk (by span), as (topic, log, publish, seq, payload)."""
    from mcap.records import Channel, Chunk, Message
    from mcap.stream_reader import StreamReader, breakup_chunk

    out: dict[tuple[int, int], list[tuple]] = {}
    channels: dict[int, str] = {}
    spans = chunk_spans(data)
    stream = StreamReader(io.BytesIO(data), emit_chunks=True)

    position = iter(spans)
    for record in stream.records:
        if isinstance(record, Chunk):
            span = next(position)
            rows = []
            for inner in breakup_chunk(record):
                if isinstance(inner, Channel):
                    channels[inner.id] = inner.topic
                elif isinstance(inner, Message):
                    rows.append((channels[inner.channel_id], inner.log_time, inner.publish_time,
                                 inner.sequence, bytes(inner.data)))
            out[span] = rows
    return out


# -- running commands -------------------------------------------------------------------------
def invoke(args: list[str]) -> tuple[int | str, str, str]:
    """Run ``netrobot ARGS`` in this process: (exit code or "traceback", stdout, stderr)."""
    from netrobot.cli import cli, run

    out, err = io.TextIOWrapper(io.BytesIO(), write_through=True), io.StringIO()
    code: int | str = 0
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            run(cli, args=args, prog_name="netrobot")
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        except BaseException:
            import traceback

            err.write(traceback.format_exc())
            code = "traceback"
    out.flush()
    return code, out.buffer.getvalue().decode(errors="replace"), err.getvalue()


def command_args(command: str, path: Path, scratch: Path) -> list[str]:
    if command == "info":
        return ["info", "--json", str(path)]
    if command == "cat":
        return ["cat", str(path)]
    if command == "cat --skip-damaged":
        return ["cat", "--skip-damaged", str(path)]
    if command == "train":
        return ["train", str(path), "-o", str(scratch / "model"), "--no-progress"]
    if command == "recover":
        return ["recover", str(path), "-o", str(scratch / "fixed.mcap")]
    raise ValueError(command)


def _comparable(command: str, stdout: str, stderr: str, where: Path) -> str:
    """What of a run's output must equal the original's (its directory's name left out)."""
    if command == "train":
        lines = [line for line in stderr.splitlines() if " rows, " in line]
        return _VOLATILE.sub("", lines[-1]) if lines else ""
    return stdout.replace(str(where), "<dir>")


def classify(command: str, code: int | str, stdout: str, stderr: str, expected: str,
             where: Path) -> str:
    if code == "traceback" or "Traceback (most recent call last)" in stderr:
        return "traceback"
    if code != 0:
        lines = stderr.strip().splitlines()
        return "clean_error" if lines and lines[-1].startswith("error: ") else "traceback"
    if _comparable(command, stdout, stderr, where) == expected:
        return "success"
    return "warned" if "warning:" in stderr else "silently_different"


def recovered_messages(path: Path) -> list[tuple] | None:
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            return [(c.topic, m.log_time, m.publish_time, m.sequence, bytes(m.data))
                    for _, c, m in make_reader(f).iter_messages(log_time_order=False)]
    except Exception:
        return None


def classify_recover(code, stdout, stderr, fixed: Path, mutant: Mutant,
                     by_chunk: dict[tuple[int, int], list[tuple]]) -> tuple[str, bool]:
    """(category, whether the recovered file opens with ``info``)."""
    plain = classify("recover", code, stdout, stderr, "", fixed.parent)
    if plain in ("traceback", "clean_error"):
        return plain, False
    got = recovered_messages(fixed)
    if got is None:
        return "silently_different", False
    opens = invoke(["info", str(fixed)])[0] == 0
    everything = {m for rows in by_chunk.values() for m in rows}
    kept = set(got)
    intact = {m for span, rows in by_chunk.items()
              if not any(a < span[1] and span[0] < b for a, b in mutant.damaged) for m in rows}
    said_lost = (" lost " in stdout and "nothing lost" not in stdout) or (
        "stopped at: " in stdout and "stopped at: end of file" not in stdout)  # before issue 22
    if kept - everything:
        return "silently_different", opens
    if intact - kept:
        return "lost_intact", opens
    if kept == everything:
        return "success", opens
    return ("warned" if said_lost else "silently_different"), opens


def library_baseline(data: bytes, expected: list[tuple]) -> str:
    from mcap.reader import make_reader

    try:
        got = [(c.topic, m.log_time, m.publish_time, m.sequence, bytes(m.data))
               for _, c, m in make_reader(io.BytesIO(data), validate_crcs=True)
               .iter_messages(log_time_order=True)]
    except Exception:
        return "error"
    return "success" if got == expected else "silently_different"


# -- the run ----------------------------------------------------------------------------------
def run(args: argparse.Namespace) -> dict:
    if args.src:
        sys.path.insert(0, str(Path(args.src).resolve()))
    logging.basicConfig(level=logging.ERROR, stream=sys.__stderr__)
    import netrobot

    log(f"netrobot from {Path(netrobot.__file__).parent}")
    workdir = Path(args.workdir or tempfile.mkdtemp(prefix="netrobot-corruption-"))
    workdir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    recordings = make_recordings(workdir, args.interactions, (1, 2))
    commands = [c for c in COMMANDS if not (args.no_train and c == "train")
                and not (args.src and c == "cat --skip-damaged")]  # older: no such flag
    tables = {c: collections.Counter() for c in commands}
    per_kind = {k: {c: collections.Counter() for c in commands} for k in KINDS}
    baseline = collections.Counter()
    recovered_open = 0
    originals = []
    for path in recordings:
        data = path.read_bytes()
        here = Path(tempfile.mkdtemp(dir=workdir))
        copy = here / path.name
        copy.write_bytes(data)
        expected = {}
        for c in commands:
            code, out, err = invoke(command_args(c, copy, Path(tempfile.mkdtemp(dir=here))))
            if code != 0:
                raise SystemExit(f"{c} fails on the original {path}: {err}")
            expected[c] = _comparable(c, out, err, here)
        shutil.rmtree(here)
        by_chunk = original_messages(data)
        in_order = [m for rows in by_chunk.values() for m in rows]
        in_order.sort(key=lambda m: m[1])
        originals.append((path, data, chunk_spans(data), expected, by_chunk,
                          library_baseline(data, in_order)))
    log(f"{len(recordings)} recordings ({', '.join(str(len(o[1])) for o in originals)} bytes, "
        f"{', '.join(str(len(o[2])) for o in originals)} chunks); "
        f"{args.mutants} mutants")
    rng = random.Random(args.seed)
    for i in range(args.mutants):
        kind = KINDS[i % len(KINDS)]
        path, data, spans, expected, by_chunk, _ = originals[(i // len(KINDS)) % len(originals)]
        mutant = mutate(data, kind, rng, spans)
        here = Path(tempfile.mkdtemp(dir=workdir))
        target = here / path.name  # the original's name: outputs that name it compare equal
        target.write_bytes(mutant.data)
        in_order = sorted((m for rows in by_chunk.values() for m in rows), key=lambda m: m[1])
        baseline[library_baseline(mutant.data, in_order)] += 1
        for c in commands:
            scratch = Path(tempfile.mkdtemp(dir=here))
            code, out, err = invoke(command_args(c, target, scratch))
            if c == "recover":
                category, opens = classify_recover(code, out, err, scratch / "fixed.mcap",
                                                   mutant, by_chunk)
                recovered_open += opens
            else:
                category = classify(c, code, out, err, expected[c], here)
            tables[c][category] += 1
            per_kind[kind][c][category] += 1
            if category in ("traceback", "silently_different") and args.verbose:
                log(f"mutant {i} ({kind}) {c}: {category}: {err.strip()[-300:]}")
        shutil.rmtree(here)
        if (i + 1) % 20 == 0:
            log(f"{i + 1} mutants: " + "; ".join(
                f"{c} {dict(tables[c])}" for c in commands))
    result = {
        "mutants": args.mutants,
        "recordings": len(recordings),
        "kinds": list(KINDS),
        "netrobot": str(Path(netrobot.__file__).parent),
        "commands": {c: {k: tables[c][k] for k in CATEGORIES} for c in commands},
        "by_kind": {k: {c: {x: n for x, n in per_kind[k][c].items()} for c in commands}
                    for k in KINDS},
        "recovered_open": recovered_open,
        "tracebacks": sum(tables[c]["traceback"] for c in commands),
        "silently_different": sum(tables[c]["silently_different"] for c in commands),
        "baseline_mcap_reader": {k: baseline[k] for k in ("success", "error",
                                                          "silently_different")},
        "seconds": round(time.perf_counter() - t0, 1),
        "loadavg_1m": round(os.getloadavg()[0], 2),
    }
    return result


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--mutants", type=int, default=300)
    p.add_argument("--seed", type=int, default=22)
    p.add_argument("--interactions", type=int, default=2, help="Per simulated recording.")
    p.add_argument("--workdir", help="Where recordings and mutants go (default: a new temp).")
    p.add_argument("--src", help="Run the netrobot of another checkout's src directory.")
    p.add_argument("--no-train", action="store_true", help="Leave train out (fast runs).")
    p.add_argument("-v", "--verbose", action="store_true", help="Log every bad outcome.")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    result = run(parse_args(argv))
    print(json.dumps(result))


if __name__ == "__main__":
    main()
