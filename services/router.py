"""Site router: the Zenoh router every shop machine connects to (same as ``netrobot router``)."""

from netrobot.cli import run
from netrobot.cli.live import router

if __name__ == "__main__":
    run(router, prog_name="router")
