"""Poses taught by speech, as in the pose-teaching paper (``pose-teaching.txt`` in the
shared references): a teacher holds a pose and names it; the named frames train a
classifier. Pure, no I/O.

* :func:`parse_command`: the grammar. ``"this is <label>"`` (also "this is a/an/the/called
  <label>", "that's <label>", "this pose is <label>") names what the teacher does now;
  ``"next"`` / ``"next pose"`` ends it and waits for the next; ``"stop"`` / ``"done"`` /
  ``"that's all"`` ends the lesson. Anything else is no command.
* :class:`FrameLabeller` (step/update): the teacher's commands and body frames in, labelled
  frames out: a label holds from the naming utterance's start until the next command, at
  most ``hold_s`` seconds.
* :class:`PoseClassifier` (fit/predict): a scaled RBF support vector machine on the arm and
  head joints relative to the neck, in the body's own frame and in body heights
  (:attr:`~netrobot.perception.body.BodyFrame.pose`), so where one stands and how tall one
  is do not matter.
* :func:`leave_users_out` and :func:`within_users`: accuracy on users never seen in
  training, and (the paper's warning) on held-out frames of users seen in training, whose
  frames are strongly correlated with the training ones.
* :func:`count_repetitions`: the same frames as a periodic signal, counted: nods (head
  pitch) or any taught repeated movement (its first principal component).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from netrobot.messages import AsrUtterance, Skeleton, SpeakerAssociation
from netrobot.perception.body import BodyFrame, SkeletonError, skeleton_frame

CommandKind = Literal["label", "next", "stop"]

_LABEL = re.compile(
    r"^(?:ok(?:ay)?,? )?(?:this|that)(?: pose| one| movement)?(?: is|'s| is called)"
    r"(?: called)?(?: (?:a|an|the|my))? (?P<label>[a-z][a-z0-9 '-]{0,40}?)[.!]?$")
_NEXT = re.compile(r"^(?:ok(?:ay)?,? )?(?:next|next pose|next one|another one)[.!]?$")
_STOP = re.compile(r"^(?:ok(?:ay)?,? )?(?:stop|done|that's all|that is all|finished)[.!]?$")


@dataclass(frozen=True, slots=True)
class Command:
    kind: CommandKind
    label: str | None = None


def parse_command(text: str) -> Command | None:
    """The teaching command an utterance is, or None (module docstring for the grammar)."""
    t = " ".join(text.lower().strip().split())
    if _STOP.match(t):
        return Command("stop")
    if _NEXT.match(t):
        return Command("next")
    m = _LABEL.match(t)
    if m:
        return Command("label", m.group("label").strip())
    return None


@dataclass(frozen=True, slots=True)
class Labelled:
    frame: BodyFrame
    label: str
    user: str


@dataclass
class FrameLabeller:
    """Commands and the teacher's body frames in; frames named by the current label out."""

    user: str = "teacher"
    hold_s: float = 6.0
    label_: str | None = None
    since_ns_: int = 0
    stopped_: bool = False
    frames_: list[Labelled] = field(default_factory=list)

    def command(self, command: Command, start_ns: int) -> None:
        """A command the teacher said, from ``start_ns`` (the utterance's start)."""
        if command.kind == "label":
            self.label_, self.since_ns_, self.stopped_ = command.label, start_ns, False
        else:
            self.label_ = None
            self.stopped_ = command.kind == "stop"

    def update(self, frame: BodyFrame) -> Labelled | None:
        """A teacher's frame: labelled when a label holds at its time."""
        label = self.label_
        if label is None or frame.stamp_ns < self.since_ns_:
            return None
        if frame.stamp_ns - self.since_ns_ > self.hold_s * 1e9:
            self.label_ = None
            return None
        out = Labelled(frame, label, self.user)
        self.frames_.append(out)
        return out


def label_frames(frames: Sequence[BodyFrame], commands: Sequence[tuple[int, str]], *,
                 user: str = "teacher", hold_s: float = 6.0) -> list[Labelled]:
    """Offline: a teacher's frames and ``(utterance start ns, text)`` in time order, labelled
    as :class:`FrameLabeller` labels them live."""
    labeller = FrameLabeller(user=user, hold_s=hold_s)
    pending = sorted(commands)
    out = []
    for frame in sorted(frames, key=lambda f: f.stamp_ns):
        while pending and pending[0][0] <= frame.stamp_ns:
            start_ns, text = pending.pop(0)
            command = parse_command(text)
            if command is not None:
                labeller.command(command, start_ns)
        labelled = labeller.update(frame)
        if labelled is not None:
            out.append(labelled)
    return out


GESTURE_NAMES = {"nod": "nod", "head nod": "nod", "nodding": "nod", "yes": "nod",
                 "shake": "shake", "head shake": "shake", "shaking my head": "shake",
                 "no": "shake", "point": "point", "pointing": "point"}
"""Taught labels that name a gesture (they train the gesture models, not the poses)."""
NOTHING_NAMES = frozenset({"nothing", "no gesture", "just standing", "standing", "rest"})
"""Taught labels of motion that is no gesture (the gesture models' negatives)."""


