"""simulate: the camera-shop simulator, to MCAP (batch) or onto the live bus."""

from __future__ import annotations

from pathlib import Path

import click

from netrobot.bus.session import SessionSettings, open_session
from netrobot.cli.options import service_options, session_options, stop_event
from netrobot.cli.paths import OUTPUT_FILE
from netrobot.recording.writer import check_output
from netrobot.shop.site import load_site
from netrobot.sim.scenario import builtin_scenarios, load_scenario


@click.command()
@click.option(
    "--scenario",
    default="camera-shop",
    show_default=True,
    help=f"A shipped scenario ({', '.join(builtin_scenarios())}) or a YAML file.",
)
@click.option(
    "-n",
    "--interactions",
    type=int,
    default=10,
    show_default=True,
    help="Customer visits to simulate.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Same seed, same data.")
@click.option(
    "-o",
    "--output",
    type=click.Path(path_type=Path),
    default=Path("recordings/simulated.mcap"),
    show_default=True,
    help="A .mcap file, or a directory (batch mode).",
)
@click.option(
    "--depth/--no-depth",
    default=False,
    show_default=True,
    help="Render ceiling depth frames (slower; ground-truth tracks are always there).",
)
@click.option(
    "--sensors",
    type=click.Choice(["model", "depth", "none"]),
    default="model",
    show_default=True,
    help="What the tracks come from: the detection-level sensor model through the real "
    "tracker; rendered depth (only sensors with someone in view, on every core) through the "
    "real detector and tracker; none (the simulator's own samples only, no perception/track).",
)
@click.option("--perceive", is_flag=True, help="Short for --sensors depth.")
@click.option("--workers", type=click.IntRange(min=0), default=0, show_default=True,
              help="--sensors depth: detector processes (0: one per core).")
@click.option(
    "--skeletons/--no-skeletons",
    default=False,
    show_default=True,
    help="Also body-tracking skeletons (perception/skeleton/<sensor>): heads, arms, gestures.",
)
@click.option("--rate-hz", type=float, help="Track and frame rate (default 10, 30 with --depth).")
@click.option("--installation-error", is_flag=True,
              help="Render depth from sensor poses off the site file's by a seeded installation "
                   "error (5 cm in x, y and height, 2 deg in yaw, standard deviations), as in a "
                   "shop before calibration.")
@click.option(
    "--plot",
    "plot_path",
    type=OUTPUT_FILE,
    help="Also draw trajectories and stops over the floor plan to this PNG.",
)
@click.option("--live", is_flag=True, help="Publish on the bus instead of writing a file.")
@click.option(
    "--speed",
    type=float,
    default=1.0,
    show_default=True,
    help="Live mode: times real time (0 = as fast as possible).",
)
@click.option("--site", default=None, metavar="NAME|FILE",
              help="Simulate the scenario's people in this site (a shipped site's name or a "
                   "site file; default: the scenario's own site).")
@service_options(speed=False)
@session_options(site=False)
def simulate(
    scenario: str,
    interactions: int,
    seed: int,
    output: Path,
    depth: bool,
    sensors: str,
    perceive: bool,
    workers: int,
    skeletons: bool,
    rate_hz: float | None,
    installation_error: bool,
    plot_path: Path | None,
    live: bool,
    speed: float,
    site: str | None,
    settings: SessionSettings,
    service: dict,
) -> None:
    """Simulate human-human shop interactions with sensors, phones and ground truth.

    Batch (default): write N interactions to MCAP, put through the real perception (see
    --sensors): the recording has perception/track and speech/association as a shop's
    would, beside the ground truth that only scores. Live (--live): publish depth frames,
    phone utterances and ground truth (netrobot/<site>/truth/**) on the bus, as the real
    shop would, on the site's keys.
    """
    if not live:
        check_output(output)
    shop = load_scenario(scenario)
    if site is not None:
        shop = shop.in_site(load_site(site))
    if live:
        _run_live(shop, interactions, seed, depth, rate_hz, speed, settings,
                  dict(service, skeletons=skeletons))
        return
    sensors = "depth" if perceive else sensors
    if sensors != "none" and (depth or installation_error):
        raise click.UsageError("--depth and --installation-error write depth frames as they "
                               "are: use them with --sensors none (--sensors depth detects "
                               "them unwritten)")
    if sensors != "none" and output.suffix != ".mcap":  # a directory: one file in it
        output.mkdir(parents=True, exist_ok=True)
        output = check_output(output / f"simulated-{shop.name}-{interactions}-{seed}.mcap")
    if sensors == "none":
        from netrobot.sim.batch import simulate_to_mcap
        from netrobot.sim.installation import installed_site

        result = simulate_to_mcap(
            shop, output, interactions=interactions, seed=seed, depth=depth, rate_hz=rate_hz,
            keep_frames=plot_path is not None,
            installed=installed_site(shop.site, seed=seed) if installation_error else None,
            skeletons=skeletons)
        perceived = ""
    else:
        from netrobot.demo.perceived import simulate_perceived

        result, run = simulate_perceived(shop, output, interactions=interactions, seed=seed,
                                         sensors=sensors, rate_hz=rate_hz,  # type: ignore[arg-type]
                                         workers=workers or None, skeletons=skeletons,
                                         keep_frames=plot_path is not None, progress=True)
        perceived = f", {run.tracks} track samples"
        if run.frames:
            perceived += (f" from {run.frames} depth frames ({run.frames_per_s:.0f} frames/s "
                          f"in {run.workers} processes)")
    for path in result.paths:
        click.echo(str(path))
    click.echo(
        f"{result.interactions} interactions, {result.simulated_s:.0f} s simulated, "
        f"{result.samples} samples{perceived}",
        err=True,
    )
    if plot_path is not None:
        from netrobot.sim.plot import plot_trajectories

        click.echo(f"plot: {plot_trajectories(shop.site, result.frames, plot_path)}", err=True)


def _run_live(
    shop,
    interactions: int,
    seed: int,
    depth: bool,
    rate_hz: float | None,
    speed: float,
    settings: SessionSettings,
    service: dict,
) -> None:
    from netrobot.sim.live import LiveSimulator

    stop = stop_event()
    with open_session(settings) as session:
        simulator = LiveSimulator(
            session,
            shop,
            interactions=interactions,
            seed=seed,
            depth=depth,
            speed=speed,
            rate_hz=rate_hz,
            **service,
        )
        with simulator:
            while not (stop.wait(0.2) or simulator.finished.is_set()):
                pass
        click.echo(f"published {simulator.counters['published']} samples", err=True)


COMMANDS = [simulate]
