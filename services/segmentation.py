"""Segmentation service: tracks -> walking/stopped segments (same as ``netrobot segments``)."""

from netrobot.cli import run
from netrobot.cli.behaviour import segments

if __name__ == "__main__":
    run(segments, prog_name="segmentation")
