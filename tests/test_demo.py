"""`netrobot demo --quick` as a user runs it: a subprocess on a fresh cache, every service its
own process; the transcript, the recording and the plot it leaves behind. While it runs, the
bus it uses is the local one: only loopback sockets listen, commands with no session flags
see it, and a raw Zenoh client at the documented endpoint gets its samples.

The demo runs in a private network namespace (:class:`helpers.PrivateNetwork`): its bus is
the machine-wide tcp/127.0.0.1:7447, which other test suites on this machine use too."""

import json
import os
import subprocess
import sys
import threading

from helpers import PrivateNetwork, wait_until

from netrobot import codec
from netrobot.messages import AsrUtterance, PersonTrack, RobotAction, RobotState
from netrobot.recording.reader import read_messages


def test_quick_demo_serves_a_customer_records_and_plots(tmp_path):
    out, plot = tmp_path / "recordings", tmp_path / "demo.png"
    env = {**os.environ, "NETROBOT_CACHE": str(tmp_path / "cache"), "COLUMNS": "200"}
    errors = tmp_path / "demo.stderr"
    with PrivateNetwork() as net, errors.open("w") as stderr:
        proc = subprocess.Popen(
            net.argv([sys.executable, "-m", "netrobot", "demo", "--quick", "-o", str(out),
                      "--plot", str(plot)]),
            stdout=subprocess.PIPE, stderr=stderr, text=True, env=env)
        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
        reader.start()
        try:
            wait_until(lambda: any("services up" in line for line in lines) or
                       proc.poll() is not None, timeout=240, what="the demo's services")
            _check_the_running_demos_bus(net)
            proc.wait(timeout=240)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        reader.join(timeout=10)
    stdout, err = "".join(lines), errors.read_text()
    assert proc.returncode == 0, stdout[-3000:] + err[-3000:]
    # trained from scratch on the fresh cache, services up, a transcript of scenes
    assert "simulating 30 human-human interactions" in stdout
    assert "services up on the local bus tcp/127.0.0.1:7447" in stdout
    scenes = [line for line in stdout.splitlines() if " customer " in line and " robot " in line]
    assert len(scenes) >= 3, stdout
    assert any("walks from DOOR" in line for line in scenes), stdout
    assert any("\u201c" in line.split(" robot ", 1)[1] for line in scenes), stdout  # it spoke
    # everything recorded
    [recording] = list(out.glob("*.mcap"))
    assert f"wrote {recording}" in stdout
    seen: dict[type, list] = {}
    for msg in read_messages([recording]):
        sample = codec.decode_json(msg.data, msg.schema_name) if msg.schema_name else None
        if sample is not None:
            seen.setdefault(type(sample), []).append((msg.topic, sample))
    assert any(s.speaker_role == "customer" for _, s in seen[AsrUtterance])
    assert seen[RobotAction] and all(s.robot_id == "robot-1" for _, s in seen[RobotAction])
    assert any(s.moving for _, s in seen[RobotState])
    robot_tracks = [s for topic, s in seen[PersonTrack] if s.agent_id == "robot-1"]
    assert robot_tracks and {s.role for s in robot_tracks} == {"robot"}
    assert any("/truth/track/" in topic for topic, s in seen[PersonTrack]
               if s.agent_id == "robot-1")  # the simulated sensors see the robot
    # and the plot
    assert plot.is_file() and plot.read_bytes()[:4] == b"\x89PNG"
    assert f"wrote {plot}" in stdout
    info = subprocess.run([sys.executable, "-m", "netrobot", "info", str(recording)],
                          capture_output=True, text=True, timeout=60)
    assert info.returncode == 0 and "behaviour/action/robot-1" in info.stdout


FOREIGN_CLIENT = """
import sys, threading, zenoh
conf = zenoh.Config()
conf.insert_json5("mode", '"client"')
conf.insert_json5("connect/endpoints", '["tcp/127.0.0.1:7447"]')
got = threading.Event()
keys = []
with zenoh.open(conf) as session:
    session.declare_subscriber("netrobot/**", lambda s: (keys.append(str(s.key_expr)), got.set()))
    got.wait(60)
print(keys[0] if keys else "nothing")
"""


def _check_the_running_demos_bus(net: PrivateNetwork) -> None:
    """Only loopback listens; topics/status with no flags and a raw client see the demo."""
    listening = net.listening()
    assert "127.0.0.1:7447" in listening, listening
    assert all(a.startswith(("127.0.0.1:", "[::1]:")) for a in listening), listening
    # at once, so that on a loaded machine all three still meet the running demo
    commands = {
        "topics": [sys.executable, "-m", "netrobot", "topics", "--duration", "3"],
        "status": [sys.executable, "-m", "netrobot", "status", "--json"],
        "client": [sys.executable, "-c", FOREIGN_CLIENT],
    }
    procs = {name: subprocess.Popen(net.argv(argv), stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True)
             for name, argv in commands.items()}
    outputs = {name: proc.communicate(timeout=90) for name, proc in procs.items()}
    (out, err), code = outputs["topics"], procs["topics"].returncode
    assert code == 0 and "netrobot/camera-shop/" in out, err
    out, _ = outputs["status"]
    services = {row["service"] for row in json.loads(out)["services"]}
    assert {"recorder", "behaviour", "robot"} <= services, out
    out, err = outputs["client"]
    assert out.startswith("netrobot/camera-shop/"), out + err
