"""detect, track, kinect, export-atc: ceiling-sensor perception on the bus."""

from __future__ import annotations

from pathlib import Path

import click
import msgspec

from netrobot import keys
from netrobot.bus.session import SessionSettings, open_session
from netrobot.cli.options import (
    service_options,
    session_options,
    skip_damaged_option,
    stop_event,
)
from netrobot.cli.paths import OUTPUT_FILE
from netrobot.errors import SampleError
from netrobot.messages import PersonTrack
from netrobot.perception.drivers import DRIVERS
from netrobot.recording.reader import DamageLog
from netrobot.shop.site import Site


def _run(service, stop) -> None:
    with service:
        stop.wait()


@click.command()
@click.option("--sensor", "sensor_id", required=True, help="Sensor id, e.g. kinect-1.")
@service_options()
@session_options(site_description=True)
def detect(sensor_id: str, site: Site, settings: SessionSettings, service: dict) -> None:
    """Person detector for one ceiling sensor of the site (its pose and model give the
    camera): depth frames in, detections out."""
    import cv2

    from netrobot.perception.detector import PersonDetector
    from netrobot.perception.services import DetectorService
    from netrobot.shop.camera import CameraModel

    cv2.setNumThreads(1)  # one core per sensor: OpenCV's own threads only add contention
    sensor = site.sensor(sensor_id)
    detector = PersonDetector(camera=CameraModel.from_sensor(sensor), sensor_id=sensor_id)
    stop = stop_event()
    with open_session(settings) as session:
        _run(DetectorService(session, detector, sensor_id=sensor_id, site=settings.site,
                             **service), stop)


@click.command()
@service_options()
@session_options()
def track(settings: SessionSettings, service: dict) -> None:
    """Multi-sensor tracker: detections of every sensor in, person tracks out."""
    from netrobot.perception.services import TrackerService
    from netrobot.perception.tracker import Tracker

    stop = stop_event()
    with open_session(settings) as session:
        _run(TrackerService(session, Tracker(), site=settings.site, **service), stop)


@click.command()
@click.option("--driver", type=click.Choice(DRIVERS), default="freenect", show_default=True,
              help="freenect: Kinect v1 (libfreenect); realsense: Intel RealSense "
                   "(pyrealsense2); orbbec: Orbbec (pyorbbecsdk2).")
@click.option("--sensor", "sensor_id", required=True, help="Sensor id to publish as.")
@click.option("--index", type=int, default=0, show_default=True,
              help="Device index (freenect, orbbec).")
@click.option("--serial", default=None, help="Camera serial number (realsense).")
@click.option("--playback", type=click.Path(exists=True, path_type=Path), default=None,
              help="Replay a recording through the vendor library instead of a camera: a "
                   "fakenect dump directory (freenect) or an SDK recording (realsense).")
@service_options(speed=False)
@session_options()
def kinect(driver: str, sensor_id: str, index: int, serial: str | None, playback: Path | None,
           settings: SessionSettings, service: dict) -> None:
    """Publish a ceiling depth camera's frames with its intrinsics and depth unit; a camera
    that goes away is reopened (drops and resets are counted in health)."""
    from netrobot.perception.camera_service import DepthCameraService
    from netrobot.perception.drivers import make_source

    source = make_source(driver, index=index, serial=serial, playback=playback)
    stop = stop_event()
    with open_session(settings) as session, DepthCameraService(
            session, source, sensor_id=sensor_id, site=settings.site, **service) as camera:
        while not stop.wait(0.1) and not camera.finished.is_set():
            pass


@click.command("export-atc")
@click.argument("files", nargs=-1, required=True,
                type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("-o", "--output", required=True, type=OUTPUT_FILE, help="The CSV to write.")
@click.option("--truth", is_flag=True, help="Export simulator ground truth instead of tracks.")
@skip_damaged_option
def export_atc(files: tuple[Path, ...], output: Path, truth: bool,
               damage: DamageLog | None) -> None:
    """Person tracks of recordings as ATC pedestrian-dataset CSV (time ms, id, x/y/z mm, ...)."""
    from netrobot.perception.atc import write_atc_csv
    from netrobot.perception.types import TrackEstimate
    from netrobot.recording.reader import read_messages

    kind = "truth" if truth else "perception"
    decoder = msgspec.json.Decoder(PersonTrack)
    rows = []
    for msg in read_messages(files, topics=[f"{keys.ROOT}/*/{kind}/track/*"],
                             include_invalid=False, on_damage=damage):
        try:
            t = decoder.decode(msg.data)
        except msgspec.DecodeError as exc:
            raise SampleError("schema", f"not a PersonTrack ({exc})", key=msg.topic) from exc
        rows.append(TrackEstimate(t.track_id, t.stamp_ns, t.x, t.y, t.vx, t.vy, t.height_m,
                                  t.state, t.facing_angle_rad))
    write_atc_csv(rows, output)
    click.echo(f"{len(rows)} rows to {output}", err=True)


COMMANDS = [detect, track, kinect, export_atc]
