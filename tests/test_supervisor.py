"""The supervisor behind ``netrobot up``: backoff policy, restarts, logs, ordered stop, and a
real ``netrobot up`` running a router, a recorder and the robot."""

import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest
import zenoh
from helpers import wait_until

from netrobot.bus.local import free_port
from netrobot.deploy.supervisor import Backoff, Supervisor
from netrobot.deploy.topology import HostSpec, ServiceSpec, Topology
from netrobot.errors import ConfigError

PY = sys.executable


# -- backoff policy -------------------------------------------------------------------------

def test_backoff_doubles_up_to_the_cap():
    b = Backoff()
    delays, previous = [], None
    for _ in range(10):
        previous = b.delay(previous, ran_s=0.1)
        delays.append(previous)
    assert delays == [0.5, 1, 2, 4, 8, 16, 30, 30, 30, 30]


def test_backoff_resets_after_a_stable_run():
    b = Backoff(initial_s=1, factor=3, max_s=20, stable_s=5)
    assert b.delay(None, 0) == 1
    assert b.delay(1, 4.9) == 3
    assert b.delay(9, 4.9) == 20  # capped
    assert b.delay(20, 5.0) == 1  # ran stably: start over
    assert b.delay(20, 3600) == 1


def test_backoff_rejects_nonsense():
    with pytest.raises(ConfigError):
        Backoff(initial_s=5, max_s=1)
    with pytest.raises(ConfigError):
        Backoff(factor=0.5)


# -- supervisor with plain commands ---------------------------------------------------------

def topology(*services: ServiceSpec, port: int = 7447) -> Topology:
    return Topology(site="sup", router="here",
                    hosts={"here": HostSpec(address="127.0.0.1", port=port,
                                            services=list(services))})


def scripted(scripts: dict[str, str], seen: list | None = None):
    """argv_for: run each service's Python one-liner (and remember its config)."""
    def argv_for(service: ServiceSpec, config) -> list[str]:
        if seen is not None:
            seen.append((service.name, config))
        return [PY, "-c", scripts[service.name]]
    return argv_for


def test_crashing_child_is_restarted_with_growing_delays_and_logged(tmp_path):
    topo = topology(ServiceSpec(name="crash", command="crash"),
                    ServiceSpec(name="steady", command="steady"))
    sup = Supervisor(topo, "here", tmp_path, backoff=Backoff(0.2, 2, 0.8, 30), max_log_bytes=600,
                     argv_for=scripted({"crash": "import sys; print('boom'); sys.exit(3)",
                                        "steady": "import time; time.sleep(120)"}))
    with sup:
        steady_pid = sup.status()[1]["pid"]
        wait_until(lambda: sup.restarts["crash"] >= 4, timeout=60, what="four restarts")
        status = {row["service"]: row for row in sup.status()}
        assert status["steady"]["running"] and status["steady"]["pid"] == steady_pid
        assert status["steady"]["restarts"] == 0  # a crashing neighbour changes nothing
    crash = [e for e in sup.events if e.service == "crash"]
    exits = [e for e in crash if e.kind == "exit"]
    assert all(e.code == 3 for e in exits)
    assert [e.delay_s for e in exits[:4]] == [0.2, 0.4, 0.8, 0.8]
    starts = [e for e in crash if e.kind == "start"]
    for exit_, next_start in zip(exits[:4], starts[1:5], strict=True):
        assert next_start.t - exit_.t >= exit_.delay_s - 0.01
    logs = tmp_path / "logs"
    log = (logs / "crash.log.1").read_text() + (logs / "crash.log").read_text()
    assert (logs / "crash.log.1").stat().st_size > 600  # rotated once it grew past the limit
    assert log.count("boom") >= 2
    assert log.count("supervisor: crash: start pid=") >= 2
    assert "supervisor: crash: exit" in log and "code=3" in log and "restart in 0.8 s" in log
    assert "supervisor: steady: stop" in (logs / "steady.log").read_text()


