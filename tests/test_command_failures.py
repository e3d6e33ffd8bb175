"""Failures that happen while a command runs, or that used to pass silently: a recorder whose
writer dies, recover given something that is not MCAP, and which messages suggest recover."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys

from click.testing import CliRunner
from helpers import wait_until
from samples import write_recording

from netrobot.cli import cli
from netrobot.errors import RecordingError
from netrobot.files import recording_problem

NETROBOT = [sys.executable, "-m", "netrobot"]


def test_a_recorder_whose_directory_vanishes_stops_nonzero_and_says_why(tmp_path):
    """It records its own health samples; rotating every 0.3 s, the next file cannot be
    opened once the directory is gone (the FileNotFoundError that used to kill the writer
    thread while the command went on recording nothing)."""
    out = tmp_path / "rec"
    proc = subprocess.Popen([*NETROBOT, "record", "-o", str(out), "--max-duration-s", "0.3",
                             "--duration", "120", "-l", "tcp/127.0.0.1:0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_until(lambda: any(out.glob("*.mcap")), timeout=60, what="the first file")
        shutil.rmtree(out)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.communicate(timeout=30)
    assert proc.returncode == 2, err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert last.startswith("error: recorder stopped after "), last
    assert f"cannot write {out}/" in last and last.endswith("no such file or directory"), last


def test_recover_refuses_what_is_not_mcap_and_writes_nothing(tmp_path):
    text = tmp_path / "notes.mcap"
    text.write_text("hello\n")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    for src, reason in (
            (text, "not an MCAP recording (it does not start with the MCAP magic bytes)"),
            (empty, "empty file, not an MCAP recording")):
        out = tmp_path / f"fixed-{src.stem}.mcap"
        proc = subprocess.run([*NETROBOT, "recover", str(src), "-o", str(out)],
                              capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2
        assert proc.stderr == f"error: {src}: {reason}: nothing to recover\n"
        assert not out.exists()


def test_recover_hint_only_for_a_truncated_mcap(tmp_path):
    whole = write_recording(tmp_path / "whole.mcap")
    truncated = tmp_path / "cut.mcap"
    truncated.write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])
    text = tmp_path / "notes.mcap"
    text.write_text("hello\n")
    assert "netrobot recover" in str(recording_problem(truncated, ValueError("")))
    assert str(recording_problem(truncated, ValueError(""))).startswith(
        f"{truncated}: truncated MCAP recording")
    assert "netrobot recover" not in str(recording_problem(text, ValueError("x")))
    assert str(recording_problem(whole, ValueError(""))) == (
        f"{whole}: damaged MCAP recording (ValueError)")  # never an empty reason
    assert isinstance(recording_problem(whole), RecordingError)
    # and a truncated file recovers into one info reads
    fixed = tmp_path / "fixed.mcap"
    assert CliRunner().invoke(cli, ["recover", str(truncated), "-o", str(fixed)]).exit_code == 0
    assert CliRunner().invoke(cli, ["info", str(fixed)]).exit_code == 0


def test_a_corrupt_model_file_is_named(tmp_path):
    from netrobot.learning.model_store import save_model

    model = tmp_path / "model"
    save_model(model, name="m", config={}, arrays={})
    (model / "manifest.json").write_text('{"format": "netrobot-model/1", ')
    proc = subprocess.run([*NETROBOT, "predict", "--model", str(model), "--input",
                           str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    [line] = proc.stderr.splitlines()
    assert line.startswith(f"error: {model / 'manifest.json'}: not valid JSON ("), line
