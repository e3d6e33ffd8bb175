"""Recorder service: every sample on the bus into MCAP (same as ``netrobot record``).

    python services/recorder.py netrobot/shop1/** -o recordings/ -e tcp/192.168.1.10:7447
"""

from netrobot.cli import run
from netrobot.cli.recordings import record

if __name__ == "__main__":
    run(record, prog_name="recorder")
