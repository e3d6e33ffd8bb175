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
    "--skeletons/--no-skeletons",
    default=False,
    show_default=True,
    help="Also body-tracking skeletons (perception/skeleton/<sensor>): heads, arms, gestures.",
)
@click.option("--rate-hz", type=float, help="Track and frame rate (default 10, 30 with depth).")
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

    Batch (default): write N interactions to MCAP with a progress bar. Live (--live):
    publish depth frames, phone utterances and ground truth (netrobot/<site>/truth/**) on
    the bus, as the real shop would, on the site's keys.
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
    from netrobot.sim.batch import simulate_to_mcap
    from netrobot.sim.installation import installed_site

    result = simulate_to_mcap(
        shop,
        output,
        interactions=interactions,
        seed=seed,
        depth=depth,
        skeletons=skeletons,
        rate_hz=rate_hz,
        keep_frames=plot_path is not None,
        installed=installed_site(shop.site, seed=seed) if installation_error else None,
    )
    for path in result.paths:
        click.echo(str(path))
    click.echo(
        f"{result.interactions} interactions, {result.simulated_s:.0f} s simulated, "
        f"{result.samples} samples",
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
