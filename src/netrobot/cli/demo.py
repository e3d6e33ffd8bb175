"""``netrobot demo``: a small live pipeline on the embedded default, end to end.

Until the shop demo exists this shows the backbone: publishers (a ceiling depth sensor, a
tracker, a phone) on one peer, the recorder service on another, then the recording's summary.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import click
import numpy as np
from tqdm import tqdm

from netrobot import keys
from netrobot.bus.local import local_peers
from netrobot.bus.pubsub import SamplePublisher
from netrobot.cli.recordings import info
from netrobot.messages import AsrUtterance, DepthFrame, PersonTrack
from netrobot.recording.recorder import Recorder, RecorderConfig

SITE = "demo"
WIDTH, HEIGHT = 512, 424


def _depth_image(t: float, floor_mm: int = 3000) -> np.ndarray:
    """An empty floor seen from 3 m with one person-sized disc walking across it."""
    yy, xx = np.mgrid[0:HEIGHT, 0:WIDTH]
    cx, cy = WIDTH / 2 + 150 * math.cos(t / 2), HEIGHT / 2 + 100 * math.sin(t / 2)
    image = np.full((HEIGHT, WIDTH), floor_mm, np.uint16)
    image[(xx - cx) ** 2 + (yy - cy) ** 2 < 30**2] = floor_mm - 1700
    return image


def run_demo(output: Path, duration_s: float) -> list[Path]:
    with local_peers(2, site=SITE) as (recorder_peer, sensor_peer):
        config = RecorderConfig(output=output, key_exprs=(keys.site_root(SITE),))
        recorder = Recorder(recorder_peer, config, site=SITE, instance="recorder-demo")
        with recorder:
            depth = SamplePublisher(
                sensor_peer,
                keys.key("perception", "depth", "kinect-1", site=SITE),
                DepthFrame.schema_name,
                source="kinect-1",
            )
            track = SamplePublisher(
                sensor_peer,
                keys.key("perception", "track", 1, site=SITE),
                PersonTrack.schema_name,
                source="tracker-demo",
            )
            phone = SamplePublisher(
                sensor_peer,
                keys.key("speech", "utterance", "phone-1", site=SITE),
                AsrUtterance.schema_name,
                source="asr-demo",
            )
            for pub in (depth, track, phone):
                pub.wait_for_subscribers()
            start = time.monotonic()
            frames = int(duration_s * 30)
            for i in tqdm(range(frames), desc="publishing", unit="frame"):
                t = i / 30
                depth.put_depth(
                    DepthFrame(
                        stamp_ns=0,
                        frame_id="kinect-1",
                        source="",
                        seq=0,
                        width=WIDTH,
                        height=HEIGHT,
                    ),
                    _depth_image(t),
                )
                track.put(
                    PersonTrack(
                        stamp_ns=0,
                        frame_id="world",
                        source="",
                        seq=0,
                        track_id=1,
                        x=1.5 * math.cos(t / 2),
                        y=1.0 * math.sin(t / 2),
                        vx=-0.75 * math.sin(t / 2),
                        vy=0.5 * math.cos(t / 2),
                        speed=0.6,
                        motion_angle_rad=t / 2,
                        height_m=1.7,
                        state="confirmed",
                        role="customer",
                    )
                )
                if i % 60 == 0:
                    now = time.time_ns()
                    phone.put(
                        AsrUtterance(
                            stamp_ns=0,
                            frame_id="world",
                            source="",
                            seq=0,
                            utterance_id=f"u{i}",
                            device_id="phone-1",
                            speaker_role="customer",
                            tap_start_ns=now - 10**9,
                            tap_end_ns=now,
                            text="how much is this camera",
                            confidence=0.8,
                            language="en-US",
                        )
                    )
                time.sleep(max(0.0, start + (i + 1) / 30 - time.monotonic()))
            # A malformed sample: recorded raw, counted, nothing crashes.
            sensor_peer.put(
                keys.key("perception", "track", 2, site=SITE),
                b"{not json",
                encoding="application/json;netrobot.PersonTrack",
            )
            time.sleep(0.2)
    return recorder.writer.paths


@click.command()
@click.option(
    "-o",
    "--output",
    type=click.Path(path_type=Path),
    default=Path("recordings"),
    show_default=True,
    help="Directory for the recording.",
)
@click.option(
    "--duration",
    type=float,
    default=5.0,
    show_default=True,
    help="Seconds of live data to publish.",
)
@click.pass_context
def demo(ctx: click.Context, output: Path, duration: float) -> None:
    """Run the embedded demo: live publishers -> recorder -> summary of the MCAP file."""
    paths = run_demo(output, duration)
    for path in paths:
        click.echo(f"wrote {path}")
    ctx.invoke(info, files=tuple(paths), as_json=False)


COMMANDS = [demo]
