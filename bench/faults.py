"""Fault benchmark: how fast the shop's bus recovers, whether anything is lost, whether the
router keeps intruders out (issue 8).

- ``router_restart_recovery_s``: the site router (a ``netrobot router`` process) is killed
  with SIGKILL and started again on the same endpoint while a client publishes every 5 ms;
  seconds from the restart to the first sample delivered to another client (mean of
  ``--restarts``; ``router_start_s`` beside it is the router process's own start-up, the
  floor of any recovery).
- ``link_cut_recovery_s``, ``lost_samples``: three hosts as network namespaces (compute with
  the site router and central recorder; sensors and robot, each with an edge router and a
  buffer recorder), every service started by ``netrobot up`` from a topology; the robot's
  link is cut for ``--cut-s`` and restored (mutual TLS, passwords and the robot's ACL as
  ``netrobot deploy`` renders them; ``--plain`` without). Recovery: restored -> the robot
  executes an action sent after that. Lost: samples published on the hosts (per-publisher ``seq``)
  that are in no recording once the central and buffer recordings are merged;
  ``central_missing`` beside it is the same count for the central recording alone (what the
  buffers saved). Needs root and iproute2; otherwise these are null with ``skipped``.
- ``unauthorised_accepted``: a secured site on loopback (mutual TLS, passwords,
  default-deny ACL) attacked with a wrong password, an unknown user, another host's
  password, plain TCP, no client certificate, another CA's certificate, a put on the
  tracker's keys, and the robot host's liveliness token and health as the hub's recorder;
  marked samples (and tokens) that reached a trusted observer, summed (per attack beside
  it). The baseline in the same run: ``authorised_accepted``, the robot's allowed puts and
  its own service's token, must get through.

Bar: recoveries <= 5 s, ``lost_samples`` = 0, ``unauthorised_accepted`` = 0. The last stdout
line is one JSON object; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def router_restarts(n: int) -> dict[str, float]:
    from netrobot.deploy.faults import router_restart_recovery

    runs = []
    for k in range(n):
        r = router_restart_recovery(down_s=0.5)
        _say(f"router restart {k + 1}/{n}: first sample after {r.sample_s:.3f} s")
        runs.append(r)
    return {"router_restart_recovery_s": round(statistics.mean(r.sample_s for r in runs), 3),
            "router_restart_recovery_max_s": round(max(r.sample_s for r in runs), 3),
            "router_start_s": round(statistics.mean(r.router_start_s for r in runs), 3)}


def link_cut(cut_s: float, secure: bool) -> dict[str, object]:
    from netrobot.deploy.multihost import run_link_cut
    from netrobot.deploy.netns import NamespaceError

    with tempfile.TemporaryDirectory(prefix="netrobot-faults-") as tmp:
        try:
            r = run_link_cut(Path(tmp), cut_s=cut_s, secure=secure, log=_say)
        except NamespaceError as exc:
            return {"link_cut_recovery_s": None, "lost_samples": None, "skipped": str(exc)}
    return {"link_cut_recovery_s": None if r.recovery_s is None else round(r.recovery_s, 3),
            "lost_samples": r.lost_samples, "central_missing": r.central_missing,
            "cut_s": cut_s, "secure": secure, "crashed_services": len(r.crashed),
            "supervisor_exit_codes": r.exit_codes}


def attacks() -> dict[str, object]:
    from netrobot.deploy.probe import ALLOWED, attack_site

    with tempfile.TemporaryDirectory(prefix="netrobot-attacks-") as tmp:
        results = attack_site(tmp)
    allowed = results.pop(ALLOWED)
    per = {name: r.accepted for name, r in results.items()}
    _say("attacks: " + ", ".join(f"{k} -> {v}" for k, v in per.items())
         + f"; allowed put {allowed.accepted}/{allowed.sent}")
    return {"unauthorised_accepted": sum(per.values()), "unauthorised_by_attack": per,
            "attacks_connected": sum(r.connected for r in results.values()),
            "authorised_accepted": allowed.accepted, "authorised_sent": allowed.sent}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--restarts", type=int, default=3, help="Router kill/restart cycles.")
    p.add_argument("--cut-s", type=float, default=30.0, help="How long the link is cut.")
    p.add_argument("--no-netns", action="store_true", help="Skip the three-host link cut.")
    p.add_argument("--plain", action="store_true",
                   help="The three hosts without TLS, passwords and ACL (default: secured).")
    args = p.parse_args(argv)
    started = time.perf_counter()
    result: dict[str, object] = {}
    result.update(router_restarts(args.restarts))
    if args.no_netns:
        result.update({"link_cut_recovery_s": None, "lost_samples": None,
                       "skipped": "--no-netns"})
    else:
        result.update(link_cut(args.cut_s, secure=not args.plain))
    result.update(attacks())
    recoveries = [result["router_restart_recovery_s"], result["link_cut_recovery_s"]]
    result["bar_met"] = bool(all(r is not None and r <= 5.0 for r in recoveries)
                             and result["lost_samples"] == 0
                             and result["unauthorised_accepted"] == 0
                             and result["authorised_accepted"] == result["authorised_sent"])
    result["wall_s"] = round(time.perf_counter() - started, 1)
    print(json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
