#!/usr/bin/env python3
"""A minimal robot written against ``schemas/`` and raw eclipse-zenoh only (no netrobot).

It proves the bus contract from the outside, as a robot vendor would use it:

* subscribes ``netrobot/<site>/behaviour/action/<robot_id>``;
* checks each sample's Zenoh encoding (``application/json;netrobot.RobotAction``) and
  validates its JSON against ``schemas/robot_action.schema.json`` (JSON Schema 2020-12, with
  ``header.schema.json`` resolved by its ``$id``); an invalid action is printed to stderr,
  counted and ignored: the robot goes on;
* "executes" a valid action trivially: prints it, "says" its ``speech_text``, teleports to
  ``target_location`` (facing the way it moved) or stays where it is when that is null;
* publishes ``netrobot/<site>/robot/state/<robot_id>`` as ``netrobot.RobotState`` JSON
  (encoding ``application/json;netrobot.RobotState``), validated against
  ``schemas/robot_state.schema.json`` before it is sent: once at start, after every action,
  and every ``--state-period`` seconds.

Needs ``eclipse-zenoh`` (1.x) and ``jsonschema`` (>= 4.18, for ``referencing``)::

    python examples/foreign_robot.py -e tcp/127.0.0.1:7447 --site camera-shop --robot-id robot-1

stdout gets one ``ready`` line once subscribed, then one ``action ...`` line per executed
action; rejections and the final counts go to stderr. SIGINT/SIGTERM stop it cleanly.
"""

from __future__ import annotations

import argparse
import json
import math
import queue
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

import jsonschema
import zenoh
from referencing import Registry, Resource

ROOT = "netrobot"
ACTION_SCHEMA = "netrobot.RobotAction"
STATE_SCHEMA = "netrobot.RobotState"
DEFAULT_SCHEMAS = Path(__file__).resolve().parent.parent / "schemas"


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def say(msg: str) -> None:
    print(msg, flush=True)


# -- the contract: schemas/ ------------------------------------------------------------------
class Contract:
    """Validators for every schema file in a directory, found by their ``title``."""

    def __init__(self, schema_dir: Path) -> None:
        docs = [json.loads(p.read_text()) for p in sorted(schema_dir.glob("*.schema.json"))]
        if not docs:
            raise SystemExit(f"no *.schema.json files in {schema_dir}")
        registry = Registry().with_resources(
            (doc["$id"], Resource.from_contents(doc)) for doc in docs)
        self._by_title = {doc["title"]: doc for doc in docs}
        self._registry = registry
        self._validators: dict[str, jsonschema.Draft202012Validator] = {}

    def validator(self, title: str) -> jsonschema.Draft202012Validator:
        if title not in self._validators:
            self._validators[title] = jsonschema.Draft202012Validator(
                self._by_title[title], registry=self._registry)
        return self._validators[title]

    def errors(self, title: str, doc: Any) -> list[str]:
        return [f"{'/'.join(map(str, e.absolute_path)) or '<root>'}: {e.message}"
                for e in self.validator(title).iter_errors(doc)]


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not JSON")  # NaN and Infinity are never sent


def parse_json(payload: bytes) -> Any:
    return json.loads(payload.decode("utf-8"), parse_constant=_no_constant)


