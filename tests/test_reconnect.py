"""The bus survives its router: kill -9, restart on the same endpoint, everything resumes.

Real ``netrobot router`` processes and real Zenoh client/peer sessions with the deployed
client config (``render.client_config``): samples flow again, liveliness tokens come back
(``netrobot status``), and the recorder marks the outage as a gap in its file.
"""

import json
import threading
import time

from click.testing import CliRunner
from helpers import wait_until

from netrobot import keys
from netrobot import messages as m
from netrobot.bus.local import loopback_endpoint
from netrobot.bus.pubsub import SamplePublisher, subscribe_samples
from netrobot.bus.session import SessionSettings, open_session
from netrobot.cli import cli
from netrobot.cli.live import live_services
from netrobot.deploy import render
from netrobot.deploy.faults import RouterProcess, client_settings, router_restart_recovery
from netrobot.recording.recorder import Recorder, RecorderConfig, link_gaps, read_link_gaps

SITE = "reconnect"
RECOVERY_LIMIT_S = 5.0


def _state(i: int = 0) -> m.RobotState:
    return m.RobotState(stamp_ns=0, frame_id="world", source="r", seq=0, robot_id="r",
                        x=float(i), y=0.0, theta_rad=0.0, speaking=False, moving=False)


class _Flow:
    """A publisher thread at ~100 Hz and the arrival times of what the subscriber gets."""

    def __init__(self, pub_session, sub_session) -> None:
        key = keys.key("robot", "state", "r", site=SITE)
        self.arrivals: list[float] = []
        self.sub = subscribe_samples(sub_session, key,
                                     lambda *_: self.arrivals.append(time.monotonic()))
        self.pub = SamplePublisher(pub_session, key, m.RobotState.schema_name, source="r")
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.01):
            self.pub.put(_state(self.sent))
            self.sent += 1

    def arrived_after(self, t: float) -> bool:
        return bool(self.arrivals) and self.arrivals[-1] > t

    def first_after(self, t: float) -> float:
        return next(a for a in self.arrivals if a > t)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


def test_clients_resume_after_router_kill_9_and_restart(tmp_path):
    endpoint = loopback_endpoint()
    settings = client_settings(endpoint, site=SITE)
    output = tmp_path / "central.mcap"
    with RouterProcess(endpoint) as router:
        router.start()
        with open_session(settings) as a, open_session(settings) as b:
            recorder = Recorder(b, RecorderConfig(output=output, key_exprs=(keys.site_root(SITE),)),
                                site=SITE, instance="rec-central", health_period_s=0.2)
            with recorder:
                flow = _Flow(a, b)
                wait_until(lambda: flow.arrivals, timeout=15, what="first sample via the router")
                token = keys.liveliness_key("recorder", "rec-central", site=SITE)
                wait_until(lambda: token in live_services(a, SITE), timeout=15, what="token")

                router.kill()
                wait_until(lambda: recorder.status()[0] == "degraded", timeout=10,
                           what="recorder notices the lost link")
                assert "no link" in recorder.status()[1]
                killed_at = time.monotonic()
                time.sleep(0.3)
                assert not flow.arrived_after(killed_at + 0.2), "samples with no router?"

                restarted = router.start()
                wait_until(lambda: flow.arrived_after(restarted), timeout=RECOVERY_LIMIT_S,
                           what="samples flowing again after the restart")
                recovery_s = flow.first_after(restarted) - restarted
                wait_until(lambda: token in live_services(a, SITE), timeout=RECOVERY_LIMIT_S,
                           what="recorder's liveliness token after the restart")
                wait_until(lambda: recorder.status()[0] == "ok", timeout=RECOVERY_LIMIT_S,
                           what="recorder linked again")
                flow.stop()
    startup_s = router.running_at - router.started_at
    print(f"router restart -> first sample: {recovery_s:.3f} s (start-up {startup_s:.3f} s)")
    assert 0 < recovery_s < startup_s + RECOVERY_LIMIT_S  # a loaded machine starts slowly

    [gap] = read_link_gaps(recorder.writer.paths)
    assert gap.recorder == "rec-central" and gap.reason == "link_lost"
    assert gap.ended_by == "link_restored" and gap.remote.startswith("router/")
    assert 0.3 < gap.duration_s < 10
    assert recorder.counters["link_gaps"] == 1

    result = CliRunner().invoke(cli, ["info", "--json", str(output)])
    assert result.exit_code == 0, result.output
    info = json.loads(result.output)
    [shown] = info["link_gaps"]
    assert shown["reason"] == "link_lost" and shown["until_ns"] > shown["since_ns"]
    state = next(c for c in info["channels"] if c["topic"].endswith("/robot/state/r"))
    assert state["seq_missing"] > 0, "samples published while the router was down are missing"
    text = CliRunner().invoke(cli, ["info", str(output)]).output
    assert "link gaps" in text and "link_lost" in text