def test_a_stable_run_resets_the_delay(tmp_path):
    topo = topology(ServiceSpec(name="flaky", command="flaky"))
    sup = Supervisor(topo, "here", tmp_path, backoff=Backoff(0.1, 4, 10, stable_s=0.3),
                     argv_for=scripted({"flaky": "import time, sys; time.sleep(0.5); "
                                                 "sys.exit(1)"}))
    with sup:
        wait_until(lambda: sup.restarts["flaky"] >= 2, timeout=60, what="two restarts")
        assert sup.status()[0]["delays_s"][:2] == [0.1, 0.1]


def test_one_shot_job_env_and_configs(tmp_path):
    seen: list = []
    topo = topology(ServiceSpec(name="job", command="job", restart=False,
                                env={"NETROBOT_SUP_TEST": "forty-two"}),
                    ServiceSpec(name="router", command="router"))
    script = "import os; print('value', os.environ['NETROBOT_SUP_TEST'], os.environ['HOME'])"
    sup = Supervisor(topo, "here", tmp_path / "state",
                     argv_for=scripted({"job": script, "router": "import time; time.sleep(60)"},
                                       seen))
    with sup:
        wait_until(lambda: any(e.kind == "exit" for e in sup.events), timeout=30,
                   what="the job's exit")
        time.sleep(0.3)
        job = sup.status()[1]
        assert job["service"] == "job" and not job["running"]
        assert job["last_exit_code"] == 0 and job["restarts"] == 0
        assert job["restart_in_s"] is None
    log = (tmp_path / "state" / "logs" / "job.log").read_text()
    assert f"value forty-two {os.environ['HOME']}" in log  # its env over the supervisor's
    assert "(restart: false)" in log
    # the router starts first, on the router config; the configs are real Zenoh configs
    assert [name for name, _ in seen] == ["router", "job"]
    assert seen[0][1].name == "router.json5" and seen[1][1].name == "client.json5"
    for name in ("client.json5", "router.json5"):
        path = tmp_path / "state" / name
        json.loads(path.read_text())
        zenoh.Config.from_file(str(path))
    assert json.loads((tmp_path / "state" / "client.json5").read_text())["mode"] == "client"


def test_stop_order_and_sigkill_after_the_timeout(tmp_path):
    stubborn = ("import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); "
                "print('re' + 'ady', flush=True); time.sleep(120)")
    polite = "import time; print('re' + 'ady', flush=True); time.sleep(120)"
    topo = topology(ServiceSpec(name="a", command="a"), ServiceSpec(name="stubborn", command="b"),
                    ServiceSpec(name="router", command="router"))
    sup = Supervisor(topo, "here", tmp_path, stop_timeout_s=1.0,
                     argv_for=scripted({"a": polite, "stubborn": stubborn, "router": polite}))
    sup.start()
    pids = [row["pid"] for row in sup.status()]
    logs = tmp_path / "logs"
    wait_until(lambda: all("ready" in (logs / f"{n}.log").read_text()  # not in the argv
                           for n in ("a", "stubborn", "router")), timeout=30,
               what="children ready")
    sup.stop()
    stops = [e for e in sup.events if e.kind == "stop"]
    assert [e.service for e in stops] == ["stubborn", "a", "router"]
    codes = {e.service: e.code for e in stops}
    assert codes == {"stubborn": -signal.SIGKILL, "a": -signal.SIGTERM,
                     "router": -signal.SIGTERM}
    assert "killed after 1 s" in (logs / "stubborn.log").read_text()
    assert not any(_alive(pid) for pid in pids)
    assert sup.restarts == {"router": 0, "a": 0, "stubborn": 0}


def test_config_dir_is_used_as_rendered(tmp_path):
    rendered = tmp_path / "out" / "here"
    rendered.mkdir(parents=True)
    seen: list = []
    topo = topology(ServiceSpec(name="job", command="job", restart=False))
    with pytest.raises(ConfigError, match=r"client\.json5"):
        Supervisor(topo, "here", tmp_path / "state", config_dir=tmp_path / "out").start()
    (rendered / "client.json5").write_text('{mode: "client"}\n')
    sup = Supervisor(topo, "here", tmp_path / "state", config_dir=tmp_path / "out",
                     argv_for=scripted({"job": "pass"}, seen))
    with sup:
        pass
    assert seen == [("job", (rendered / "client.json5").resolve())]
    assert not (tmp_path / "state" / "client.json5").exists()  # nothing fresh written


