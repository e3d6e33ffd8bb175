"""record, play, info, cat, recover, merge: MCAP recordings of the bus."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import click
import msgspec
import orjson
from rich.table import Table

from netrobot import codec
from netrobot.bus.session import SessionSettings, open_session
from netrobot.cli.options import console, session_options, skip_damaged_option, stop_event
from netrobot.cli.paths import OUTPUT_FILE, RECORDING_OUTPUT
from netrobot.errors import RecordingError, SampleError
from netrobot.recording.channels import META_ROS2_GID
from netrobot.recording.integrity import utc_text
from netrobot.recording.merge import DEFAULT_WINDOW_S, merge_files, sequence_gaps
from netrobot.recording.player import Player, PlayOptions
from netrobot.recording.reader import DamageLog, RecordedMessage, read_messages
from netrobot.recording.recorder import LinkGap, Recorder, RecorderConfig, read_link_gaps
from netrobot.recording.recover import recover as recover_file
from netrobot.recording.summary import summarize
from netrobot.recording.writer import RotationPolicy
from netrobot.ros2 import wire as ros2

topics_option = click.option(
    "--topics",
    "topics",
    multiple=True,
    metavar="KEYEXPR",
    help="Only keys matching this key expression (repeatable).",
)
files_argument = click.argument(
    "files", nargs=-1, required=True, type=click.Path(exists=True, dir_okay=False, path_type=Path)
)


@click.command()
@click.argument("key_exprs", nargs=-1, metavar="[KEYEXPR]...")
@click.option(
    "-o",
    "--output",
    type=RECORDING_OUTPUT,
    default=Path("recordings"),
    show_default=True,
    help="A .mcap file, or a directory for timestamped files.",
)
@click.option("--max-size-mb", type=float, help="Rotate to a new file at this size.")
@click.option("--max-duration-s", type=float, help="Rotate to a new file after this long.")
@click.option("--duration", type=float, help="Stop after this many seconds (default: on signal).")
@click.option(
    "--flush-interval-s",
    type=float,
    default=0.5,
    show_default=True,
    help="Close a chunk at least this often: the most a kill -9 can lose.",
)
@click.option("--no-validate", is_flag=True, help="Record without checking samples' schemas.")
@click.option("--ros2-domain", "ros2_domains", type=click.IntRange(0, 232), multiple=True,
              help="Also record this ROS 2 domain's topics (rmw_zenoh keys <domain>/**), as "
                   "cdr under their ros2msg definitions (repeatable).")
@click.option("--instance", help="Service instance name (default: recorder-<random>).")
@session_options()
def record(
    key_exprs: tuple[str, ...],
    output: Path,
    max_size_mb: float | None,
    max_duration_s: float | None,
    duration: float | None,
    flush_interval_s: float,
    no_validate: bool,
    ros2_domains: tuple[int, ...],
    instance: str | None,
    settings: SessionSettings,
) -> None:
    """Record samples matching KEYEXPR (default netrobot/**) to MCAP.

    One channel per key, the sample's JSON Schema stored, zstd chunks, log time = receive
    time, publish time = sample stamp. Bad samples are recorded raw and counted. A ROS 2
    robot's messages on the bus (--ros2-domain, or KEYEXPR 0/**) are stored as cdr under
    their ros2msg definitions, so Foxglove decodes them beside netrobot's channels.
    """
    config = RecorderConfig(
        output=output,
        key_exprs=(key_exprs or RecorderConfig().key_exprs)
        + tuple(f"{domain}/**" for domain in ros2_domains),
        rotation=RotationPolicy(
            max_bytes=int(max_size_mb * 1e6) if max_size_mb else None,
            max_duration_s=max_duration_s,
        ),
        flush_interval_s=flush_interval_s,
        validate=not no_validate,
    )
    stop = stop_event()
    with open_session(settings) as session:
        recorder = Recorder(session, config, site=settings.site, instance=instance,
                            on_failure=lambda _exc: stop.set())
        with recorder:
            click.echo(f"recording {', '.join(config.key_exprs)} to {output}", err=True)
            stop.wait(duration)
        counts = recorder.counters.snapshot()
    for path in recorder.writer.paths:
        click.echo(str(path))
    if recorder.failure is not None:
        raise RecordingError(f"recorder stopped after {counts.get('recorded', 0)} samples: "
                             f"{recorder.failure_reason}")
    click.echo(
        f"recorded {counts.get('recorded', 0)} samples, dropped {counts.get('dropped', 0)}",
        err=True,
    )


def _seconds_to_ns(files: tuple[Path, ...], start: float | None, end: float | None,
                   damage: DamageLog | None = None):
    if start is None and end is None:
        return None, None
    first = next(iter(read_messages(files, on_damage=damage)), None)
    origin = first.log_ns if first else 0
    to_ns = lambda s: None if s is None else origin + int(s * 1e9)  # noqa: E731
    return to_ns(start), to_ns(end)


@click.command()
@files_argument
@click.option(
    "--rate",
    type=float,
    default=1.0,
    show_default=True,
    help="Speed factor; 0 = as fast as possible.",
)
@topics_option
@click.option("--start", type=float, help="Start this many seconds into the recording.")
@click.option("--end", type=float, help="Stop this many seconds into the recording.")
@click.option("--loop", is_flag=True, help="Start again at the end, until interrupted.")
@click.option("--include-invalid", is_flag=True, help="Also replay samples recorded as invalid.")
@skip_damaged_option
@session_options()
def play(
    files: tuple[Path, ...],
    rate: float,
    topics: tuple[str, ...],
    start: float | None,
    end: float | None,
    loop: bool,
    include_invalid: bool,
    damage: DamageLog | None,
    settings: SessionSettings,
) -> None:
    """Publish recorded samples back with their original keys, encodings and timing.

    Several files are merged by time.
    """
    start_ns, end_ns = _seconds_to_ns(files, start, end, damage)
    options = PlayOptions(
        rate=rate,
        topics=topics,
        start_ns=start_ns,
        end_ns=end_ns,
        loop=loop,
        include_invalid=include_invalid,
        on_damage=damage,
    )
    stop = stop_event()
    with open_session(settings) as session:
        stats = Player(session, files, options).run(should_stop=stop.is_set)
    click.echo(
        f"published {stats.published} samples in {stats.wall_s:.2f} s "
        f"({stats.skipped_invalid} invalid skipped, {stats.loops} loops)",
        err=True,
    )


@click.command()
@files_argument
@click.option("--json", "as_json", is_flag=True, help="Print the summary as one JSON object.")
@skip_damaged_option
def info(files: tuple[Path, ...], as_json: bool, damage: DamageLog | None) -> None:
    """Channels, counts, duration, rates, drops and gaps of recordings.

    Three kinds of gap: ``gaps`` (intervals much longer than a channel's usual one),
    ``seq missing`` (sequence numbers a publisher sent that are not in the file) and link
    gaps (times the recorder had no link to the bus and may have missed anything).
    """
    summary = summarize(list(files), on_damage=damage)
    link = read_link_gaps(files, on_damage=damage)
    seqs = sequence_gaps(read_messages(files, on_damage=damage))
    data = summary.as_dict()
    for ch in data["channels"]:
        gaps = seqs.get(ch["topic"]) if ch["invalid"] is None else None
        ch["publishers"] = gaps.publishers if gaps else 0
        ch["seq_missing"] = gaps.missing if gaps else 0
        ch["seq_restarts"] = gaps.restarts if gaps else 0
    data["link_gaps"] = [{**dataclasses.asdict(g), "duration_s": g.duration_s} for g in link]
    if as_json:
        click.echo(orjson.dumps(data).decode())
        return
    out = console()
    out.print(f"[bold]files[/]     {', '.join(summary.files)}")
    out.print(
        f"[bold]messages[/]  {summary.message_count}   [bold]duration[/] "
        f"{summary.duration_s:.3f} s   [bold]drops[/] {summary.drops}   "
        f"[bold]invalid[/] {summary.invalid}"
    )
    table = Table(
        "topic", "schema", "schema encoding", "message encoding", "count", "rate Hz", "gaps",
        "seq missing", "invalid",
    )
    for ch in data["channels"]:
        table.add_row(
            ch["topic"],
            ch["schema"],
            ch["schema_encoding"],
            ch["message_encoding"],
            str(ch["count"]),
            f"{ch['rate_hz']:.1f}",
            str(ch["gaps"]),
            str(ch["seq_missing"]),
            ch["invalid"] or "",
        )
    out.print(table)
    out.print(f"[bold]link gaps[/] {len(link)}" + ("" if link else " (linked throughout)"))
    for gap in link:
        out.print(f"  {_describe_gap(gap)}", markup=False)


def _describe_gap(gap: LinkGap) -> str:
    length = "to the end" if gap.duration_s is None else f"{gap.duration_s:.2f} s"
    ended = f", {gap.ended_by}" if gap.ended_by else ""
    remote = f" ({gap.remote})" if gap.remote else ""
    return f"{gap.recorder}: {utc_text(gap.since_ns)} for {length}: {gap.reason}{remote}{ended}"


def message_to_json(msg: RecordedMessage) -> dict:
    """One recorded message as a JSON-able dict; depth frames without their pixels."""
    out: dict = {
        "topic": msg.topic,
        "log_time_ns": msg.log_ns,
        "publish_time_ns": msg.publish_ns,
        "sequence": msg.sequence,
        "schema": msg.schema_name,
    }
    if msg.invalid_reason is not None:
        out["invalid"] = msg.invalid_reason
        out["raw_bytes"] = len(msg.data)
        return out
    try:
        if msg.metadata.get(META_ROS2_GID) is not None:  # a ROS 2 robot's message
            out["data"] = ros2.as_builtins(ros2.deserialize(msg.data, msg.schema_name))
            return out
        decoded = codec.decode(msg.wire(), key=msg.topic)
    except SampleError as exc:
        out["error"] = str(exc)
        return out
    if isinstance(decoded, tuple):
        header, pixels = decoded
        out["data"] = msgspec.to_builtins(header)
        out["pixels"] = {"shape": list(pixels.shape), "dtype": str(pixels.dtype)}
    else:
        out["data"] = msgspec.to_builtins(decoded)
    return out


@click.command()
@files_argument
@topics_option
@click.option("-n", "--limit", type=int, help="Print at most this many samples.")
@skip_damaged_option
def cat(files: tuple[Path, ...], topics: tuple[str, ...], limit: int | None,
        damage: DamageLog | None) -> None:
    """Decoded samples as JSON lines, merged by time."""
    out = sys.stdout
    for i, msg in enumerate(read_messages(files, topics=topics, on_damage=damage)):
        if limit is not None and i >= limit:
            break
        out.write(orjson.dumps(message_to_json(msg)).decode() + "\n")


@click.command()
@click.argument("src", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option(
    "-o",
    "--output",
    required=True,
    type=OUTPUT_FILE,
    help="Where to write the repaired recording (never overwritten).",
)
def recover(src: Path, output: Path) -> None:
    """Turn a truncated or damaged recording into a valid, indexed one.

    Keeps every whole record: a damaged chunk is skipped and counted, and reading goes on
    at the next whole record. What was lost is said in one line and kept in the output's
    netrobot.recover metadata.
    """
    report = recover_file(src, output)
    click.echo(
        f"recovered {report.messages} messages on {report.channels} channels into "
        f"{output}; {report.describe_loss()} (stopped at: {report.stopped_at})"
    )


@click.command()
@files_argument
@click.option(
    "-o",
    "--output",
    required=True,
    type=OUTPUT_FILE,
    help="The merged recording (never overwritten).",
)
@click.option(
    "--window-s",
    type=click.FloatRange(min=0),
    default=DEFAULT_WINDOW_S,
    show_default=True,
    help="Look for copies of a sample within this many seconds of log time.",
)
@click.option("--progress/--no-progress", default=None, help="Progress bar (default: on a tty).")
@skip_damaged_option
def merge(files: tuple[Path, ...], output: Path, window_s: float, progress: bool | None,
          damage: DamageLog | None) -> None:
    """Merge recordings of one bus by several recorders into one, each sample once.

    Interleaves by log time; a sample recorded by two recorders (same key, publisher,
    sequence number and payload) is written once. Schemas and channels are kept, and so is
    every input's metadata: drop reports and link gaps.
    """
    show = sys.stderr.isatty() if progress is None else progress
    report = merge_files(files, output, window_s=window_s, progress=show, on_damage=damage)
    stats = report.stats
    click.echo(
        f"merged {len(report.inputs)} recordings into {output}: {stats.written} messages on "
        f"{report.channels} channels ({stats.duplicates} duplicates dropped, "
        f"{report.metadata} metadata records kept)"
    )


COMMANDS = [record, play, info, cat, recover, merge]
