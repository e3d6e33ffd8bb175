"""robot: the robot client on the bus, a simulated body when no hardware drives it."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import click

from netrobot.bus.session import SessionSettings, open_session
from netrobot.cli.options import session_options, stop_event
from netrobot.cli.paths import OUTPUT_DIR
from netrobot.shop.site import Site

if TYPE_CHECKING:
    from netrobot.robot.client import RobotController
    from netrobot.robot.speech import Speaker


@click.command()
@click.option("--id", "robot_id", default="robot-1", show_default=True,
              help="Robot id: reads behaviour/action/<id>, publishes robot/state/<id>.")
@click.option("--model", "model_dir", type=click.Path(exists=True, file_okay=False,
                                                      path_type=Path),
              help="Trained model directory: its learned shopkeeper stop locations become the "
                   "robot's named places (without it, the site's places).")
@click.option("--espeak/--no-espeak", default=None,
              help="Synthesise speech with espeak-ng (default: when it is on PATH); WAVs "
                   "are written only with --wav-dir.")
@click.option("--wav-dir", type=OUTPUT_DIR, default=None,
              help="Directory for each utterance's WAV (needs espeak-ng).")
@click.option("--speed", type=float, default=1.0, show_default=True,
              help="Controller seconds per wall-clock second (a faster simulated shop).")
@click.option("--instance", help="Service instance name (default: robot-<random>).")
@session_options(site_description=True)
def robot(robot_id: str, model_dir: Path | None, espeak: bool | None, wav_dir: Path | None,
          speed: float, instance: str | None, site: Site, settings: SessionSettings) -> None:
    """Robot actions and person tracks in, robot state (robot/state/<id>) out.

    Runs the robot controller at 10 Hz: it says each action's text and drives to the pose
    of its formation. The navigator integrates its own motion, so without hardware this is
    a simulated robot body on the bus.
    """
    from netrobot.robot.client import RobotClient
    from netrobot.robot.speech import Speaker

    controller = _controller(site, robot_id, model_dir, Speaker(espeak=espeak, wav_dir=wav_dir))
    stop = stop_event()
    with open_session(settings) as session:
        client = RobotClient(session, controller, speed=speed, site=settings.site,
                             instance=instance)
        with client:
            click.echo(f"robot {robot_id} ({client.instance}) running in {site.name} "
                       f"(Ctrl-C to stop)", err=True)
            stop.wait()


def _controller(site: Site, robot_id: str, model_dir: Path | None,
                speaker: Speaker | None = None) -> RobotController:
    """The robot's controller in ``site``, at the model's learned stops when one is given."""
    from netrobot.robot.client import RobotController

    stops = None
    if model_dir is not None:
        from netrobot.learning.model import ShopkeeperModel

        stops = ShopkeeperModel.load(model_dir).stops
    return RobotController.from_site(site, robot_id=robot_id, speaker=speaker,
                                     stop_centres=stops.centres_by_name() if stops else None)


@click.command()
@click.option("--robot-id", default="robot-1", show_default=True,
              help="Robot id: reads behaviour/action/<id>, publishes robot/state/<id>.")
@click.option("--model", "model_dir", type=click.Path(exists=True, file_okay=False,
                                                      path_type=Path),
              help="Trained model directory (its learned stop locations, as for robot).")
@click.option("--domain-id", type=click.IntRange(0, 232), default=0, show_default=True,
              envvar="ROS_DOMAIN_ID", help="The robot's ROS_DOMAIN_ID.")
@click.option("--namespace", default="", help="The adapter node's ROS namespace (/shop).")
@click.option("--goal-topic", default="/goal_pose", show_default=True,
              help="Where Nav2 takes goals (geometry_msgs/msg/PoseStamped).")
@click.option("--speech-topic", default="/speech", show_default=True,
              help="Where the robot's speech node takes text (std_msgs/msg/String).")
@click.option("--amcl-topic", default="/amcl_pose", show_default=True,
              help="Localisation in the map frame (PoseWithCovarianceStamped), preferred.")
@click.option("--odom-topic", default="/odom", show_default=True,
              help="Odometry (nav_msgs/msg/Odometry), used while no localisation arrives.")
@click.option("--frame-id", default="map", show_default=True,
              help="Frame of the goals: Nav2's map frame, which is the site's floor frame.")
@click.option("--instance", help="Service instance name (default: ros2-robot-<random>).")
@session_options(site_description=True)
def ros2(robot_id: str, model_dir: Path | None, domain_id: int, namespace: str,
         goal_topic: str, speech_topic: str, amcl_topic: str, odom_topic: str, frame_id: str,
         instance: str | None, site: Site, settings: SessionSettings) -> None:
    """A ROS 2 robot (Nav2 on rmw_zenoh) as the shop's robot, with no bridge.

    Speaks rmw_zenoh's own wire format on the same bus, so the robot sees ROS 2 nodes:
    each robot action becomes a goal on --goal-topic and its text a message on
    --speech-topic; the robot's pose (--amcl-topic, else --odom-topic) becomes
    robot/state/<id>. Start the robot's rmw_zenoh session connected to this bus (or this
    command with -e to the robot's router).
    """
    from netrobot.ros2 import wire
    from netrobot.ros2.adapter import Ros2Robot

    for topic in (goal_topic, speech_topic, amcl_topic, odom_topic):
        wire.check_topic(topic)  # before any session opens
    if namespace:
        wire.check_topic(namespace, "namespace")
    controller = _controller(site, robot_id, model_dir)
    stop = stop_event()
    with open_session(settings) as session:
        client = Ros2Robot(session, controller, domain_id=domain_id, namespace=namespace,
                           goal_topic=goal_topic, speech_topic=speech_topic,
                           amcl_topic=amcl_topic, odom_topic=odom_topic, frame_id=frame_id,
                           site=settings.site, instance=instance)
        with client:
            click.echo(f"ROS 2 robot {robot_id} ({client.instance}) on domain {domain_id} in "
                       f"{site.name} (Ctrl-C to stop)", err=True)
            stop.wait()


COMMANDS = [robot, ros2]