def test_a_command_that_cannot_start_is_retried(tmp_path):
    topo = topology(ServiceSpec(name="missing", command="missing"))
    sup = Supervisor(topo, "here", tmp_path, backoff=Backoff(0.05, 2, 0.2, 10),
                     argv_for=lambda s, c: [str(tmp_path / "no-such-program")])
    with sup:
        wait_until(lambda: sup.restarts["missing"] >= 2, timeout=30, what="retries")
    assert "spawn_failed" in (tmp_path / "logs" / "missing.log").read_text()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


# -- the real thing: netrobot up --------------------------------------------------------------

def test_netrobot_up_runs_router_recorder_and_robot(tmp_path):
    import msgspec

    from netrobot.shop.site import load_site, write_site

    port = free_port()
    site = "uptest"
    recordings = tmp_path / "recordings"
    # the topology names its site by a file beside it, as an installation would
    write_site(msgspec.structs.replace(load_site("camera-shop"), name=site),
               tmp_path / "uptest-site.yaml")
    (tmp_path / "shop.yaml").write_text(f"""
site: uptest-site.yaml
router: box
hosts:
  box:
    address: 127.0.0.1
    port: {port}
    services:
      - {{name: recorder, command: record, args: ["-o", "{recordings}"]}}
      - {{name: router, command: router}}
      - {{name: robot, command: robot, args: ["--id", "robot-1", "--no-espeak"]}}
""")
    state = tmp_path / "state"
    proc = subprocess.Popen([PY, "-m", "netrobot", "up", str(tmp_path / "shop.yaml"),
                             "--host", "box", "--state-dir", str(state)],
                            stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
    reader.start()
    try:
        wait_until(lambda: sum(" start pid=" in line for line in lines) >= 3, timeout=60,
                   what="three services started")
        starts = [line for line in lines if " start pid=" in line]
        assert [line.split()[1] for line in starts] == ["router:", "recorder:", "robot:"]
        pids = [int(line.split("pid=")[1].split()[0]) for line in starts]

        def live() -> set[str]:
            out = subprocess.run(
                [PY, "-m", "netrobot", "status", "--json", "--wait", "1.5",
                 "-e", f"tcp/127.0.0.1:{port}", "--mode", "client", "--site", site],
                capture_output=True, text=True, timeout=60)
            if out.returncode != 0:
                return set()
            return {row["service"] for row in json.loads(out.stdout)["services"]}

        wait_until(lambda: {"recorder", "robot"} <= live(), timeout=90,
                   what="recorder and robot live through the router")
        # the router dies: it is restarted and the clients reconnect to it
        os.kill(pids[0], signal.SIGKILL)
        wait_until(lambda: sum(" start pid=" in line for line in lines) >= 4, timeout=60,
                   what="the router restarted")
        restart = [line for line in lines if " start pid=" in line][3]
        assert restart.split()[1] == "router:"
        pids.append(int(restart.split("pid=")[1].split()[0]))
        wait_until(lambda: {"recorder", "robot"} <= live(), timeout=90,
                   what="recorder and robot back through the new router")
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)
        reader.join(timeout=10)
    text = "".join(lines)
    assert proc.returncode == 0, text
    stops = [line.split()[1] for line in lines if " stop pid=" in line]
    assert stops == ["robot:", "recorder:", "router:"], text
    exits = [line for line in lines if " exit pid=" in line]
    assert len(exits) == 1 and "router: exit" in exits[0] and "signal=SIGKILL" in exits[0]
    assert "restart in 0.5 s" in exits[0]
    assert "all services stopped" in text
    wait_until(lambda: not any(_alive(pid) for pid in pids), timeout=10, what="no orphans")
    assert list(recordings.glob("*.mcap")), "the recorder wrote its file"
    for name in ("router", "recorder", "robot"):
        log = (state / "logs" / f"{name}.log").read_text()
        assert f"supervisor: {name}: start pid=" in log and f"supervisor: {name}: stop" in log
    router_log = (state / "logs" / "router.log").read_text()
    assert "running" in router_log  # the child's own stderr went to its log
    assert json.loads((state / "router.json5").read_text())["listen"]["endpoints"] == [
        f"tcp/127.0.0.1:{port}"]
