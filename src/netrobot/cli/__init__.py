"""The ``netrobot`` command line: one group, one module per family of commands."""

from __future__ import annotations

import logging
import sys
from typing import Any

import click

from netrobot import __version__
from netrobot.cli import (
    behaviour,
    body,
    calibration,
    demo,
    deploy,
    learning,
    live,
    perception,
    phones,
    recordings,
    robot,
    sim,
    up,
    view,
)
from netrobot.errors import NetrobotError
from netrobot.files import os_reason


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="netrobot")
@click.option("-v", "--verbose", count=True, help="More log output (-vv for debug).")
def cli(verbose: int) -> None:
    """netrobot: a shopkeeper robot that learns from a networked sensor shop.

    Services talk over Eclipse Zenoh with keys netrobot/<site>/<domain>/<kind>/<id>;
    everything on the bus can be recorded to MCAP and replayed.
    """
    level = logging.WARNING - 10 * verbose
    logging.basicConfig(
        level=max(level, logging.DEBUG), format="%(asctime)s %(levelname)s %(name)s: %(message)s"
    )


for module in (recordings, live, sim, perception, calibration, body, phones, demo, learning,
               behaviour, robot, up, deploy, view):
    for command in module.COMMANDS:
        cli.add_command(command)


def main() -> None:
    """Console entry point (``netrobot``, ``python -m netrobot``)."""
    run(cli)


def run(command: click.Command, **kwargs: Any) -> None:
    """Run ``command`` as a program: an expected failure is one clear line and exit code 2.

    That is a netrobot error, a bad argument value (a missing file, an output that exists)
    or an operating-system error (a full disk); other usage errors get click's usage text.
    ``services/*.py`` run their command through this too (``prog_name=...``).
    """
    try:
        command.main(standalone_mode=False, **kwargs)
    except click.exceptions.Abort:
        sys.exit(130)
    except click.BadParameter as exc:
        click.echo(f"error: {exc.format_message()}", err=True)
        sys.exit(exc.exit_code)
    except click.ClickException as exc:
        exc.show()
        sys.exit(exc.exit_code)
    except NetrobotError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(2)
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        click.echo(f"error: {where}{os_reason(exc)}", err=True)
        sys.exit(2)
