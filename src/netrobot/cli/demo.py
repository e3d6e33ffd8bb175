"""``netrobot demo``: the robot as the shopkeeper, end to end, on the embedded default.

1. Training interactions: human-human shop days from the simulator
   (:func:`~netrobot.sim.batch.simulate_to_mcap`), cached under ``~/.cache/netrobot/demo``
   (``$NETROBOT_CACHE`` overrides) by scenario, count and seed.
2. A :class:`~netrobot.learning.model.ShopkeeperModel` trained on them, cached by the
   content of the recording.
3. Every service as its own process on the machine's local bus (the embedded default,
   :data:`~netrobot.bus.session.LOCAL_BUS`, loopback only, no multicast), so ``netrobot
   echo``, ``topics``, ``status`` and ``view`` in another terminal see it with no flags:
   the recorder, segmentation, formations, behaviour and the robot (``netrobot robot``: a
   simulated body without hardware), all given the site as a site file, and the simulated
   shop with robot-served customers (:class:`~netrobot.sim.robot_world.RobotWorld`,
   ``python -m netrobot.demo.world``).
4. A live transcript like the paper's Table I (per scene: the customer's speech and motion,
   the robot's speech and motion), everything recorded to ``recordings/``, and a plot of the
   trajectories.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import click

from netrobot.cli.options import console
from netrobot.cli.paths import OUTPUT_DIR, OUTPUT_FILE
from netrobot.shop.site import Site, write_site

if TYPE_CHECKING:
    from netrobot.sim.scenario import Scenario

ROBOT_ID = "robot-1"
SERVICES = ("recorder", "segmentation", "formation", "behaviour", "gestures", "robot")


def cache_dir() -> Path:
    root = os.environ.get("NETROBOT_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "netrobot"


def _digest(*paths: Path) -> str:
    h = hashlib.sha256()
    for path in paths:
        with path.open("rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()[:16]


def _sources(package) -> list[Path]:
    """A package's Python sources: what a cached artefact it made depends on."""
    return sorted(Path(package.__file__).parent.rglob("*.py"))


def _training_code() -> list[Path]:
    """The learning package's sources: a model cached by an older trainer is retrained."""
    import netrobot.learning

    return _sources(netrobot.learning)


def training_set(shop: Scenario, interactions: int, seed: int, echo) -> Path:
    """The cached training recording (simulated on first use), keyed by the scenario's
    content and the simulator's code."""
    import msgspec

    import netrobot.sim
    from netrobot.sim.batch import simulate_to_mcap

    h = hashlib.sha256(msgspec.json.encode(shop))
    h.update(f"{interactions}/{seed}/skeletons/{_digest(*_sources(netrobot.sim))}".encode())
    name = f"train-{shop.name}-{interactions}-{seed}-{h.hexdigest()[:8]}.mcap"
    path = cache_dir() / "demo" / name
    if path.is_file():
        echo(f"training interactions: cached {path}")
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    echo(f"simulating {interactions} human-human interactions -> {path}")
    partial = path.with_suffix(".partial.mcap")
    result = simulate_to_mcap(shop, partial, interactions=interactions, seed=seed,
                              progress=False, skeletons=True)
    [written] = result.paths
    written.rename(path)
    return path


