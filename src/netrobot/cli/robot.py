"""robot: the robot client on the bus, a simulated body when no hardware drives it."""

from __future__ import annotations

from pathlib import Path

import click

from netrobot.bus.session import SessionSettings, open_session
from netrobot.cli.options import session_options, stop_event
from netrobot.cli.paths import OUTPUT_DIR


@click.command()
@click.option("--id", "robot_id", default="robot-1", show_default=True,
              help="Robot id: reads behaviour/action/<id>, publishes robot/state/<id>.")
@click.option("--scenario", default="camera-shop", show_default=True,
              help="Shop scenario (name or YAML path): floor plan, products, waiting spot.")
@click.option("--espeak/--no-espeak", default=None,
              help="Synthesise speech with espeak-ng (default: when it is on PATH); WAVs "
                   "are written only with --wav-dir.")
@click.option("--wav-dir", type=OUTPUT_DIR, default=None,
              help="Directory for each utterance's WAV (needs espeak-ng).")
@click.option("--speed", type=float, default=1.0, show_default=True,
              help="Controller seconds per wall-clock second (a faster simulated shop).")
@click.option("--instance", help="Service instance name (default: robot-<random>).")
@session_options()
def robot(robot_id: str, scenario: str, espeak: bool | None, wav_dir: Path | None, speed: float,
          instance: str | None, settings: SessionSettings) -> None:
    """Robot actions and person tracks in, robot state (robot/state/<id>) out.

    Runs the robot controller at 10 Hz: it says each action's text and drives to the pose
    of its formation. The navigator integrates its own motion, so without hardware this is
    a simulated robot body on the bus.
    """
    from netrobot.robot.client import RobotClient, RobotController
    from netrobot.robot.speech import Speaker
    from netrobot.sim.scenario import load_scenario

    shop = load_scenario(scenario)  # before the session: a bad name fails at once
    speaker = Speaker(espeak=espeak, wav_dir=wav_dir)
    controller = RobotController.from_scenario(shop, robot_id=robot_id, speaker=speaker)
    stop = stop_event()
    with open_session(settings) as session:
        client = RobotClient(session, controller, speed=speed, site=settings.site,
                             instance=instance)
        with client:
            click.echo(f"robot {robot_id} ({client.instance}) running in {shop.name} "
                       f"(Ctrl-C to stop)", err=True)
            stop.wait()


COMMANDS = [robot]
