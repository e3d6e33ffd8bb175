"""``netrobot router`` as its own process: clients on two sides of it exchange samples."""

import signal
import subprocess
import sys

from helpers import wait_until
from samples import EXAMPLES

from netrobot import keys
from netrobot.bus.local import loopback_endpoint
from netrobot.bus.pubsub import SamplePublisher, subscribe_samples
from netrobot.bus.session import SessionSettings, open_session


def test_clients_talk_through_a_router_process():
    endpoint = loopback_endpoint()
    router = subprocess.Popen([sys.executable, "-m", "netrobot", "router", "-l", endpoint],
                              stderr=subprocess.PIPE, text=True)
    try:
        assert "running" in router.stderr.readline()  # listening before it says so
        client = SessionSettings(mode="client", connect=(endpoint,), site="r")
        with open_session(client) as a, open_session(client) as b:
            got = []
            subscribe_samples(b, "netrobot/r/**", lambda key, s: got.append((key, s)))
            pub = SamplePublisher(a, keys.key("robot", "state", "r1", site="r"),
                                  "netrobot.RobotState", source="r1")

            def delivered() -> bool:
                pub.put(EXAMPLES["netrobot.RobotState"])
                return bool(got)

            wait_until(delivered, timeout=20, what="sample through the router")
            assert got[0][0] == "netrobot/r/robot/state/r1"
            assert got[0][1].robot_id == "robot-1"
    finally:
        router.send_signal(signal.SIGINT)
        _, err = router.communicate(timeout=20)
    assert router.returncode == 0, err
