"""Tracker service, one per site (same as ``netrobot track``)."""

from netrobot.cli import run
from netrobot.cli.perception import track

if __name__ == "__main__":
    run(track, prog_name="tracker")
