"""Click types for where commands write: checked while the arguments are parsed, so a bad
output path fails before anything starts (:mod:`netrobot.files` has the checks)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from netrobot.errors import PathError
from netrobot.files import output_dir, output_file


class CheckedPath(click.ParamType):
    """A path that ``check`` accepts (returning it) or refuses with a :class:`PathError`."""

    def __init__(self, check: Callable[[Path], Path], name: str, *,
                 allow_dash: bool = False) -> None:
        self.check = check
        self.name = name
        self.allow_dash = allow_dash

    def convert(self, value: Any, param: click.Parameter | None,
                ctx: click.Context | None) -> Path:
        path = Path(value)
        if self.allow_dash and str(value) == "-":
            return path
        try:
            return self.check(path)
        except PathError as exc:
            self.fail(str(exc), param, ctx)


def _model_output(path: Path) -> Path:
    from netrobot.learning.model_store import check_model_output  # numpy: only when used

    return check_model_output(path)


def _recording_output(path: Path) -> Path:
    from netrobot.recording.writer import check_output

    return check_output(path)


OUTPUT_FILE = CheckedPath(output_file, "file")
"""A file the command creates: it must not exist yet."""
OUTPUT_FILE_OR_STDOUT = CheckedPath(output_file, "file", allow_dash=True)
OUTPUT_DIR = CheckedPath(output_dir, "directory")
"""A directory the command writes into (made when missing; a file there is refused)."""
MODEL_OUTPUT = CheckedPath(_model_output, "directory")
"""A model directory to write: new, or a model that the new one replaces."""
RECORDING_OUTPUT = CheckedPath(_recording_output, "path")
"""A new ``.mcap`` file, or a directory for timestamped recordings."""
