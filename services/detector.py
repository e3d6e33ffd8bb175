"""Detector service, one per ceiling sensor (same as ``netrobot detect --sensor ID``)."""

from netrobot.cli import run
from netrobot.cli.perception import detect

if __name__ == "__main__":
    run(detect, prog_name="detector")