def lesson(skeletons: Sequence[Skeleton], utterances: Sequence[AsrUtterance],
           associations: Sequence[SpeakerAssociation] = (), *,
           hold_s: float = 6.0) -> list[Labelled]:
    """Labelled frames of a recorded lesson: each utterance's speaker (its track, else the
    track its phone was last associated with) is a teacher; their commands label their own
    skeleton frames. The user of a frame is the phone's device id (one teacher a phone)."""
    by_device: dict[str, int] = {}
    commands: dict[int, list[tuple[int, str]]] = {}
    users: dict[int, str] = {}
    events = sorted([*utterances, *associations], key=lambda s: s.stamp_ns)
    for event in events:
        if isinstance(event, SpeakerAssociation):
            if event.track_id is not None:
                by_device[event.device_id] = event.track_id
            continue
        tid = event.track_id if event.track_id is not None else by_device.get(event.device_id)
        if tid is None:
            continue
        commands.setdefault(tid, []).append((event.tap_start_ns, event.text))
        users.setdefault(tid, event.device_id)
    frames: dict[int, list[BodyFrame]] = {}
    for skeleton in skeletons:
        if skeleton.track_id in commands:
            try:
                frames.setdefault(skeleton.track_id, []).append(skeleton_frame(skeleton))
            except SkeletonError:
                continue
    out: list[Labelled] = []
    for tid, said in commands.items():
        out += label_frames(frames.get(tid, []), said, user=users[tid], hold_s=hold_s)
    return out


def spans(data: Sequence[Labelled]) -> list[tuple[str, str, list[BodyFrame]]]:
    """Runs of consecutive frames of one user with one label: ``(user, label, frames)``."""
    out: list[tuple[str, str, list[BodyFrame]]] = []
    for d in data:
        if out and out[-1][0] == d.user and out[-1][1] == d.label and (
                d.frame.stamp_ns - out[-1][2][-1].stamp_ns < 0.5e9):
            out[-1][2].append(d.frame)
        else:
            out.append((d.user, d.label, [d.frame]))
    return out


def pose_features(frames: Sequence[BodyFrame]) -> np.ndarray:
    return np.array([f.pose for f in frames])


class PoseClassifier:
    """Taught poses from one body frame (module docstring); scikit-learn underneath."""

    def __init__(self, *, c: float = 10.0) -> None:
        self.c = c

    def fit(self, frames: Sequence[BodyFrame], labels: Sequence[str]) -> PoseClassifier:
        from sklearn.pipeline import make_pipeline
        from sklearn.preprocessing import StandardScaler
        from sklearn.svm import SVC

        if len(set(labels)) < 2:
            raise ValueError("teach at least two poses")
        self.model_ = make_pipeline(StandardScaler(), SVC(C=self.c, gamma="scale"))
        self.model_.fit(pose_features(frames), list(labels))
        self.classes_ = sorted(set(labels))
        return self

    def predict(self, frames: Sequence[BodyFrame]) -> list[str]:
        if not frames:
            return []
        return [str(p) for p in self.model_.predict(pose_features(frames))]


def leave_users_out(data: Sequence[Labelled], *, c: float = 10.0) -> float:
    """Mean accuracy over users, each predicted by a classifier trained on the others."""
    users = sorted({d.user for d in data})
    if len(users) < 2:
        raise ValueError("leave-users-out needs frames of two users at least")
    scores = []
    for user in users:
        train = [d for d in data if d.user != user]
        test = [d for d in data if d.user == user]
        model = PoseClassifier(c=c).fit([d.frame for d in train], [d.label for d in train])
        predicted = model.predict([d.frame for d in test])
        scores.append(np.mean([p == d.label for p, d in zip(predicted, test, strict=True)]))
    return float(np.mean(scores))


def within_users(data: Sequence[Labelled], *, c: float = 10.0, seed: int = 0) -> float:
    """Accuracy on a random fifth of the frames, trained on the rest (every user in both):
    the optimistic figure correlated frames give."""
    rng = np.random.default_rng(seed)
    test = rng.random(len(data)) < 0.2
    train = [d for d, t in zip(data, test, strict=True) if not t]
    held = [d for d, t in zip(data, test, strict=True) if t]
    model = PoseClassifier(c=c).fit([d.frame for d in train], [d.label for d in train])
    predicted = model.predict([d.frame for d in held])
    return float(np.mean([p == d.label for p, d in zip(predicted, held, strict=True)]))


# -- repetitions -------------------------------------------------------------------------------
def periodic_signal(frames: Sequence[BodyFrame], kind: str | None = None) -> np.ndarray:
    """The 1-D signal a movement repeats along: head pitch for nods, head yaw for shakes,
    else the first principal component of the pose and head features."""
    if kind == "nod":
        return np.array([f.head_pitch for f in frames])
    if kind == "shake":
        return np.unwrap([f.head_yaw_rel for f in frames])
    x = np.array([[*f.pose, f.head_pitch, f.head_yaw_rel] for f in frames])
    if len(x) < 3:
        return np.zeros(len(x))
    x = x - x.mean(axis=0)
    _, _, vt = np.linalg.svd(x, full_matrices=False)
    return x @ vt[0]


def count_repetitions(signal: Sequence[float], rate_hz: float, *, smooth_s: float = 0.12,
                      prominence: float = 0.45, min_period_s: float = 0.25) -> int:
    """Cycles of a periodic signal with noise: peaks of the smoothed signal standing out by
    ``prominence`` of its 2-98 % range, at least ``min_period_s`` apart, counted on the
    side that has more of them (a nod dips from rest, a wave swings both ways)."""
    from scipy.signal import find_peaks

    x = np.asarray(signal, dtype=float)
    if len(x) < 3:
        return 0
    k = max(1, round(smooth_s * rate_hz))
    if k > 1:
        x = np.convolve(np.pad(x, k, mode="edge"), np.ones(k) / k, mode="same")[k:-k]
    lo, hi = np.quantile(x, [0.02, 0.98])
    if hi - lo < 1e-9:
        return 0
    distance = max(1, round(min_period_s * rate_hz))
    return max(len(find_peaks(side, prominence=prominence * (hi - lo), distance=distance)[0])
               for side in (x, -x))
