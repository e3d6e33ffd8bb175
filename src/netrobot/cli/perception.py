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
    site_option,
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
@click.option("--sensor", "sensor_ids", required=True, multiple=True,
              help="Sensor id, e.g. kinect-1 (repeatable: one detector per sensor, in this "
                   "process).")
@service_options()
@session_options(site_description=True)
def detect(sensor_ids: tuple[str, ...], site: Site, settings: SessionSettings,
           service: dict) -> None:
    """Person detector for ceiling sensors of the site (each sensor's pose and model give its
    camera): depth frames in, detections out."""
    import contextlib

    import cv2

    from netrobot.perception.detector import PersonDetector
    from netrobot.perception.services import DetectorService
    from netrobot.shop.camera import CameraModel

    cv2.setNumThreads(1)  # one core per sensor: OpenCV's own threads only add contention
    sensors = [site.sensor(s) for s in sensor_ids]  # an unknown id fails before the session
    stop = stop_event()
    with open_session(settings) as session, contextlib.ExitStack() as running:
        for sensor in sensors:
            detector = PersonDetector(camera=CameraModel.from_sensor(sensor),
                                      sensor_id=sensor.id)
            kwargs = dict(service)
            if len(sensors) > 1 and kwargs.get("instance"):
                kwargs["instance"] = f"{kwargs['instance']}-{sensor.id}"
            running.enter_context(DetectorService(session, detector, sensor_id=sensor.id,
                                                  site=settings.site, **kwargs))
        stop.wait()


@click.command()
@click.option("--frame-rate", type=float, default=30.0, show_default=True,
              help="The sensors' frame rate (Hz): the time-outs that count missed frames.")
@service_options()
@session_options(site_description=True)
def track(frame_rate: float, site: Site, settings: SessionSettings, service: dict) -> None:
    """Multi-sensor tracker: detections of every sensor in, person tracks out (the robot's
    labelled from its robot/state; a track lost at the site's door has left)."""
    from netrobot.perception.services import TrackerService
    from netrobot.perception.stream import tracker_for

    stop = stop_event()
    with open_session(settings) as session:
        _run(TrackerService(session, tracker_for(site, frame_rate), site=settings.site,
                            **service), stop)


@click.command()
@click.argument("inputs", nargs=-1, required=True,
                type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("-o", "--output", type=OUTPUT_FILE, required=True,
              help="The perceived recording (never overwritten).")
@click.option("--workers", type=click.IntRange(min=0), default=0, show_default=True,
              help="Detector processes (sensor groups); 0: one per core.")
@click.option("--frame-rate", type=float, default=None,
              help="The sensors' frame rate (Hz); default: the recording's rate_hz metadata, "
                   "else 30.")
@site_option(help="The site the recording is of (its sensors, door and shopkeeper home): a "
             "shipped site's name or a site file.")
def perceive(inputs: tuple[Path, ...], output: Path, workers: int, frame_rate: float | None,
             site: str) -> None:
    """Run the detectors, the tracker and the speaker association over recordings, as the
    live services would have, on every core; write the result to OUTPUT.

    Depth frames go through one detector per sensor (sensor groups in worker processes);
    detections (recorded, or just computed) through the tracker, the robot labelled from
    robot/state; phones heard in speech/utterance are associated with their speakers'
    tracks. Everything else is copied; tracks and associations in the inputs are replaced.
    """
    from netrobot.perception.batch import perceive as run_perceive
    from netrobot.recording.merge import check_input
    from netrobot.shop.site import load_site

    for path in inputs:
        check_input(path)
    shop = load_site(site)
    rate = frame_rate or _recorded_rate(inputs) or 30.0
    result = run_perceive(inputs, output, shop, workers=workers or None, rate_hz=rate)
    for path in result.paths:
        click.echo(str(path))
    speed = (f" ({result.frames_per_s:.0f} frames/s, {result.workers} processes)"
             if result.frames else "")
    click.echo(f"{result.frames} depth frames detected{speed}; {result.tracks} track samples, "
               f"{result.associations} associations at {rate:g} Hz", err=True)


def _recorded_rate(paths: tuple[Path, ...]) -> float | None:
    """The ``rate_hz`` a simulated recording's metadata gives, if any."""
    from netrobot.recording.summary import summarize

    for name, data in summarize(list(paths)).metadata.items():
        if name.endswith(":netrobot") and data.get("rate_hz"):
            return float(data["rate_hz"])
    return None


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


COMMANDS = [detect, track, perceive, kinect, export_atc]