def _peer_settings(endpoint: str) -> SessionSettings:
    retry = json.dumps(render.RETRY)
    return SessionSettings(mode="peer", connect=(endpoint,), listen=("tcp/127.0.0.1:0",),
                           site=SITE, overrides=(f"connect/retry:{retry}",))


def test_services_started_before_the_router_link_when_it_comes(tmp_path):
    endpoint = loopback_endpoint()
    opened: list = []
    with RouterProcess(endpoint) as router:
        # a client blocks in open until a router is there (connect timeout -1) ...
        client = threading.Thread(
            target=lambda: opened.append(open_session(client_settings(endpoint, site=SITE))),
            daemon=True,
        )
        client.start()
        # ... a peer opens at once and links when the router appears
        with open_session(_peer_settings(endpoint)) as peer:
            recorder = Recorder(peer, RecorderConfig(output=tmp_path / "early.mcap",
                                                     key_exprs=(keys.site_root(SITE),)),
                                site=SITE, instance="rec-early")
            with recorder:
                time.sleep(0.3)
                assert not opened, "a client opened with no router"
                assert recorder.status()[0] == "degraded", recorder._link.transports
                router.start()
                client.join(timeout=15)
                assert opened, "the client never opened"
                with opened[0] as session:
                    pub = SamplePublisher(session, keys.key("robot", "state", "r", site=SITE),
                                          m.RobotState.schema_name, source="r")

                    def recorded() -> bool:
                        pub.put(_state())
                        return recorder.counters["received"] > 0

                    wait_until(recorded, timeout=15, what="client -> router -> peer recorder")
                # the transport event that closes the gap may trail the first sample
                wait_until(lambda: recorder.status()[0] != "degraded", timeout=15,
                           what="the recorder sees its link")
    [gap] = read_link_gaps(recorder.writer.paths)
    assert gap.reason == "not_linked_at_start" and gap.ended_by == "link_restored"


def test_router_restart_recovery_reports_seconds():
    result = router_restart_recovery(site=SITE, down_s=0.2)
    print(f"router restart recovery: {result}")
    assert result.router_start_s > 0
    assert 0 < result.sample_s < result.router_start_s + RECOVERY_LIMIT_S
    assert 0 < result.liveliness_s < result.router_start_s + RECOVERY_LIMIT_S


def test_link_gap_records_pair_up_and_count_once():
    open_rec = {"recorder": "r", "gap": "1", "state": "open", "since_ns": "10", "until_ns": "",
                "reason": "link_lost", "remote": "router/x"}
    closed = {**open_rec, "state": "closed", "until_ns": "30", "ended_by": "link_restored"}
    other = {**open_rec, "recorder": "s", "since_ns": "5"}
    gaps = link_gaps([("netrobot.gap", open_rec), ("netrobot.drops", {"count": "1"}),
                      ("netrobot.gap", closed), ("netrobot.gap", closed), ("netrobot.gap", other)])
    assert [(g.recorder, g.since_ns, g.until_ns) for g in gaps] == [("s", 5, None), ("r", 10, 30)]
    assert gaps[1].duration_s == 2e-8 and gaps[0].duration_s is None