# -- the robot -------------------------------------------------------------------------------
class ForeignRobot:
    def __init__(self, session: zenoh.Session, contract: Contract, *, site: str,
                 robot_id: str, x: float, y: float, theta: float) -> None:
        self.contract = contract
        self.robot_id = robot_id
        self.source = f"foreign-{robot_id}"
        self.x, self.y, self.theta = x, y, theta
        self.current_action_id: str | None = None
        self.speech_text: str | None = None
        self.seq = 0
        self.counts = {"received": 0, "executed": 0, "rejected": 0, "states": 0}
        self.inbox: queue.Queue[tuple[str, bytes, str]] = queue.Queue(maxsize=1000)
        self.action_key = f"{ROOT}/{site}/behaviour/action/{robot_id}"
        self.state_key = f"{ROOT}/{site}/robot/state/{robot_id}"
        self.state_pub = session.declare_publisher(
            self.state_key, encoding=zenoh.Encoding(f"application/json;{STATE_SCHEMA}"))
        # Zenoh calls back on its own threads: copy the bytes out and return at once.
        self.sub = session.declare_subscriber(self.action_key, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        item = (str(sample.key_expr), sample.payload.to_bytes(), str(sample.encoding))
        try:
            self.inbox.put_nowait(item)
        except queue.Full:
            self.counts["rejected"] += 1
            log("rejected: inbox full")

    # -- actions -----------------------------------------------------------------------------
    def handle(self, key: str, payload: bytes, encoding: str) -> None:
        self.counts["received"] += 1
        reason = self._reject_reason(payload, encoding)
        if isinstance(reason, str):
            self.counts["rejected"] += 1
            log(f"rejected action #{self.counts['rejected']} on {key}: {reason}")
            return
        self.execute(reason)

    def _reject_reason(self, payload: bytes, encoding: str) -> str | dict[str, Any]:
        mime, _, schema = encoding.partition(";")
        if mime != "application/json":
            return f"encoding {encoding!r} is not application/json"
        if schema and schema != ACTION_SCHEMA:
            return f"encoding names schema {schema!r}, not {ACTION_SCHEMA}"
        try:
            doc = parse_json(payload)
        except (UnicodeDecodeError, ValueError) as exc:
            return f"bad JSON: {exc}"
        errors = self.contract.errors(ACTION_SCHEMA, doc)
        if errors:
            return "invalid " + ACTION_SCHEMA + ": " + "; ".join(errors)
        if doc["robot_id"] != self.robot_id:
            return f"action for robot {doc['robot_id']!r}, I am {self.robot_id!r}"
        return doc

    def execute(self, action: dict[str, Any]) -> None:
        target = action["target_location"]
        speech = action.get("speech_text")
        where = "stay"
        if target is not None:
            dx, dy = target["x"] - self.x, target["y"] - self.y
            if math.hypot(dx, dy) > 1e-6:
                self.theta = math.atan2(dy, dx)
            self.x, self.y = float(target["x"]), float(target["y"])
            where = f"-> {target['name']} ({self.x:.2f}, {self.y:.2f})"
        self.current_action_id = action["action_id"]
        self.speech_text = speech
        self.counts["executed"] += 1
        say(f"action {action['action_id']}: formation={action['target_formation']} {where}"
            f" say={speech!r} reply_to={action.get('in_reply_to')}"
            f" model={action['model_version']}")
        self.publish_state()

    # -- state -------------------------------------------------------------------------------
    def publish_state(self) -> dict[str, Any]:
        state = {
            "stamp_ns": time.time_ns(), "frame_id": "world", "source": self.source,
            "seq": self.seq, "robot_id": self.robot_id, "x": self.x, "y": self.y,
            "theta_rad": self.theta, "speaking": bool(self.speech_text), "moving": False,
            "current_action_id": self.current_action_id, "speech_text": self.speech_text,
        }
        errors = self.contract.errors(STATE_SCHEMA, state)
        if errors:  # our own bug: never put an invalid sample on the bus
            raise RuntimeError(f"RobotState would be invalid: {errors}")
        self.state_pub.put(json.dumps(state, allow_nan=False).encode())
        self.seq += 1
        self.counts["states"] += 1
        return state

    def run(self, stop: threading.Event, state_period: float) -> None:
        self.publish_state()
        say(f"ready: {self.action_key} -> {self.state_key}")
        next_state = time.monotonic() + state_period if state_period > 0 else math.inf
        while not stop.is_set():
            timeout = min(0.2, max(0.0, next_state - time.monotonic()))
            try:
                item = self.inbox.get(timeout=timeout)
            except queue.Empty:
                item = None
            if item is not None:
                self.handle(*item)
            if time.monotonic() >= next_state:
                self.publish_state()
                next_state = time.monotonic() + state_period

    def close(self) -> None:
        self.sub.undeclare()
        self.state_pub.undeclare()


# -- command line ----------------------------------------------------------------------------
def zenoh_config(args: argparse.Namespace) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(args.mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    if args.connect:
        conf.insert_json5("connect/endpoints", json.dumps(args.connect))
    listen = args.listen or (["tcp/127.0.0.1:0"] if args.mode == "peer" else [])
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(listen))
    return conf


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("-e", "--connect", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint to connect to (repeatable; default "
                        "tcp/127.0.0.1:7447, netrobot's local meeting point).")
    p.add_argument("-l", "--listen", action="append", default=[], metavar="ENDPOINT",
                   help="Endpoint to listen on (peer default: tcp/127.0.0.1:0).")
    p.add_argument("--mode", choices=("peer", "client"), default="peer")
    p.add_argument("--site", default="camera-shop", help="Site: the second key chunk.")
    p.add_argument("--robot-id", default="robot-1")
    p.add_argument("--schemas", type=Path, default=DEFAULT_SCHEMAS,
                   help="Directory of netrobot's *.schema.json files.")
    p.add_argument("--x", type=float, default=0.0, help="Start pose x, metres.")
    p.add_argument("--y", type=float, default=0.0, help="Start pose y, metres.")
    p.add_argument("--theta", type=float, default=0.0, help="Start heading, radians.")
    p.add_argument("--state-period", type=float, default=1.0,
                   help="Seconds between periodic RobotState samples (0: only on actions).")
    args = p.parse_args(argv)
    if not args.connect:
        args.connect = ["tcp/127.0.0.1:7447"]

    contract = Contract(args.schemas)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with zenoh.open(zenoh_config(args)) as session:
        robot = ForeignRobot(session, contract, site=args.site, robot_id=args.robot_id,
                             x=args.x, y=args.y, theta=args.theta)
        try:
            robot.run(stop, args.state_period)
        finally:
            robot.close()
    log("foreign robot done: " + json.dumps(robot.counts))
    return 0


if __name__ == "__main__":
    sys.exit(main())
