"""up: run one host's services of a topology, supervised, until interrupted."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import click

from netrobot.cli.options import stop_event
from netrobot.cli.paths import OUTPUT_DIR


@click.command()
@click.argument("topology_file", metavar="TOPOLOGY",
                type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--host", required=True, help="Which of the topology's hosts this machine is.")
@click.option("--state-dir", type=OUTPUT_DIR, default=None,
              help="Where the Zenoh configs and logs/<service>.log go "
                   "[default: .netrobot/<host>].")
@click.option("--config-dir", type=click.Path(exists=True, file_okay=False, path_type=Path),
              default=None,
              help="Use the configs 'netrobot deploy render' wrote (DIR/<host>/client.json5, "
                   "router.json5) instead of fresh ones: needed with TLS or auth.")
@click.option("--stop-timeout", type=float, default=10.0, show_default=True,
              help="Seconds a service gets to stop after SIGTERM before SIGKILL.")
def up(topology_file: Path, host: str, state_dir: Path | None, config_dir: Path | None,
       stop_timeout: float) -> None:
    """Start HOST's services from TOPOLOGY and keep them running (Ctrl-C stops them).

    The router starts first and stops last; a service that exits is restarted after a
    delay that doubles while it keeps crashing (0.5 s up to 30 s, reset after 10 s of
    running). Each service's output goes to STATE_DIR/logs/<service>.log; one line per
    start and exit is printed here.
    """
    from netrobot.cli.deploy import check_service_commands
    from netrobot.deploy.supervisor import Event, Supervisor
    from netrobot.deploy.topology import load_topology

    topology = load_topology(topology_file)
    check_service_commands(topology, topology_file)
    spec = topology.host(host)
    state_dir = state_dir or Path(".netrobot") / host

    def show(event: Event) -> None:
        click.echo(f"{time.strftime('%H:%M:%S')} {event.line()}", err=True)

    stop = stop_event()  # before the children start: a Ctrl-C from now on stops them in order
    signal.signal(signal.SIGHUP, lambda *_: stop.set())  # a closed terminal too: no orphans
    supervisor = Supervisor(topology, host, state_dir, config_dir=config_dir,
                            stop_timeout_s=stop_timeout, on_event=show)
    if not spec.services:
        click.echo(f"host {host} has no services in {topology_file}", err=True)
    with supervisor:  # configs are checked first: a bad --config-dir is one line
        click.echo(f"supervising {len(spec.services)} services of {host} (site "
                   f"{topology.site_name}); logs in {supervisor.log_dir}", err=True)
        stop.wait()
        click.echo("stopping", err=True)
    click.echo("all services stopped", err=True)


COMMANDS = [up]
