"""Depth-camera drivers through their vendors' own libraries, without hardware.

Kinect v1: libfreenect's binding on a fakenect dump written from simulated frames, by the
``netrobot kinect`` command as its own process. RealSense: an SDK recording made by a
``rs.software_device`` fed simulated frames, played through the driver's pipeline. Orbbec: its
SDK has no software device, so only the missing SDK or device is checked.
"""

from __future__ import annotations

import glob
import importlib.util
import subprocess
import sys

import numpy as np
import pytest

from netrobot import codec, keys
from netrobot.bus.local import loopback_endpoint
from netrobot.bus.pubsub import SamplePublisher, subscribe_raw
from netrobot.bus.session import SessionSettings, open_session
from netrobot.messages import DepthFrame
from netrobot.perception.camera_service import DepthCameraService
from netrobot.perception.drivers import DeviceLost, Intrinsics
from netrobot.shop.site import Sensor, load_site
from netrobot.sim.depth import DepthRenderer, PersonPose
from tests.helpers import wait_until

SITE = load_site("camera-shop")


def simulated(model: str, n: int) -> list[np.ndarray]:
    """``n`` frames of a person walking under a ceiling sensor of ``model``."""
    sensor = Sensor(id="cam", model=model, x=2.0, y=2.0, height_m=3.0)
    renderer = DepthRenderer(SITE, sensor, seed=3)
    frames = []
    while len(frames) < n:
        frame = renderer.render([PersonPose(1.5 + 0.03 * len(frames), 2.0, 0.0, 1.7, 0.44)])
        if frame is not None:
            frames.append(frame)
    return frames


def received(session, site: str, publisher_peer=None) -> tuple[list, object]:
    """Depth frames of ``site`` arriving at ``session`` (once ``publisher_peer`` knows of
    the subscriber, so none published after this returns is missed)."""
    frames: list = []
    expr = keys.kind_expr("perception", "depth", site=site)
    sub = subscribe_raw(session, expr,
                        lambda raw: frames.append(codec.decode_depth(raw.wire, key=raw.key)))
    if publisher_peer is not None:
        probe = SamplePublisher(publisher_peer,
                                keys.key("perception", "depth", "probe", site=site),
                                DepthFrame.schema_name, source="probe")
        assert probe.wait_for_subscribers()
        probe.undeclare()
    return frames, sub


# --- Kinect v1 via fakenect --------------------------------------------------------------

def _freenect_ready() -> str | None:
    if not glob.glob("/usr/lib/*/fakenect/libfreenect.so.0.5"):
        return "fakenect is not installed (Debian libfreenect-bin; make test installs it as root)"
    if importlib.util.find_spec("freenect") is None:
        return ("libfreenect's binding 'freenect' is not installed (pip install freenect, "
                "after Debian libfreenect-dev; make test does both as root)")
    return None


@pytest.mark.skipif(_freenect_ready() is not None, reason=str(_freenect_ready()))
def test_kinect_v1_through_fakenect_end_to_end(tmp_path):
    from netrobot.perception.drivers.freenect import INTRINSICS, write_fakenect_dump

    frames = simulated("kinect_v1", 12)
    # 10 Hz: the sync API hands out the newest frame, so a slow reader would skip some
    dump = write_fakenect_dump(frames, tmp_path / "dump", rate_hz=10)
    endpoint = loopback_endpoint()
    with open_session(SessionSettings(listen=(endpoint,), site="live")) as session:
        got, sub = received(session, "live")
        proc = subprocess.run(
            [sys.executable, "-m", "netrobot", "kinect", "--driver", "freenect",
             "--playback", str(dump), "--sensor", "kinect-1", "-e", endpoint, "--site", "live"],
            capture_output=True, text=True, timeout=120)
        sub.undeclare()
    assert proc.returncode == 0, proc.stderr
    assert len(got) == len(frames)
    header, pixels = got[0]
    assert (header.width, header.height, header.depth_unit_m) == (640, 480, 0.001)
    assert (header.fx, header.cx) == (INTRINSICS.fx, INTRINSICS.cx)
    for (_, pixels), sent in zip(got, frames, strict=True):
        both = (pixels > 0) & (sent > 0)
        assert both.mean() > 0.9
        # the 11-bit disparity a Kinect v1 reports is 3 cm coarse at 3 m
        err = np.abs(pixels[both].astype(int) - sent[both].astype(int))
        assert np.median(err) < 15 and err.max() < 40


