"""view: the live bus (or a replay) as a Foxglove data source."""

from __future__ import annotations

from pathlib import Path

import click

from netrobot.bus.session import SessionSettings, open_session
from netrobot.cli.options import service_options, session_options, stop_event
from netrobot.shop.site import Site


@click.command()
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to serve on; 0.0.0.0 to let other machines connect.")
@click.option("--port", type=int, default=8765, show_default=True,
              help="WebSocket port; 0 picks a free one.")
@click.option("--no-shop", is_flag=True, help="Do not draw the site's room and furniture.")
@click.option("--model", "model_dir", type=click.Path(file_okay=False, path_type=Path),
              help="Trained model directory whose learned stop locations are drawn.")
@click.option("--depth-hz", type=float, default=5.0, show_default=True,
              help="Most depth images per sensor and second (0 = every frame).")
@service_options(speed=False)
@session_options(site_description=True)
def view(host: str, port: int, no_shop: bool, model_dir: Path | None, depth_hz: float,
         site: Site, settings: SessionSettings, service: dict) -> None:
    """Serve the site to Foxglove over the foxglove-sdk WebSocket server.

    People, robot, stop locations and formations as a 3D scene (frame 'world'), depth frames
    as images, utterances and robot actions as logs. Open Foxglove, "Open connection",
    Foxglove WebSocket, ws://HOST:PORT.

    For a replay, run 'netrobot play FILE.mcap' alongside (same --site and session options):
    the view shows whatever is on the bus.
    """
    from netrobot.view.bridge import FoxgloveBridge
    from netrobot.view.scene import load_stop_locations

    stops = load_stop_locations(model_dir) if model_dir is not None else None
    stop = stop_event()
    with open_session(settings) as session:
        bridge = FoxgloveBridge(session, site=settings.site if no_shop else site, host=host,
                                port=port, stops=stops, depth_hz=depth_hz, **service)
        with bridge:
            click.echo(f"Foxglove: connect to {bridge.url}", err=True)
            link = bridge.app_url()
            if link:
                click.echo(f"  or open {link}", err=True)
            stop.wait()
            counts = bridge.counters.snapshot()
        click.echo(" ".join(f"{k}={v}" for k, v in sorted(counts.items())), err=True)


COMMANDS = [view]
