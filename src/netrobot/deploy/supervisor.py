"""Run one host's services as child processes and keep them running (``netrobot up``).

A development and small-shop alternative to the rendered systemd units, with the same
command lines (:func:`~netrobot.deploy.commands.service_argv`):

* the router starts first and stops last; the others start in the topology's order and
  stop in reverse, so the recorder sees the other services' last samples;
* a child that exits is restarted (``restart: true``) after a :class:`Backoff` delay that
  doubles while it keeps crashing and resets once it has run stably, so a broken service
  costs little CPU and a service that crashed once a day comes back at once;
* each child writes stdout and stderr to ``<state_dir>/logs/<service>.log`` (appended),
  between supervisor lines that say when it started (pid, argv) and how it ended; a log
  past ``max_log_bytes`` moves to ``<service>.log.1`` when the child next starts;
* stopping sends SIGTERM to the child's process group, then SIGKILL after a timeout.

Children run in their own sessions (process groups), so a Ctrl-C on the terminal reaches
only the supervisor, which then stops them in order instead of all at once.
"""

from __future__ import annotations

import collections
import contextlib
import json
import logging
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

from netrobot.deploy import render
from netrobot.deploy.commands import ROUTER_COMMAND, config_name, service_argv
from netrobot.deploy.topology import ServiceSpec, Topology
from netrobot.errors import ConfigError

log = logging.getLogger(__name__)

CONFIG_NAMES = ("client.json5", "router.json5")


@dataclass(frozen=True)
class Backoff:
    """Restart delays as a pure step: ``delay(previous, ran_s)`` -> seconds to wait.

    The first restart waits ``initial_s``; each quick crash after it multiplies the delay by
    ``factor`` up to ``max_s``; a child that ran ``stable_s`` or longer before exiting
    starts over at ``initial_s`` (a rare crash is not punished for old ones).
    """

    initial_s: float = 0.5
    factor: float = 2.0
    max_s: float = 30.0
    stable_s: float = 10.0

    def __post_init__(self) -> None:
        if self.initial_s < 0 or self.max_s < self.initial_s or self.factor < 1:
            raise ConfigError(f"backoff needs 0 <= initial_s <= max_s and factor >= 1: {self}")

    def delay(self, previous: float | None, ran_s: float) -> float:
        """The wait before the next start, given the last wait (None: never restarted) and
        how long the child ran before this exit."""
        if previous is None or ran_s >= self.stable_s:
            return self.initial_s
        return min(max(previous, self.initial_s) * self.factor, self.max_s)


@dataclass(frozen=True)
class Event:
    """One thing the supervisor did or saw, for the console line, the log and tests."""

    t: float
    """time.monotonic() when it happened."""
    service: str
    kind: str
    """``start``, ``exit``, ``spawn_failed``, ``stop``."""
    pid: int | None = None
    code: int | None = None
    """Exit code; negative: killed by that signal (as subprocess reports it)."""
    ran_s: float | None = None
    delay_s: float | None = None
    """Wait before the next start; None when it will not be restarted."""
    message: str = ""

    def line(self) -> str:
        """The line printed to the console and written to the service's log."""
        parts = [f"{self.service}: {self.kind}"]
        if self.pid is not None:
            parts.append(f"pid={self.pid}")
        if self.kind in ("exit", "stop"):
            parts.append(describe_exit(self.code))
        if self.ran_s is not None:
            parts.append(f"after {self.ran_s:.1f} s")
        if self.delay_s is not None:
            parts.append(f"restart in {self.delay_s:.1f} s")
        if self.message:
            parts.append(self.message)
        return " ".join(parts)


def describe_exit(code: int | None) -> str:
    if code is None:
        return "code=?"
    if code < 0:
        try:
            return f"signal={signal.Signals(-code).name}"
        except ValueError:
            return f"signal={-code}"
    return f"code={code}"


@dataclass
class Child:
    """One service's process and restart bookkeeping (guarded by the supervisor's lock)."""

    spec: ServiceSpec
    argv: list[str]
    log_path: Path
    proc: subprocess.Popen[bytes] | None = None
    started_at: float | None = None
    starts: int = 0
    last_code: int | None = None
    last_delay: float | None = None
    next_start: float | None = None
    """When to start it again (monotonic); None: not scheduled."""
    delays: collections.deque[float] = field(
        default_factory=lambda: collections.deque(maxlen=32))
    """The latest restart delays (a crash loop keeps only the recent ones)."""

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.returncode is None

    @property
    def restarts(self) -> int:
        return max(0, self.starts - 1)


ArgvFor = Callable[[ServiceSpec, Path], list[str]]