def test_disparity_round_trip_is_within_kinect_quantisation():
    from netrobot.perception.drivers.freenect import mm_to_raw, raw_to_mm

    mm = np.array([0, 500, 1000, 2000, 3000, 4000], dtype=np.uint16)
    back = raw_to_mm(mm_to_raw(mm))
    assert back[0] == 0
    assert np.all(np.abs(back[1:].astype(int) - mm[1:]) <= 0.0031 * (mm[1:] / 1000.0) ** 2
                  * 1000 / 2 + 1)


# --- RealSense via the SDK's software device and recording ----------------------------------

RS_INTRINSICS = Intrinsics(512, 424, 366.3, 366.3, 255.5, 211.5)


@pytest.fixture
def realsense_recording(tmp_path):
    pytest.importorskip("pyrealsense2", reason="pip install pyrealsense2 (a dependency)")
    from netrobot.perception.drivers.realsense import record_software_device

    frames = simulated("kinect_v2", 20)
    # the device drops frames 7 and 8 before they reach the host
    path = record_software_device(tmp_path / "cam.db3", frames, RS_INTRINSICS, skip=(7, 8))
    return path, frames


def test_realsense_recording_plays_through_the_pipeline(zenoh_peers, realsense_recording):
    from netrobot.perception.drivers.realsense import RealSenseSource

    path, frames = realsense_recording
    camera_peer, test_peer = zenoh_peers(2)
    got, sub = received(test_peer, "test", camera_peer)
    with DepthCameraService(camera_peer, RealSenseSource(playback=path), sensor_id="rs-1",
                            site="test") as camera:
        wait_until(camera.finished.is_set, timeout=30, what="end of the recording")
        wait_until(lambda: len(got) == len(frames) - 2, timeout=10,
                   what=f"every frame ({len(got)} received, {camera.counters.snapshot()})")
        counters = camera.counters.snapshot()
    sub.undeclare()
    assert counters["frames"] == 18 and counters["dropped"] == 2
    header, pixels = got[0]
    assert (header.width, header.height) == (512, 424)
    assert header.fx == pytest.approx(RS_INTRINSICS.fx) and header.cy == pytest.approx(211.5)
    assert header.depth_unit_m == pytest.approx(0.001)
    np.testing.assert_array_equal(pixels, frames[0])
    np.testing.assert_array_equal(got[-1][1], frames[-1])


def test_a_camera_lost_mid_stream_is_reopened_and_counts_survive(zenoh_peers,
                                                                 realsense_recording):
    from netrobot.perception.drivers.realsense import RealSenseSource

    class Unplugged(RealSenseSource):
        """The real SDK pipeline, whose cable is pulled once after five frames."""

        reads = 0

        def read(self, timeout_s=1.0):
            Unplugged.reads += 1
            if Unplugged.reads == 6:
                raise DeviceLost("USB device disconnected")
            return super().read(timeout_s)

    path, _ = realsense_recording
    camera_peer, _ = zenoh_peers(2)
    with DepthCameraService(camera_peer, Unplugged(playback=path), sensor_id="rs-1",
                            site="test", reopen_s=0.05) as camera:
        wait_until(camera.finished.is_set, timeout=30, what="end of the recording")
        health = camera.health()
    # five frames before the loss, then the reopened recording from its start
    assert health.counters["resets"] == 1
    assert health.counters["frames"] == 5 + 18 and health.counters["dropped"] == 2
    assert health.status == "ok"


# --- missing SDK or device: one line, exit code 2 --------------------------------------------

@pytest.mark.parametrize("driver, says", [
    ("realsense", "RealSense camera"),
    ("orbbec", "pyorbbecsdk2|Orbbec camera"),
    ("freenect", "freenect|Kinect v1"),
])
def test_missing_device_or_sdk_is_one_line_and_exit_2(driver, says):
    proc = subprocess.run(
        [sys.executable, "-m", "netrobot", "kinect", "--driver", driver, "--sensor", "k1",
         "-e", loopback_endpoint()], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    # vendor libraries print their own diagnostics (libfreenect without a newline)
    errors = [line[line.index("error:"):] for line in proc.stderr.splitlines()
              if "error:" in line]
    assert len(errors) == 1 and any(s in errors[0] for s in says.split("|"))
    assert "Traceback" not in proc.stderr
