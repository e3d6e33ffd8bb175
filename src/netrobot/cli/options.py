"""Flags shared by every command that opens a session, as in the zenoh examples."""

from __future__ import annotations

import functools
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click
from rich.console import Console

from netrobot.bus.session import SessionSettings
from netrobot.keys import DEFAULT_SITE
from netrobot.recording.reader import DamageLog
from netrobot.shop.site import load_site, site_name

SITE_HELP = ("The site: a shipped site's name or a site file (YAML); its name is the second "
             "chunk of every key.")


def site_option(default: str | None = DEFAULT_SITE, help: str = SITE_HELP
                ) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """``--site NAME|FILE`` for commands that open no session (train, evaluate, predict)."""
    return click.option("--site", default=default, show_default=default is not None,
                        metavar="NAME|FILE", help=help)


def session_options(
    default_mode: str = "peer", *, site: bool = True, site_description: bool = False,
    site_source: bool = False,
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Add -e/--connect, -l/--listen, --mode, --site, -c/--config and --cfg; pass ``settings``.

    ``--site`` means the same everywhere: a site, by a shipped site's name or a site file;
    ``settings.site`` is its name on the bus. With ``site_description`` the command also
    gets the loaded :class:`~netrobot.shop.site.Site` as ``site`` (the layout, products and
    sensors it needs), read before any session opens so a bad file fails at once. Commands
    whose site comes from elsewhere (a simulation scenario names its site) pass
    ``site=False`` and get no ``--site``. With ``site_source`` the command also gets the
    ``--site`` value itself as ``site_source`` (to read the file again when it changes)."""
    return functools.partial(_decorate, default_mode=default_mode, with_site=site,
                             site_description=site_description, site_source=site_source)


def _decorate(func: Callable[..., Any], *, default_mode: str, with_site: bool,
              site_description: bool, site_source: bool = False) -> Callable[..., Any]:

    @click.option(
        "-e",
        "--connect",
        multiple=True,
        metavar="ENDPOINT",
        help="Endpoint to connect to, e.g. tcp/10.0.0.2:7447 (repeatable).",
    )
    @click.option(
        "-l",
        "--listen",
        multiple=True,
        metavar="ENDPOINT",
        help="Endpoint to listen on, e.g. tcp/127.0.0.1:7448 (repeatable).",
    )
    @click.option(
        "--mode",
        type=click.Choice(["peer", "client", "router"]),
        default=None,
        help="Zenoh session mode (default: peer; router for 'netrobot router').",
    )
    @click.option(
        "-c",
        "--config",
        "config_file",
        type=click.Path(dir_okay=False, path_type=Path),
        help="Zenoh JSON5 configuration file.",
    )
    @click.option(
        "--cfg",
        "overrides",
        multiple=True,
        metavar="KEY:VALUE",
        help="Zenoh config override, JSON5 value (repeatable), e.g. "
        "'scouting/multicast/enabled:false'.",
    )
    @functools.wraps(func)
    def wrapper(
        *args: Any,
        connect: tuple[str, ...],
        listen: tuple[str, ...],
        mode: str | None,
        config_file: Path | None,
        overrides: tuple[str, ...],
        **kwargs: Any,
    ) -> Any:
        site = kwargs.pop("site") if with_site else DEFAULT_SITE
        if site_source:
            kwargs["site_source"] = site
        if site_description:
            kwargs["site"] = shop = load_site(site)
            name = shop.name
        else:
            name = site_name(site)
        settings = SessionSettings(
            mode=mode or default_mode,
            connect=connect,
            listen=listen,  # type: ignore[arg-type]
            config_file=config_file,
            site=name,
            overrides=overrides,
        )
        return func(*args, settings=settings, **kwargs)

    if with_site:
        wrapper = click.option("--site", default=DEFAULT_SITE, show_default=True,
                               metavar="NAME|FILE", help=SITE_HELP)(wrapper)
    return wrapper


def service_options(*, speed: bool = True) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Add --instance (and, with ``speed``, --speed); pass ``service``: the
    :class:`~netrobot.service.Service` keyword arguments they give."""
    def decorate(func: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(func)
        def wrapper(*args: Any, instance: str | None, **kwargs: Any) -> Any:
            from netrobot.clock import ServiceClock

            service: dict[str, Any] = {"instance": instance}
            if speed:
                service["clock"] = ServiceClock(speed=kwargs.pop("speed"))
            return func(*args, service=service, **kwargs)

        wrapped = click.option(
            "--instance", default=None,
            help="Service instance name (default: <service>-<random>; 'netrobot up' and the "
                 "rendered units use <host>.<service>).")(wrapper)
        if speed:
            wrapped = click.option(
                "--speed", type=float, default=None,
                help="For a replayed or simulated shop: sample stamps run at this many seconds "
                     "per wall-clock second, from the first one (0: unpaced, every stamp "
                     "believed). Default: a live shop, stamps judged by this host's clock.",
            )(wrapped)
        return wrapped

    return decorate


def stop_event() -> threading.Event:
    """An event set by SIGINT or SIGTERM, for commands that run until interrupted."""
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return stop


def console() -> Console:
    """A rich console that does not squeeze tables to 80 columns when piped."""
    return Console() if sys.stdout.isatty() else Console(width=200)


def _damage_log(ctx: click.Context, _param: click.Parameter, skip: bool) -> DamageLog | None:
    if not skip:
        return None
    log = DamageLog(warn=lambda line: click.echo(line, err=True))

    def total() -> None:
        line = log.summary()
        if line:
            click.echo(line, err=True)

    ctx.call_on_close(total)
    return log


skip_damaged_option = click.option(
    "--skip-damaged", "damage", is_flag=True, callback=_damage_log, expose_value=True,
    help="Skip damaged chunks of recordings, each named on stderr with the messages and "
         "time range it held, instead of stopping at the first one.",
)
"""``--skip-damaged``: the command gets ``damage``, a DamageLog for readers' ``on_damage``
(None without the flag: damage stops the command with one line)."""


def tracks_option(dest: str = "tracks") -> Callable:
    """``--tracks perception|truth``: the network's tracker by default; the simulator's ground
    truth only as an explicit ablation on simulated recordings (ground truth only scores)."""
    from netrobot.keys import TRACK_SOURCES

    return click.option(
        "--tracks", dest, type=click.Choice(TRACK_SOURCES), default="perception",
        show_default=True,
        help="Whose tracks: the network's tracker, or (for ablations on simulated data) the "
             "simulator's ground truth.")
