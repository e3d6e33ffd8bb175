"""gestures, teach: body cues on the bus, and poses and gestures taught by speech."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import click

from netrobot.bus.session import SessionSettings, open_session
from netrobot.cli.options import service_options, session_options, stop_event, tracks_option
from netrobot.cli.paths import OUTPUT_DIR
from netrobot.errors import NetrobotError
from netrobot.shop.site import Site

_model = click.option("--model", "model_dir", type=click.Path(path_type=Path),
                      help="Body model directory ('netrobot teach -o DIR').")


def recorded(paths: Sequence[Path], topics: Sequence[str]) -> list[Any]:
    """The decoded samples of ``topics`` in recordings, in recorded order."""
    from netrobot import codec
    from netrobot.recording.reader import read_messages

    return [codec.decode_json(m.data, m.schema_name, key=m.topic)
            for m in read_messages(paths, topics=list(topics), include_invalid=False)]


def recording_cues(paths: Sequence[Path], recognizer: Any, site: Site, *,
                   track_kind: str = "perception") -> list[Any]:
    """The gestures the gesture service would have published over these recordings (their
    skeletons and tracks through the same :class:`~netrobot.perception.cues.BodyCues`)."""
    from netrobot.messages import Gesture, PersonTrack, Skeleton
    from netrobot.perception.body import SkeletonError
    from netrobot.perception.cues import BodyCues, OutOfOrder
    from netrobot.perception.pointing import display_targets

    cues = BodyCues(recognizer, display_targets(site), source="gestures-offline")
    out = []
    for sample in recorded(paths, [f"netrobot/*/{track_kind}/track/*",
                                   "netrobot/*/perception/skeleton/*"]):
        if isinstance(sample, PersonTrack):
            cues.see_track(sample)
        elif isinstance(sample, Skeleton) and sample.track_id is not None:
            try:
                out += [s for s in cues.see_skeleton(sample) if isinstance(s, Gesture)]
            except (SkeletonError, OutOfOrder):
                continue
    return out


@click.command()
@_model
@tracks_option("track_kind")
@service_options()
@session_options(site_description=True)
def gestures(model_dir: Path | None, track_kind: str, site: Site, settings: SessionSettings,
             service: dict) -> None:
    """Body cues: skeletons in; head nods, shakes and pointing (with the product pointed at)
    on behaviour/gesture/<track>, attention on behaviour/attention/<track>."""
    from netrobot.perception.body_model import BodyModel
    from netrobot.perception.cue_service import BodyCueService

    recognizer = BodyModel.load(model_dir).gestures if model_dir is not None else None
    stop = stop_event()
    with open_session(settings) as session, BodyCueService(
            session, recognizer, track_kind=track_kind, site=site, **service):
        stop.wait()


def _lesson(inputs: Iterable[str]) -> list[Any]:
    from netrobot.learning.model import expand_inputs
    from netrobot.messages import AsrUtterance, Skeleton, SpeakerAssociation
    from netrobot.perception.teaching import lesson

    files = [Path(f) for kind, fs in expand_inputs(inputs) if kind == "mcap" for f in fs]
    if not files:
        raise NetrobotError(f"no recordings in {', '.join(inputs)}")
    samples = recorded(files, ["netrobot/*/perception/skeleton/*",
                               "netrobot/*/speech/utterance/*",
                               "netrobot/*/speech/association/*"])
    data = lesson([s for s in samples if isinstance(s, Skeleton)],
                  [s for s in samples if isinstance(s, AsrUtterance)],
                  [s for s in samples if isinstance(s, SpeakerAssociation)])
    if not data:
        raise NetrobotError(f"no taught frames in {', '.join(inputs)}: say 'this is <name>' "
                            "into a phone while holding the pose")
    return data


def train_body_model(data: Sequence[Any]) -> Any:
    """The gesture recogniser (labels naming a gesture, 'nothing' as negatives) and the pose
    classifier (every other label) of a lesson's labelled frames."""
    from netrobot.perception.body_model import BodyModel
    from netrobot.perception.gestures import GestureRecognizer, labelled_windows
    from netrobot.perception.teaching import GESTURE_NAMES, NOTHING_NAMES, PoseClassifier, spans

    windows, labels, negatives = [], [], []
    for _, label, frames in spans(data):
        got = labelled_windows(frames, frames[0].stamp_ns, frames[-1].stamp_ns)
        if label in GESTURE_NAMES:
            windows += got
            labels += [GESTURE_NAMES[label]] * len(got)
        elif label in NOTHING_NAMES:
            negatives += got
    poses = [d for d in data if d.label not in GESTURE_NAMES and d.label not in NOTHING_NAMES]
    model = BodyModel(manifest={
        "users": sorted({d.user for d in data}), "frames": len(data),
        "poses": sorted({d.label for d in poses}), "gestures": sorted(set(labels))})
    if labels:
        model.gestures = GestureRecognizer().fit(windows, labels, negatives)
    if len({d.label for d in poses}) >= 2:
        model.poses = PoseClassifier().fit([d.frame for d in poses], [d.label for d in poses])
    return model


@click.command()
@click.argument("inputs", nargs=-1, required=True, type=click.Path(path_type=str))
@click.option("-o", "--output", type=OUTPUT_DIR, help="Body model directory to write.")
@click.option("--evaluate", is_flag=True,
              help="Report leave-one-user-out (and within-user) pose accuracy as JSON.")
def teach(inputs: tuple[str, ...], output: Path | None, evaluate: bool) -> None:
    """Poses and gestures taught by speech, from recordings of lessons: a teacher holds a
    pose (or makes a gesture) and says into their phone "this is <name>", then "next pose",
    and "stop" at the end; their skeleton frames in between are labelled <name>. Names
    'nod', 'shake' and 'point' train the gesture models ('nothing': motion that is none)."""
    import orjson

    from netrobot.perception.teaching import (
        GESTURE_NAMES,
        NOTHING_NAMES,
        leave_users_out,
        within_users,
    )

    if output is None and not evaluate:
        raise click.UsageError("give -o DIR to train, --evaluate to measure, or both")
    data = _lesson(inputs)
    if evaluate:
        poses = [d for d in data if d.label not in GESTURE_NAMES
                 and d.label not in NOTHING_NAMES]
        users = sorted({d.user for d in poses})
        if len(users) < 2 or len({d.label for d in poses}) < 2:
            raise NetrobotError(f"--evaluate needs two users and two poses; the lessons have "
                                f"{len(users)} user(s), poses {sorted({d.label for d in poses})}")
        click.echo(orjson.dumps({
            "pose_accuracy_leave_users_out": round(leave_users_out(poses), 4),
            "pose_accuracy_within_users": round(within_users(poses), 4),
            "users": len(users), "frames": len(poses)}).decode())
    if output is not None:
        model = train_body_model(data)
        model.save(output)
        click.echo(str(output))


COMMANDS = [gestures, teach]
