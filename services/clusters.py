"""Speech-cluster service: shopkeeper utterances -> clusters (same as ``netrobot clusters``)."""

from netrobot.cli import run
from netrobot.cli.behaviour import clusters

if __name__ == "__main__":
    run(clusters, prog_name="clusters")
