"""Robot client: robot actions in, robot state out (same as ``netrobot robot``).

    python services/robot.py --id robot-1 --site camera-shop -e tcp/10.0.0.1:7447
"""

from netrobot.cli import run
from netrobot.cli.robot import robot

if __name__ == "__main__":
    run(robot, prog_name="robot")
