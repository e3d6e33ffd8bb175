"""Behaviour service: customer actions -> robot actions (same as ``netrobot behave``)."""

from netrobot.cli import run
from netrobot.cli.behaviour import behave

if __name__ == "__main__":
    run(behave, prog_name="behaviour")
