"""``netrobot robot`` as its own process: an action on the bus makes it move and speak."""

import math
import shutil
import signal
import subprocess
import sys

from helpers import wait_until

from netrobot import keys
from netrobot.bus.local import loopback_endpoint
from netrobot.bus.pubsub import SamplePublisher, subscribe_samples
from netrobot.bus.session import SessionSettings, open_session
from netrobot.messages import Location, RobotAction, RobotState

SITE = "camera-shop"  # the robot needs the site itself: a shipped one
ROBOT = "robot-7"
TEXT = "This is the Sony RX100, a pocket camera."


def test_robot_command_acts_on_an_action_and_stops_on_sigint(tmp_path):
    endpoint = loopback_endpoint()
    espeak = shutil.which("espeak-ng") is not None
    voice = ["--espeak", "--wav-dir", str(tmp_path / "wav")] if espeak else ["--no-espeak"]
    with open_session(SessionSettings(listen=(endpoint,), site=SITE)) as peer:
        states: list[RobotState] = []
        subscribe_samples(peer, keys.kind_expr("robot", "state", site=SITE),
                          lambda key, s: states.append(s))
        proc = subprocess.Popen(
            [sys.executable, "-m", "netrobot", "robot", "--id", ROBOT, "--speed", "1.0", *voice,
             "-e", endpoint, "--site", SITE],
            stderr=subprocess.PIPE, text=True)
        try:
            wait_until(lambda: len(states) >= 3, timeout=60, what="robot state from the process")
            first = states[-1]
            assert first.robot_id == ROBOT and first.current_action_id is None
            assert not first.speaking and not first.moving
            start = (first.x, first.y)
            actions = SamplePublisher(peer, keys.key("behaviour", "action", ROBOT, site=SITE),
                                      RobotAction.schema_name, source="test")
            assert actions.wait_for_subscribers(20)
            actions.put(RobotAction(
                stamp_ns=0, frame_id="world", source="test", seq=0, action_id="act-1",
                robot_id=ROBOT, target_formation="present_object",
                target_location=Location(name="SONY", x=1.9, y=3.4), model_version="v",
                speech_text=TEXT))
            wait_until(lambda: states[-1].current_action_id == "act-1", timeout=30,
                       what="the action id in robot/state")
            wait_until(lambda: any(s.speaking and s.speech_text == TEXT for s in states),
                       timeout=30, what="speaking the action's text")
            wait_until(lambda: math.dist((states[-1].x, states[-1].y), start) > 0.05,
                       timeout=30, what="the simulated body moving")
            if espeak:
                wait_until(lambda: any((tmp_path / "wav").glob("*.wav")), timeout=30,
                           what="the utterance's WAV")
        finally:
            proc.send_signal(signal.SIGINT)
            _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert f"robot {ROBOT}" in err


def test_robot_command_rejects_an_unknown_site():
    result = subprocess.run([sys.executable, "-m", "netrobot", "robot", "--site", "nope"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "no site named 'nope'" in result.stderr
    assert "Traceback" not in result.stderr
