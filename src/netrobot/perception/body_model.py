"""A site's body model on disk: the gesture recogniser and the taught poses.

``DIR/gestures.pkl`` (a :class:`~netrobot.perception.gestures.GestureRecognizer`),
``DIR/poses.pkl`` (a :class:`~netrobot.perception.teaching.PoseClassifier`), either may be
missing, and ``DIR/manifest.json`` saying what they were trained on. The estimators hold
hmmlearn and scikit-learn objects, whose own persistence is pickle; only load models this
site trained (``netrobot teach``).
"""

from __future__ import annotations

import json
import pickle
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from netrobot.errors import NetrobotError
from netrobot.perception.gestures import GestureRecognizer
from netrobot.perception.teaching import PoseClassifier

GESTURES_FILE = "gestures.pkl"
POSES_FILE = "poses.pkl"
MANIFEST_FILE = "manifest.json"


class BodyModelError(NetrobotError):
    """A body model directory that cannot be read."""


@dataclass
class BodyModel:
    gestures: GestureRecognizer | None = None
    poses: PoseClassifier | None = None
    manifest: dict[str, Any] = field(default_factory=dict)

    def save(self, directory: str | Path) -> Path:
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        for name, model in ((GESTURES_FILE, self.gestures), (POSES_FILE, self.poses)):
            if model is not None:
                (directory / name).write_bytes(pickle.dumps(model))
        (directory / MANIFEST_FILE).write_text(json.dumps(self.manifest, indent=2) + "\n")
        return directory

    @classmethod
    def load(cls, directory: str | Path) -> BodyModel:
        """Read a directory ``save`` wrote; :class:`BodyModelError` naming what is wrong."""
        directory = Path(directory)
        if not directory.is_dir():
            raise BodyModelError(f"{directory}: not a body model directory")
        model = cls()
        for name, kind, attr in ((GESTURES_FILE, GestureRecognizer, "gestures"),
                                 (POSES_FILE, PoseClassifier, "poses")):
            path = directory / name
            if not path.exists():
                continue
            try:
                value = pickle.loads(path.read_bytes())
            except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError,
                    ValueError, TypeError) as exc:
                raise BodyModelError(f"{path}: not a {kind.__name__} ({exc})") from exc
            if not isinstance(value, kind):
                raise BodyModelError(f"{path}: not a {kind.__name__}")
            setattr(model, attr, value)
        if model.gestures is None and model.poses is None:
            raise BodyModelError(f"{directory}: neither {GESTURES_FILE} nor {POSES_FILE}")
        manifest = directory / MANIFEST_FILE
        if manifest.exists():
            try:
                model.manifest = json.loads(manifest.read_text())
            except (OSError, ValueError) as exc:
                raise BodyModelError(f"{manifest}: {exc}") from exc
        return model
