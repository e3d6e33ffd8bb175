"""The embedded default: with no session flags, commands on one machine share one loopback bus.

Commands run as subprocesses in a private network namespace (:class:`helpers.PrivateNetwork`),
so the machine-wide endpoint tcp/127.0.0.1:7447 they use is theirs alone, whatever else runs
on this shared machine.
"""

import json
import signal
import subprocess
import sys

import pytest
from helpers import PrivateNetwork, wait_until
from samples import write_recording

from netrobot.bus.session import LOCAL_BUS, SessionSettings

NETROBOT = [sys.executable, "-m", "netrobot"]
TRACKS = "netrobot/t/perception/track/**"


@pytest.fixture
def net():
    with PrivateNetwork() as net:
        yield net


def _start(net: PrivateNetwork, *args: str) -> subprocess.Popen:
    return subprocess.Popen(net.argv([*NETROBOT, *args]), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _stop(proc: subprocess.Popen) -> tuple[str, str]:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    return proc.communicate(timeout=30)


def _hosting(net: PrivateNetwork) -> bool:
    return any(a.endswith(":7447") for a in net.listening())


def test_play_and_echo_find_each_other_with_no_session_flags(net, tmp_path):
    recording = write_recording(tmp_path / "r.mcap")
    echo = _start(net, "echo", TRACKS, "-n", "5", "--duration", "60", "--site", "t")
    play = None
    try:
        wait_until(lambda: _hosting(net), timeout=30, what="the first command hosting the bus")
        play = _start(net, "play", str(recording), "--loop", "--site", "t")
        out, err = echo.communicate(timeout=60)
    finally:
        for proc in (echo, play):
            if proc is not None:
                _stop(proc)
    assert echo.returncode == 0, err
    rows = [json.loads(line) for line in out.splitlines()]
    assert len(rows) == 5 and all(r["data"]["track_id"] == 17 for r in rows)
    assert {r["key"] for r in rows} <= {f"netrobot/t/perception/track/{i}" for i in range(3)}


def test_a_member_goes_on_when_the_host_leaves_and_a_newcomer_hosts(net, tmp_path):
    """First process hosts, the second joins; the first exits; a third still reaches the second."""
    recording = write_recording(tmp_path / "r.mcap")
    first = _start(net, "echo", TRACKS, "--site", "t")
    second = third = None
    try:
        wait_until(lambda: _hosting(net), timeout=30, what="the first command hosting the bus")
        second = _start(net, "echo", TRACKS, "-n", "5", "--duration", "90", "--site", "t")
        wait_until(lambda: len(net.listening()) >= 2, timeout=30, what="the second one's listener")
        _stop(first)
        assert first.returncode == 0
        wait_until(lambda: not _hosting(net), timeout=10, what="the host's port released")
        third = _start(net, "play", str(recording), "--loop", "--site", "t")
        out, err = second.communicate(timeout=60)
        assert second.returncode == 0, err
        assert len(out.splitlines()) == 5
        assert _hosting(net)  # the newcomer took the free port
    finally:
        for proc in (first, second, third):
            if proc is not None:
                _stop(proc)


def test_nothing_listens_beyond_loopback_unless_named():
    def listen(**kw) -> list[str]:
        return json.loads(SessionSettings(**kw).zenoh_config().get_json("listen/endpoints"))

    assert listen() == ["tcp/127.0.0.1:0"]  # a member of the local bus
    assert json.loads(SessionSettings().zenoh_config(host_local_bus=True)
                      .get_json("listen/endpoints")) == [LOCAL_BUS]
    assert listen(connect=("tcp/10.0.0.1:7447",)) == ["tcp/127.0.0.1:0"]
    assert listen(mode="router", connect=("tcp/10.0.0.1:7447",)) == [LOCAL_BUS]
    assert listen(mode="router") == [LOCAL_BUS]
    assert listen(listen=("tcp/0.0.0.0:7448",)) == ["tcp/0.0.0.0:7448"]  # named: as told


def test_a_config_file_without_listeners_gets_loopback_ones(tmp_path):
    conf = tmp_path / "peer.json5"
    conf.write_text('{connect: {endpoints: ["tcp/127.0.0.1:7999"]}}')
    listen = json.loads(SessionSettings(config_file=conf).zenoh_config()
                        .get_json("listen/endpoints"))
    assert listen == ["tcp/127.0.0.1:0"]
    conf.write_text('{listen: {endpoints: ["tcp/0.0.0.0:7999"]}}')
    listen = json.loads(SessionSettings(config_file=conf).zenoh_config()
                        .get_json("listen/endpoints"))
    assert listen == ["tcp/0.0.0.0:7999"]


def test_router_on_a_taken_endpoint_says_so_in_one_line(net):
    first = _start(net, "echo", "netrobot/**")
    try:
        wait_until(lambda: _hosting(net), timeout=30, what="the local bus hosted")
        router = subprocess.run(net.argv([*NETROBOT, "router"]), capture_output=True,
                                text=True, timeout=60)
    finally:
        _stop(first)
    assert router.returncode == 2
    [line] = router.stderr.splitlines()
    assert "tcp/127.0.0.1:7447" in line and "in use" in line and ".rs:" not in line
