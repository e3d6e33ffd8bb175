"""``python -m netrobot.demo.world``: the robot-served simulated shop as its own process,
for ``netrobot demo`` (which starts the services and the robot as ``netrobot`` commands)."""

from __future__ import annotations

from pathlib import Path

import click
import msgspec

from netrobot.bus.session import SessionSettings, open_session
from netrobot.cli.options import session_options
from netrobot.sim.robot_world import ROBOT_ID, RobotWorld, plans_for
from netrobot.sim.scenario import load_scenario


@click.command()
@click.option("--scenario", default="camera-shop", show_default=True,
              help="A shipped scenario's name or a scenario file; the bus site is its site.")
@click.option("--customers", type=int, default=3, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--speed", type=float, default=1.0, show_default=True,
              help="Simulated seconds per wall-clock second.")
@click.option("--robot-id", default=ROBOT_ID, show_default=True)
@click.option("--frames", "frames_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Write the simulated frames (msgpack) here for plotting.")
@click.option("--exchanges", "exchanges_path", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--sensors", type=click.Choice(["depth", "model"]), default="depth",
              show_default=True,
              help="What the ceiling sensors publish: depth frames (of sensors with someone in "
                   "view, the robot in them) for detector services, or detections from the "
                   "detection-level sensor model for a tracker service.")
@click.option("--rate-hz", type=float, default=10.0, show_default=True,
              help="Sensor frame rate.")
@session_options(site=False)
def main(scenario: str, customers: int, seed: int, speed: float, robot_id: str,
         frames_path: Path | None, exchanges_path: Path | None, sensors: str, rate_hz: float,
         settings: SessionSettings) -> None:
    """Run the robot-served shop until the last customer has left."""
    shop = load_scenario(scenario)
    with open_session(settings) as session:
        world = RobotWorld(session, shop, plans_for(shop, customers, seed), robot_id=robot_id,
                           seed=seed, speed=speed, start_delay_s=0.5,
                           depth=sensors == "depth", detections=sensors == "model",
                           rate_hz=rate_hz)
        with world:
            world.wait_finished()
    if frames_path is not None:
        frames_path.write_bytes(msgspec.msgpack.encode(world.frames))
    if exchanges_path is not None:
        exchanges_path.write_bytes(msgspec.json.encode(world.exchanges))


if __name__ == "__main__":
    main()
