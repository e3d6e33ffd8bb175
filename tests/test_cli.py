"""The command line as a user runs it."""

import json
import subprocess
import sys
import threading

import pytest
from click.testing import CliRunner
from helpers import wait_until
from mcap_core import check_with_mcap_core
from samples import EXAMPLES, write_recording

from netrobot import keys
from netrobot.bus.local import loopback_endpoint
from netrobot.bus.pubsub import SamplePublisher
from netrobot.bus.session import SessionSettings, open_session
from netrobot.cli import cli
from netrobot.recording.channels import to_entry
from netrobot.recording.recorder import Recorder, RecorderConfig
from netrobot.recording.writer import RecordingWriter, RotationPolicy

COMMANDS = sorted(cli.commands)


def test_every_command_is_there():
    assert {
        "record",
        "play",
        "info",
        "cat",
        "recover",
        "topics",
        "echo",
        "status",
        "router",
        "demo",
    } <= set(COMMANDS)


@pytest.mark.parametrize("command", COMMANDS)
def test_help_explains_every_command(command):
    result = CliRunner().invoke(cli, [command, "--help"])
    assert result.exit_code == 0
    assert len(result.output.splitlines()) > 3
    offline = ("info", "cat", "recover", "demo", "export-atc", "train", "evaluate", "predict",
               "up", "deploy", "merge", "calibrate", "perceive", "teach")
    if command not in offline:  # these read and write files: no session
        for flag in ("--connect", "--listen", "--mode", "--config"):
            assert flag in result.output, (command, flag)
        assert "--site" in result.output, command


SIMULATION_ONLY = ("simulate", "demo")
"""The only commands that read scenarios: production commands read sites."""


@pytest.mark.parametrize("command", COMMANDS)
def test_only_simulation_commands_take_a_scenario(command):
    result = CliRunner().invoke(cli, [command, "--help"])
    assert ("--scenario" in result.output) == (command in SIMULATION_ONLY), command


def test_info_and_cat(tmp_path):
    path = write_recording(tmp_path / "r.mcap")
    result = CliRunner().invoke(cli, ["info", str(path), "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.output)
    assert summary["message_count"] == 31 and summary["invalid"] == 1
    assert abs(summary["duration_s"] - 3.0) < 1e-6
    by_topic = {c["topic"]: c for c in summary["channels"] if not c["invalid"]}
    assert by_topic["netrobot/t/perception/track/0"]["count"] == 10
    assert abs(by_topic["netrobot/t/perception/track/0"]["rate_hz"] - 10 / 3) < 0.01
    track = by_topic["netrobot/t/perception/track/0"]
    assert (track["schema"], track["schema_encoding"], track["message_encoding"]) == (
        "netrobot.PersonTrack", "jsonschema", "json")
    table = CliRunner().invoke(cli, ["info", str(path)])
    assert "netrobot/t/perception/track/0" in table.output and "bad_json" in table.output
    assert "schema encoding" in table.output and "jsonschema" in table.output

    lines = CliRunner().invoke(cli, ["cat", str(path), "--topics", "netrobot/t/*/track/1"]).output
    rows = [json.loads(line) for line in lines.splitlines()]
    assert len(rows) == 10 and {r["topic"] for r in rows} == {"netrobot/t/perception/track/1"}
    assert rows[0]["data"]["track_id"] == 17
    bad = CliRunner().invoke(cli, ["cat", str(path), "--topics", "**/track/9"]).output
    assert json.loads(bad)["invalid"] == "bad_json"


def test_rotation_by_size_gives_files_that_merge_back(tmp_path):
    from netrobot import codec

    wire = codec.encode(EXAMPLES["netrobot.AsrUtterance"])
    writer = RecordingWriter(
        tmp_path / "rot.mcap", site="t", rotation=RotationPolicy(max_bytes=20_000), chunk_size=2_000
    )
    with writer:
        for i in range(600):
            writer.write(
                to_entry("netrobot/t/speech/utterance/p", wire.payload, wire.encoding, None, i), i
            )
            if i % 50 == 0:
                writer.flush()
                writer.maybe_rotate()
    assert len(writer.paths) > 2
    result = CliRunner().invoke(cli, ["info", "--json", *map(str, writer.paths)])
    assert json.loads(result.output)["message_count"] == 600
    checks = check_with_mcap_core(*writer.paths)
    assert all(c["ok"] for c in checks) and sum(c["messageCount"] for c in checks) == 600


def test_recover_refuses_to_overwrite(tmp_path):
    path = write_recording(tmp_path / "r.mcap")
    result = CliRunner().invoke(cli, ["recover", str(path), "-o", str(path)])
    assert result.exit_code == 2 and "refusing to overwrite" in result.output


def test_status_topics_and_echo_see_a_live_service(tmp_path):
    endpoint = loopback_endpoint()
    with open_session(SessionSettings(listen=(endpoint,), site="live")) as session:
        recorder = Recorder(
            session,
            RecorderConfig(output=tmp_path),
            site="live",
            instance="rec-cli",
            health_period_s=0.2,
        )
        with recorder:
            pub = SamplePublisher(
                session,
                keys.key("robot", "state", "r1", site="live"),
                "netrobot.RobotState",
                source="r1",
            )
            stop = threading.Event()

            def publish():
                while not stop.wait(0.02):
                    pub.put(EXAMPLES["netrobot.RobotState"])

            thread = threading.Thread(target=publish, daemon=True)
            thread.start()
            try:
                base = [sys.executable, "-m", "netrobot"]
                conn = ["-e", endpoint, "--site", "live"]
                status = subprocess.run(
                    [*base, "status", "--json", *conn], capture_output=True, text=True, timeout=60
                )
                services = json.loads(status.stdout)["services"]
                assert [s["instance"] for s in services] == ["rec-cli"]
                assert services[0]["status"] in ("ok", "degraded")
                assert services[0]["counters"].get("received", 0) > 0
                topics = subprocess.run(
                    [*base, "topics", "--duration", "1.5", *conn],
                    capture_output=True,
                    text=True,
                    timeout=60,
                )
                assert "netrobot/live/robot/state/r1" in topics.stdout
                echo = subprocess.run(
                    [*base, "echo", "netrobot/live/robot/**", "-n", "3", *conn],
                    capture_output=True,
                    text=True,
                    timeout=60,
                )
                rows = [json.loads(line) for line in echo.stdout.splitlines()]
                assert len(rows) == 3 and rows[0]["data"]["robot_id"] == "robot-1"
            finally:
                stop.set()
                thread.join()
        wait_until(lambda: recorder.stopping)


def test_bad_config_is_a_clear_error_not_a_traceback(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "netrobot", "topics", "-c", str(tmp_path / "missing.json5")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "does not exist" in proc.stderr and "Traceback" not in proc.stderr


# `netrobot demo` (the robot as shopkeeper, end to end) is tested in tests/test_demo.py.
