"""The files and directories commands are given: checks, and one-line messages for problems.

Every command checks where it will write before it starts (:func:`output_file`,
:func:`output_dir`), so a bad path costs a second rather than a recording or a training
run. Readers turn whatever a bad recording raises into :func:`recording_problem`, which
names the file, says what is wrong with it, and suggests ``netrobot recover`` only where
that helps: an MCAP file cut short.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path
from typing import Literal

from netrobot.errors import PathError, RecordingError
from netrobot.recording.chunked_writer import MAGIC as MCAP_MAGIC

McapState = Literal["complete", "truncated", "not_mcap", "empty"]


def os_reason(exc: OSError) -> str:
    """``[Errno 2] No such file or directory: 'x'`` as ``no such file or directory``."""
    if exc.errno is not None:
        return os.strerror(exc.errno).lower()
    return str(exc) or type(exc).__name__


def path_problem(path: str | Path, exc: OSError) -> PathError:
    """An OS error on ``path`` as one line naming it."""
    return PathError(f"{path}: {os_reason(exc)}")


def _nearest_existing(path: Path) -> Path:
    for candidate in (path, *path.parents):
        if candidate.exists() or candidate.is_symlink():
            return candidate
    return Path(".")


def _check_can_create(path: Path) -> None:
    """``path`` (missing) can be made: its nearest existing ancestor is a writable directory."""
    ancestor = _nearest_existing(path.parent if str(path.parent) else Path("."))
    if not ancestor.is_dir():
        raise PathError(f"{path}: cannot create it, {ancestor} is not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise PathError(f"{path}: cannot write in {ancestor}: {_unwritable_reason(ancestor)}")


def _unwritable_reason(directory: Path) -> str:
    try:
        if os.statvfs(directory).f_flag & os.ST_RDONLY:
            return os.strerror(errno.EROFS).lower()
    except OSError:
        pass
    return os.strerror(errno.EACCES).lower()


def output_file(path: str | Path, *, overwrite: bool = False) -> Path:
    """Check that a command can write the file ``path`` (missing parents may be created).

    Raises :class:`PathError`: a directory there, an existing file (unless ``overwrite``),
    or no writable directory to create it in.
    """
    path = Path(path)
    if path.is_dir():
        raise PathError(f"{path}: is a directory; give a file name")
    if path.exists() or path.is_symlink():
        if not overwrite:
            raise PathError(f"{path}: exists; refusing to overwrite it (choose another name)")
        if not os.access(path, os.W_OK):
            raise PathError(f"{path}: cannot write it: {_unwritable_reason(path.parent)}")
        return path
    _check_can_create(path)
    return path


def output_dir(path: str | Path, *, must_not_exist: bool = False) -> Path:
    """Check that a command can write into the directory ``path`` (made when missing).

    Raises :class:`PathError`: a file there, an existing directory when ``must_not_exist``,
    or nowhere writable.
    """
    path = Path(path)
    if path.exists() or path.is_symlink():
        if not path.is_dir():
            raise PathError(f"{path}: exists and is not a directory")
        if must_not_exist:
            raise PathError(f"{path}: exists; refusing to overwrite it (choose another name)")
        if not os.access(path, os.W_OK | os.X_OK):
            raise PathError(f"{path}: cannot write in it: {_unwritable_reason(path)}")
        return path
    _check_can_create(path)
    return path


def mcap_state(path: str | Path) -> McapState:
    """What the file's first and last bytes say: a whole MCAP file, one cut short, or not
    MCAP at all. Raises :class:`PathError` when the file cannot be read."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            head = f.read(len(MCAP_MAGIC))
            if not head:
                return "empty"
            if head != MCAP_MAGIC:
                return "not_mcap"
            size = f.seek(0, os.SEEK_END)
            if size < 2 * len(MCAP_MAGIC):
                return "truncated"
            f.seek(-len(MCAP_MAGIC), os.SEEK_END)
            return "complete" if f.read(len(MCAP_MAGIC)) == MCAP_MAGIC else "truncated"
    except OSError as exc:
        raise path_problem(path, exc) from None


def recover_hint(path: str | Path) -> str:
    return f"run 'netrobot recover {path} -o FIXED.mcap' and use FIXED.mcap"


def not_mcap_message(path: str | Path, state: McapState) -> str:
    if state == "empty":
        return f"{path}: empty file, not an MCAP recording"
    return f"{path}: not an MCAP recording (it does not start with the MCAP magic bytes)"


def truncated_message(path: str | Path) -> str:
    return (f"{path}: truncated MCAP recording (no footer: its writer stopped before closing "
            f"it); {recover_hint(path)}")


def recording_problem(path: str | Path, exc: BaseException | None = None) -> RecordingError:
    """Why ``path`` could not be read, as one line (``exc``: what the reader raised)."""
    if isinstance(exc, OSError):
        return RecordingError(f"{path}: {os_reason(exc)}")
    try:
        state = mcap_state(path)
    except PathError as problem:
        return RecordingError(str(problem))
    if state in ("empty", "not_mcap"):
        return RecordingError(not_mcap_message(path, state))
    if state == "truncated":
        return RecordingError(truncated_message(path))
    detail = (str(exc) or type(exc).__name__) if exc is not None else "unreadable"
    return RecordingError(f"{path}: damaged MCAP recording ({detail})")
