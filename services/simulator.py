"""Simulator service: a live camera shop on the bus (same as ``netrobot simulate --live``)."""

from netrobot.cli import run
from netrobot.cli.sim import simulate

if __name__ == "__main__":
    run(simulate, prog_name="simulator", default_map={"live": True})
