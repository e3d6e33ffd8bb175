"""Formation service: tracks -> customer-shopkeeper formations (same as ``netrobot formations``)."""

from netrobot.cli import run
from netrobot.cli.behaviour import formations

if __name__ == "__main__":
    run(formations, prog_name="formation")