def body_model(site: Site, echo) -> Path:
    """The gesture models of simulated users (as a site's lessons would train them), cached
    by the site and the perception and simulator code."""
    import msgspec

    import netrobot.perception
    import netrobot.sim

    h = hashlib.sha256(msgspec.json.encode(site))
    h.update(_digest(*_sources(netrobot.perception), *_sources(netrobot.sim)).encode())
    directory = cache_dir() / "demo" / f"body-{h.hexdigest()[:12]}"
    if (directory / "gestures.pkl").is_file():
        echo(f"gesture model: cached {directory}")
        return directory
    from netrobot.demo.body import simulated_recognizer
    from netrobot.perception.body_model import BodyModel

    echo("training the gesture models on simulated users")
    t0 = time.perf_counter()
    recognizer = simulated_recognizer(site, n_users=6, per=3, n_iter=15)
    tmp = directory.with_name(directory.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    BodyModel(recognizer, manifest={"trained_on": "simulated users", "users": 6}).save(tmp)
    shutil.rmtree(directory, ignore_errors=True)
    tmp.rename(directory)
    echo(f"gesture models trained in {time.perf_counter() - t0:.1f} s")
    return directory


def trained_model(recording: Path, site: Site, echo, body: Path | None = None) -> Path:
    """The model trained on ``recording`` (with ``body``: its skeletons' gestures too),
    cached by the recording's and the trainer's content."""
    from netrobot.learning.model import ShopkeeperModel, read_inputs

    key = [recording, *_training_code()] + ([body / "gestures.pkl"] if body else [])
    directory = cache_dir() / "demo" / f"model-{_digest(*key)}"
    if (directory / "manifest.json").is_file() or any(directory.glob("*.json")):
        echo(f"model: cached {directory}")
        return directory
    echo(f"training the shopkeeper model on {recording.name}")
    t0 = time.perf_counter()
    cues = None
    if body is not None:
        from netrobot.cli.body import recording_cues
        from netrobot.perception.body_model import BodyModel

        recognizer = BodyModel.load(body).gestures
        cues = lambda files: recording_cues(files, recognizer, site,  # noqa: E731
                                            track_kind="truth")
    data = read_inputs([str(recording)], site, progress=False, cues=cues)
    model = ShopkeeperModel(kind="improved", site=site.name, stops=data.stops,
                            products=site.products).fit(data.rows)
    tmp = directory.with_name(directory.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    model.save(tmp, name="demo", inputs=[str(recording)])
    shutil.rmtree(directory, ignore_errors=True)
    tmp.rename(directory)
    echo(f"trained on {len(data.rows)} action pairs in {time.perf_counter() - t0:.1f} s")
    return directory


DEFAULT_STOP_TIMEOUT_S = 20.0
STOP_TIMEOUT_S = {"recorder": 120.0}
"""Seconds a process gets after SIGINT before SIGKILL. Generous: on a loaded machine a
recorder may need many seconds to compress and write what it still holds."""


class Processes:
    """Child processes, stopped (SIGINT, then SIGKILL) in reverse order."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.procs: list[tuple[str, subprocess.Popen]] = []

    def start(self, name: str, args: list[str]) -> subprocess.Popen:
        log = (self.log_dir / f"{name}.log").open("wb")
        proc = subprocess.Popen([sys.executable, *args], stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        self.procs.append((name, proc))
        return proc

    def check(self) -> None:
        for name, proc in self.procs:
            if proc.poll() is not None and proc.returncode != 0:
                tail = (self.log_dir / f"{name}.log").read_text(errors="replace")[-2000:]
                raise click.ClickException(f"{name} exited with {proc.returncode}:\n{tail}")

    def stop(self) -> None:
        """Interrupt every process, then wait for each: the recorder longest, because the
        recording is only readable once it has written its last chunks and its footer."""
        for _, proc in reversed(self.procs):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for name, proc in reversed(self.procs):
            timeout_s = STOP_TIMEOUT_S.get(name, DEFAULT_STOP_TIMEOUT_S)
            try:
                proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                click.echo(f"{name} did not stop within {timeout_s:.0f} s of SIGINT: killed",
                           err=True)
                proc.kill()
                proc.wait()


def _alive(session, site: str) -> set[str]:
    from netrobot import keys

    names = set()
    for reply in session.liveliness().get(keys.liveliness_expr(site), timeout=1.0):
        with contextlib.suppress(Exception):
            names.add(str(reply.ok.key_expr).split("/")[4])
    return names


def _cells(scene) -> tuple[str, str, str]:
    def join(speech: str | None, motion: str | None) -> str:
        said = f"\u201c{speech}\u201d" if speech else None
        return " / ".join(x for x in (said, motion) if x) or "-"

    return (f"{scene.t_s:6.1f}", join(scene.customer_speech, scene.customer_motion),
            join(scene.robot_speech, scene.robot_motion))


def run_demo(output: Path, *, customers: int, interactions: int, speed: float, seed: int,
             scenario: str = "camera-shop", plot: Path | None = None) -> dict:
    from rich.markup import escape
    from rich.table import Table

    from netrobot.bus.session import LOCAL_BUS, SessionSettings, open_session
    from netrobot.demo.transcript import Transcript
    from netrobot.sim.plot import plot_trajectories
    from netrobot.sim.robot_world import load_frames
    from netrobot.sim.scenario import load_scenario

    out = console()
    echo = out.print
    shop = load_scenario(scenario)
    site = shop.site.name
    started = time.monotonic()
    body_dir = body_model(shop.site, echo)
    model_dir = trained_model(training_set(shop, interactions, seed + 1000, echo),
                              shop.site, echo, body_dir)
    output.mkdir(parents=True, exist_ok=True)
    run_dir = output / f"demo-{time.strftime('%Y%m%d-%H%M%S')}"
    run_dir.mkdir(parents=True, exist_ok=True)
    # the services read the site as a deployment would: from a site file
    site_file = write_site(shop.site, run_dir / "site.yaml")

    def endpoints() -> list[str]:
        # no session flags: every process joins the local bus
        return ["--site", str(site_file)]

    procs = Processes(run_dir)
    frames_path = run_dir / "frames.msgpack"
    rows: list = []
    transcript = Transcript()
    try:
        procs.start("recorder", ["-m", "netrobot", "record", "-o", str(output),
                                 *endpoints()])
        for name, command in (("segmentation", "segments"), ("formation", "formations"),
                              ("behaviour", "behave")):
            extra = ["--robot-id", ROBOT_ID] if command == "behave" else []
            procs.start(name, ["-m", "netrobot", command, "--model", str(model_dir),
                               "--tracks", "truth", "--speed", str(speed), *extra,
                               *endpoints()])
        procs.start("gestures", ["-m", "netrobot", "gestures", "--model", str(body_dir),
                                 "--tracks", "truth", "--speed", str(speed), *endpoints()])
        procs.start("robot", ["-m", "netrobot", "robot", "--model", str(model_dir),
                              "--speed", str(speed), "--id", ROBOT_ID, "--no-espeak",
                              *endpoints()])
        with open_session(SessionSettings(site=site)) as session:
            deadline = time.monotonic() + 60
            while not set(SERVICES) <= _alive(session, site):
                procs.check()
                if time.monotonic() > deadline:
                    missing = set(SERVICES) - _alive(session, site)
                    raise click.ClickException(f"services did not start: {sorted(missing)}")
                time.sleep(0.2)
            echo(f"services up on the local bus {LOCAL_BUS}: {', '.join(SERVICES)}")
            table = Table(title=f"{customers} customer(s), the robot as shopkeeper",
                          show_lines=False)
            for col in ("t (s)", "customer: speech / motion", "robot: speech / motion"):
                table.add_column(col)
            def live(scene) -> None:
                cells = _cells(scene)
                rows.append(cells)
                echo(f"{cells[0]}  [cyan]customer[/cyan] {escape(cells[1])}"
                     f"  [magenta]robot[/magenta] {escape(cells[2])}")

            transcript.on_scene = live
            transcript.attach(session, site)
            echo("[bold]scene transcript[/bold] (t, customer, robot)")
            world = procs.start("world", [
                "-m", "netrobot.demo.world", "--customers", str(customers),
                "--seed", str(seed), "--speed", str(speed), "--scenario", scenario,
                "--robot-id", ROBOT_ID, "--frames", str(frames_path),
                *endpoints()[:-2]])
            while world.poll() is None:
                procs.check()
                time.sleep(0.2)
            if world.returncode != 0:
                procs.check()
            time.sleep(1.0)  # the last replies and the recorder's last chunk
            transcript.detach()
        for row in rows:
            table.add_row(*row)
        echo(table)
    finally:
        procs.stop()
    recordings = sorted(p for p in output.glob("*.mcap")
                        if p.stat().st_mtime >= time.time() - (time.monotonic() - started) - 5)
    plot = plot or run_dir / "interaction.png"
    if frames_path.is_file():
        plot_trajectories(shop.site, load_frames(frames_path), plot,
                          title=f"{scenario}: {customers} customer(s) served by the robot")
        echo(f"wrote {plot}")
    for path in recordings:
        echo(f"wrote {path}")
    echo(f"demo took {time.monotonic() - started:.0f} s")
    return {"scenes": transcript.scenes, "recordings": recordings, "plot": plot}


@click.command()
@click.option("-o", "--output", type=OUTPUT_DIR, default=Path("recordings"),
              show_default=True, help="Directory for the recording, logs and the plot.")
@click.option("--customers", type=int, default=3, show_default=True,
              help="Customers the robot serves.")
@click.option("--interactions", type=int, default=200, show_default=True,
              help="Simulated human-human interactions to train on (cached).")
@click.option("--speed", type=float, default=3.0, show_default=True,
              help="Simulated time per wall-clock second.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--scenario", default="camera-shop", show_default=True,
              help="The simulated shop: a shipped scenario's name or a scenario file.")
@click.option("--quick", is_flag=True,
              help="For CI: 1 customer, a small training set, a fast time scale.")
@click.option("--plot", type=OUTPUT_FILE, default=None,
              help="Where to write the trajectory plot (default: in the run's directory).")
def demo(output: Path, customers: int, interactions: int, speed: float, seed: int, scenario: str,
         quick: bool, plot: Path | None) -> None:
    """The robot as the shopkeeper: train on simulated human-human interactions, start every
    service as a process on loopback, serve simulated customers; print the scenes, record
    everything and plot the trajectories."""
    if quick:
        customers, interactions, speed = 1, min(interactions, 20), max(speed, 6.0)
    run_demo(output, customers=customers, interactions=interactions, speed=speed, seed=seed,
             scenario=scenario,
             plot=plot)


COMMANDS = [demo]
