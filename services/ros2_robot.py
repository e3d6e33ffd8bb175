"""A ROS 2 robot (Nav2 on rmw_zenoh) as the robot client, no bridge (same as ``netrobot ros2``).

    python services/ros2_robot.py --robot-id robot-1 --site camera-shop -e tcp/10.0.0.1:7447
"""

from netrobot.cli import run
from netrobot.cli.robot import ros2

if __name__ == "__main__":
    run(ros2, prog_name="ros2_robot")
