"""robot: the robot client on the bus, a simulated body when no hardware drives it."""

from __future__ import annotations

from pathlib import Path

import click

from netrobot.bus.session import SessionSettings, open_session
from netrobot.cli.options import session_options, stop_event
from netrobot.cli.paths import OUTPUT_DIR
from netrobot.shop.site import Site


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
    from netrobot.robot.client import RobotClient, RobotController
    from netrobot.robot.speech import Speaker

    stops = None
    if model_dir is not None:
        from netrobot.learning.model import ShopkeeperModel

        stops = ShopkeeperModel.load(model_dir).stops
    speaker = Speaker(espeak=espeak, wav_dir=wav_dir)
    controller = RobotController.from_site(site, robot_id=robot_id, speaker=speaker,
                                           stop_centres=stops.centres_by_name() if stops else None)
    stop = stop_event()
    with open_session(settings) as session:
        client = RobotClient(session, controller, speed=speed, site=settings.site,
                             instance=instance)
        with client:
            click.echo(f"robot {robot_id} ({client.instance}) running in {site.name} "
                       f"(Ctrl-C to stop)", err=True)
            stop.wait()


COMMANDS = [robot]