class Supervisor:
    """Start, watch, restart and stop the services of ``host`` (see the module docstring).

    ``config_dir``: use the Zenoh configs already there (``client.json5``, ``router.json5``,
    as ``netrobot deploy render`` writes them, e.g. with TLS and passwords) instead of
    writing fresh ones into ``state_dir``. ``argv_for(service, config)`` replaces
    :func:`service_argv` (tests run plain commands). ``on_event`` gets every
    :class:`Event` (``netrobot up`` prints them).
    """

    def __init__(self, topology: Topology, host: str, state_dir: str | Path, *,
                 config_dir: str | Path | None = None, backoff: Backoff | None = None,
                 stop_timeout_s: float = 10.0, poll_s: float = 0.05,
                 argv_for: ArgvFor | None = None, cwd: str | Path | None = None,
                 env: Mapping[str, str] | None = None, max_log_bytes: int = 10_000_000,
                 on_event: Callable[[Event], None] | None = None) -> None:
        self.topology = topology
        self.host = host
        self.spec = topology.host(host)
        self.state_dir = Path(state_dir)
        self.log_dir = self.state_dir / "logs"
        self.config_dir = Path(config_dir) if config_dir is not None else None
        self.backoff = backoff or Backoff()
        self.stop_timeout_s = stop_timeout_s
        self.poll_s = poll_s
        self.cwd = Path(cwd) if cwd is not None else None
        self.base_env = dict(os.environ if env is None else env)
        self.max_log_bytes = max_log_bytes
        self.on_event = on_event
        self.events: collections.deque[Event] = collections.deque(maxlen=1000)
        self._argv_for = argv_for or (
            lambda service, config: service_argv(topology, host, service, config))
        # the router first: the other services connect to it
        ordered = sorted(self.spec.services, key=lambda s: s.command != ROUTER_COMMAND)
        self._order = [s.name for s in ordered]
        self._specs = {s.name: s for s in ordered}
        self.children: dict[str, Child] = {}
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None

    # -- configs ---------------------------------------------------------------------------
    def configs(self) -> dict[str, Path]:
        """Write (or find, with ``config_dir``) the host's Zenoh configs; name -> path."""
        needed = {config_name(s) for s in self.spec.services} | {"client.json5"}
        if self.config_dir is not None:
            base = self.config_dir / self.host
            if not (base / "client.json5").is_file() and \
                    (self.config_dir / "client.json5").is_file():
                base = self.config_dir  # pointed at the host's own directory
            paths = {name: base / name for name in sorted(needed)}
            missing = [str(p) for p in paths.values() if not p.is_file()]
            if missing:
                raise ConfigError(f"rendered Zenoh configs missing: {', '.join(missing)} "
                                  f"(netrobot deploy render writes <dir>/<host>/*.json5)")
            return paths
        self.state_dir.mkdir(parents=True, exist_ok=True)
        docs = {"client.json5": render.client_config(self.topology, self.host)}
        if "router.json5" in needed:
            docs["router.json5"] = (
                render.edge_router_config(self.topology, self.host)
                if render.has_edge_router(self.topology, self.host)
                else render.router_config(self.topology))
        paths = {}
        for name, doc in docs.items():
            path = self.state_dir / name
            tmp = path.with_suffix(".tmp")
            tmp.write_text(json.dumps(doc, indent=2) + "\n")  # JSON is JSON5
            tmp.replace(path)
            paths[name] = path
        return paths

    # -- life cycle ------------------------------------------------------------------------
    def start(self) -> Supervisor:
        """Write configs, start every service (router first) and the watching thread."""
        if self._thread is not None:
            raise RuntimeError("supervisor already started")
        configs = self.configs()
        self.log_dir.mkdir(parents=True, exist_ok=True)
        with self._lock:
            for name in self._order:
                spec = self._specs[name]
                config = configs[config_name(spec)].resolve()
                self.children[name] = Child(spec, list(self._argv_for(spec, config)),
                                            self.log_dir / f"{name}.log")
            for name in self._order:
                self._spawn(self.children[name])
        self._thread = threading.Thread(target=self._watch, name="supervisor", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop restarting, then stop the children in reverse start order (router last)."""
        if self._stopping.is_set():
            return
        self._stopping.set()
        if self._thread is not None:
            self._thread.join()
        for name in reversed(self._order):
            child = self.children.get(name)
            if child is not None:
                self._stop_child(child)

    def __enter__(self) -> Supervisor:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- what tests and the console see ------------------------------------------------------
    @property
    def restarts(self) -> dict[str, int]:
        """Restarts per service (starts after the first)."""
        with self._lock:
            return {name: c.restarts for name, c in self.children.items()}

    def status(self) -> list[dict[str, Any]]:
        """A snapshot per service, in start order: pid, running, starts, restarts, last exit
        code, uptime and the seconds until a scheduled restart."""
        now = time.monotonic()
        with self._lock:
            rows = []
            for name in self._order:
                c = self.children.get(name)
                if c is None:
                    continue
                rows.append({
                    "service": name,
                    "command": c.spec.command,
                    "pid": c.proc.pid if c.proc is not None else None,
                    "running": c.running,
                    "starts": c.starts,
                    "restarts": c.restarts,
                    "last_exit_code": c.last_code,
                    "uptime_s": now - c.started_at if c.running and c.started_at else None,
                    "restart_in_s": (max(0.0, c.next_start - now)
                                     if c.next_start is not None else None),
                    "delays_s": list(c.delays),
                    "log": str(c.log_path),
                })
            return rows

    # -- internals (the lock is held, except in _watch and _stop_child) ----------------------
    def _watch(self) -> None:
        """Reap exits, schedule restarts, start what is due; until :meth:`stop`."""
        while not self._stopping.wait(self.poll_s):
            with self._lock:
                now = time.monotonic()
                for name in self._order:
                    child = self.children[name]
                    if child.proc is not None and child.running and child.proc.poll() is not None:
                        self._exited(child, now)
                    if child.next_start is not None and now >= child.next_start:
                        child.next_start = None
                        self._spawn(child)

    def _exited(self, child: Child, now: float) -> None:
        assert child.proc is not None
        code = child.proc.returncode
        ran = now - (child.started_at or now)
        child.last_code = code
        delay = None
        if child.spec.restart and not self._stopping.is_set():
            delay = self.backoff.delay(child.last_delay, ran)
            child.last_delay = delay
            child.delays.append(delay)
            child.next_start = now + delay
        self._emit(child, Event(now, child.spec.name, "exit", pid=child.proc.pid, code=code,
                                ran_s=ran, delay_s=delay,
                                message="" if child.spec.restart else "(restart: false)"))

    def _spawn(self, child: Child) -> None:
        if self._stopping.is_set():
            return
        env = {**self.base_env, "PYTHONUNBUFFERED": "1", **child.spec.env}
        now = time.monotonic()
        child.starts += 1
        child.started_at = now
        self._rotate(child.log_path)
        try:
            with open(child.log_path, "ab") as out:
                child.proc = subprocess.Popen(
                    child.argv, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
                    env=env, cwd=self.cwd, start_new_session=True)
        except OSError as exc:  # not even started: treat as an immediate crash
            child.proc = None
            delay = self.backoff.delay(child.last_delay, 0.0)
            child.last_delay = delay
            child.delays.append(delay)
            child.next_start = now + delay
            self._emit(child, Event(now, child.spec.name, "spawn_failed", delay_s=delay,
                                    message=str(exc)))
            return
        self._emit(child, Event(now, child.spec.name, "start", pid=child.proc.pid,
                                message=" ".join(child.argv)))

    def _rotate(self, path: Path) -> None:
        try:
            if path.stat().st_size > self.max_log_bytes:
                path.replace(path.with_name(path.name + ".1"))
        except OSError:
            pass  # no log yet

    def _stop_child(self, child: Child) -> None:
        """SIGTERM its process group, SIGKILL after ``stop_timeout_s``; log how it ended."""
        with self._lock:
            child.next_start = None
            proc = child.proc
            if proc is None or proc.returncode is not None:
                return  # never started, or its exit is already reported
            if proc.poll() is not None:
                self._exited(child, time.monotonic())
                return
        _signal_group(proc, signal.SIGTERM)
        try:
            proc.wait(self.stop_timeout_s)
            how = ""
        except subprocess.TimeoutExpired:
            _signal_group(proc, signal.SIGKILL)
            proc.wait()
            how = f"(killed after {self.stop_timeout_s:g} s)"
        _signal_group(proc, signal.SIGKILL)  # what it started and left behind
        with self._lock:
            now = time.monotonic()
            child.last_code = proc.returncode
            self._emit(child, Event(now, child.spec.name, "stop", pid=proc.pid,
                                    code=proc.returncode,
                                    ran_s=now - (child.started_at or now), message=how))

    def _emit(self, child: Child, event: Event) -> None:
        self.events.append(event)
        stamp = datetime.now().astimezone().isoformat(timespec="milliseconds")
        try:
            with open(child.log_path, "a") as out:
                out.write(f"{stamp} supervisor: {event.line()}\n")
        except OSError as exc:
            log.warning("cannot write %s: %s", child.log_path, exc)
        log.info("%s", event.line())
        if self.on_event is not None:
            try:
                self.on_event(event)
            except Exception:
                log.exception("supervisor event callback failed")


def _signal_group(proc: subprocess.Popen[bytes], sig: signal.Signals) -> None:
    """Signal the child's process group (it leads one: ``start_new_session``)."""
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, sig)
