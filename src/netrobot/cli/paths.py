"""Click types for where commands write: checked while the arguments are parsed, so a bad
output path fails before anything starts (:mod:`netrobot.files` has the checks)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from netrobot.errors import PathError
from netrobot.files import output_dir, output_file


class OutputFile(click.ParamType):
    """A file the command creates: it must not exist yet (``-`` is stdout with ``allow_dash``)."""

    name = "file"

    def __init__(self, *, allow_dash: bool = False) -> None:
        self.allow_dash = allow_dash

    def convert(self, value: Any, param: click.Parameter | None,
                ctx: click.Context | None) -> Path:
        path = Path(value)
        if self.allow_dash and str(value) == "-":
            return path
        try:
            return output_file(path)
        except PathError as exc:
            self.fail(str(exc), param, ctx)


class OutputDir(click.ParamType):
    """A directory the command writes into (made when missing; a file there is refused)."""

    name = "directory"

    def convert(self, value: Any, param: click.Parameter | None,
                ctx: click.Context | None) -> Path:
        try:
            return output_dir(Path(value))
        except PathError as exc:
            self.fail(str(exc), param, ctx)


class ModelOutput(click.ParamType):
    """A model directory to write: new, or a model that the new one replaces."""

    name = "directory"

    def convert(self, value: Any, param: click.Parameter | None,
                ctx: click.Context | None) -> Path:
        from netrobot.learning.model_store import check_model_output

        try:
            return check_model_output(Path(value))
        except PathError as exc:
            self.fail(str(exc), param, ctx)


class RecordingOutput(click.ParamType):
    """A new ``.mcap`` file, or a directory for timestamped recordings."""

    name = "path"

    def convert(self, value: Any, param: click.Parameter | None,
                ctx: click.Context | None) -> Path:
        from netrobot.recording.writer import check_output

        try:
            return check_output(Path(value))
        except PathError as exc:
            self.fail(str(exc), param, ctx)
