"""topics, echo, status, router: the live bus, as ros2 topic list/echo/hz give a ROS user."""

from __future__ import annotations

import collections
import sys
import threading
import time

import click
import msgspec
import orjson
import zenoh
from rich.table import Table

from netrobot import codec, keys
from netrobot.bus.pubsub import RawSample, subscribe_raw
from netrobot.bus.session import SessionSettings, open_session
from netrobot.cli.options import console, session_options, stop_event
from netrobot.errors import SampleError
from netrobot.messages import ServiceHealth


@click.command()
@click.argument("key_expr", default=f"{keys.ROOT}/**")
@click.option(
    "--duration",
    type=float,
    default=2.0,
    show_default=True,
    help="Seconds to listen before printing.",
)
@session_options()
def topics(key_expr: str, duration: float, settings: SessionSettings) -> None:
    """Live keys under KEY_EXPR with their encodings and rates."""
    counts: collections.Counter[str] = collections.Counter()
    encodings: dict[str, str] = {}

    def on_sample(raw: RawSample) -> None:
        counts[raw.key] += 1
        encodings[raw.key] = raw.encoding

    with open_session(settings) as session:
        sub = subscribe_raw(session, key_expr, on_sample)
        stop_event().wait(duration)
        sub.undeclare()
    table = Table("key", "encoding", "count", "rate Hz")
    for key in sorted(counts):
        table.add_row(key, encodings[key], str(counts[key]), f"{counts[key] / duration:.1f}")
    console().print(table)


@click.command()
@click.argument("key_expr")
@click.option("-n", "--count", type=int, help="Exit after this many samples.")
@click.option("--duration", type=float, help="Exit after this many seconds.")
@session_options()
def echo(
    key_expr: str, count: int | None, duration: float | None, settings: SessionSettings
) -> None:
    """Print live samples matching KEY_EXPR as JSON lines (depth frames without pixels)."""
    stop = stop_event()
    seen = 0
    lock = threading.Lock()

    def on_sample(raw: RawSample) -> None:
        nonlocal seen
        out: dict = {"key": raw.key, "encoding": raw.encoding, "receive_ns": raw.receive_ns}
        try:
            decoded = codec.decode(raw.wire, key=raw.key)
            if isinstance(decoded, tuple):
                out["data"] = msgspec.to_builtins(decoded[0])
            else:
                out["data"] = msgspec.to_builtins(decoded)
        except SampleError as exc:
            out["error"] = str(exc)
        with lock:
            if count is not None and seen >= count:
                return
            sys.stdout.write(orjson.dumps(out).decode() + "\n")
            sys.stdout.flush()
            seen += 1
            if count is not None and seen >= count:
                stop.set()

    with open_session(settings) as session:
        sub = subscribe_raw(session, key_expr, on_sample)
        stop.wait(duration)
        sub.undeclare()


def live_services(session: zenoh.Session, site: str = "*", timeout: float = 1.0) -> list[str]:
    """Keys of the liveliness tokens of every running service instance."""
    replies = session.liveliness().get(keys.liveliness_expr(site), timeout=timeout)
    return sorted(str(r.ok.key_expr) for r in replies if r.ok is not None)


@click.command()
@click.option(
    "--wait", type=float, default=1.5, show_default=True, help="Seconds to collect health samples."
)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
@session_options()
def status(wait: float, as_json: bool, settings: SessionSettings) -> None:
    """Every live service (liveliness) with its last health: status, counters, rates."""
    health: dict[str, ServiceHealth] = {}

    def on_sample(raw: RawSample) -> None:
        try:
            sample = codec.decode(raw.wire, key=raw.key)
        except SampleError:
            return
        # a health sample speaks only for the instance its key names (the key is what the
        # access control ties to a host)
        if isinstance(sample, ServiceHealth) and raw.key.endswith("/" + sample.instance):
            health[sample.instance] = sample

    with open_session(settings) as session:
        sub = subscribe_raw(
            session, keys.kind_expr("system", "health", site=settings.site), on_sample
        )
        time.sleep(wait)
        alive = live_services(session, settings.site)
        sub.undeclare()
    rows = []
    for token in alive:
        parsed = token.split("/")
        service, instance = parsed[-2], parsed[-1]
        h = health.get(instance)
        rows.append(
            {
                "service": service,
                "instance": instance,
                "alive": True,
                "status": h.status if h else "unknown",
                "host": h.host if h else "",
                "counters": h.counters if h else {},
                "rates": h.rates if h else {},
                "model_version": h.model_version if h else None,
                "message": h.message if h else "",
            }
        )
    if as_json:
        click.echo(orjson.dumps({"services": rows}).decode())
        return
    table = Table("service", "instance", "host", "status", "counters", "message")
    for r in rows:
        counters = " ".join(f"{k}={v}" for k, v in sorted(r["counters"].items()))
        table.add_row(r["service"], r["instance"], r["host"], r["status"], counters, r["message"])
    console().print(table if rows else "no live services")


@click.command()
@session_options(default_mode="router")
def router(settings: SessionSettings) -> None:
    """Run a Zenoh router (default listen tcp/127.0.0.1:7447) until interrupted."""
    stop = stop_event()
    with open_session(settings) as session:
        click.echo(f"router {session.zid()} running (Ctrl-C to stop)", err=True)
        stop.wait()


COMMANDS = [topics, echo, status, router]
