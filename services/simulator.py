"""Simulator service: a live camera shop on the bus (same as ``netrobot simulate --live``)."""

from netrobot.cli.sim import simulate

if __name__ == "__main__":
    simulate(prog_name="simulator", default_map={"live": True})
