"""The recorder as its own process: kill -9 mid-run, recover, open in two independent readers."""

import os
import signal
import subprocess
import sys
import time

from helpers import wait_until
from mcap_core import check_with_mcap_core
from samples import EXAMPLES

from netrobot import keys
from netrobot.bus.local import loopback_endpoint
from netrobot.bus.pubsub import SamplePublisher
from netrobot.bus.session import SessionSettings, open_session
from netrobot.cli.live import live_services
from netrobot.recording.reader import read_messages
from netrobot.recording.recover import recover

SITE = "crash"
RATE_HZ = 200


def _start_recorder(endpoint: str, output, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "netrobot",
            "record",
            f"netrobot/{SITE}/**",
            "-o",
            str(output),
            "-l",
            endpoint,
            "--site",
            SITE,
            "--flush-interval-s",
            "0.5",
            *extra,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for_recorder(session) -> None:
    wait_until(lambda: live_services(session, SITE, timeout=0.5), timeout=20,
               what="recorder process liveliness")


def test_kill_9_then_recover_loses_at_most_about_one_second(tmp_path):
    endpoint = loopback_endpoint()
    output = tmp_path / "crash.mcap"
    proc = _start_recorder(endpoint, output)
    try:
        with open_session(SessionSettings(connect=(endpoint,), site=SITE)) as session:
            _wait_for_recorder(session)
            pub = SamplePublisher(
                session,
                keys.key("perception", "track", 1, site=SITE),
                "netrobot.PersonTrack",
                source="t",
            )
            start = time.monotonic()
            sent = 0
            while time.monotonic() - start < 3.0:
                pub.put(EXAMPLES["netrobot.PersonTrack"])
                sent += 1
                time.sleep(max(0.0, start + sent / RATE_HZ - time.monotonic()))
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL

    fixed = tmp_path / "fixed.mcap"
    report = recover(output, fixed)
    seqs = [m.sequence for m in read_messages([fixed]) if m.topic.endswith("/track/1")]
    assert seqs == list(range(len(seqs))), "recovered samples are a gap-free prefix"
    assert sent - len(seqs) <= 1.2 * RATE_HZ, f"lost {sent - len(seqs)} of {sent} samples"
    assert report.messages >= len(seqs)
    [js] = check_with_mcap_core(fixed)
    assert js["ok"], js
    track_channel = next(c for c in js["channels"] if c["topic"].endswith("/track/1"))
    assert track_channel["count"] == len(seqs)
    assert track_channel["schemaName"] == "netrobot.PersonTrack"
    assert track_channel["schemaEncoding"] == "jsonschema"


def test_sigterm_finishes_an_indexed_file(tmp_path):
    endpoint = loopback_endpoint()
    output = tmp_path / "clean.mcap"
    proc = _start_recorder(endpoint, output)
    with open_session(SessionSettings(connect=(endpoint,), site=SITE)) as session:
        _wait_for_recorder(session)
        pub = SamplePublisher(
            session,
            keys.key("robot", "state", "robot-1", site=SITE),
            "netrobot.RobotState",
            source="robot-1",
        )
        assert pub.wait_for_subscribers(20)
        for _ in range(100):
            pub.put(EXAMPLES["netrobot.RobotState"])
        time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert out.strip() == str(output)
    assert "recorded" in err
    [js] = check_with_mcap_core(output)
    assert js["ok"], js
    state = next(c for c in js["channels"] if c["topic"].endswith("/robot/state/robot-1"))
    assert state["count"] == 100 and js["statisticsMessageCount"] == str(js["messageCount"])
