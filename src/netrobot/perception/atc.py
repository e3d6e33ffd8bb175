"""Tracks as CSV in the layout of the ATC pedestrian tracking dataset, and back.

The ATC shopping-centre dataset (Brscic et al. 2013, https://dil.atr.jp/crest2010_HRI/ATC_dataset/)
is the reference corpus for people tracked by ceiling range sensors, so its layout lets our
tracks go through the tools written for it. One row per person per time step, no header::

    time, person id, x [mm], y [mm], z (height) [mm], velocity [mm/s], angle of motion [rad],
    facing angle [rad]

e.g. ``1351039728.980,9471001,-22366,2452,1261.421,780.711,-2.415,-2.441``. The dataset's
description calls the first column "time [ms] (unixtime + milliseconds/1000)", but its
values are Unix *seconds* with a millisecond fraction, as in the example; that is what
``time_unit="s"`` (the default) writes. ``time_unit="ms"`` writes integer milliseconds since
the epoch instead. Positions are whole millimetres as in the dataset; height and velocity
are millimetres with three decimals, angles radians with three decimals.

The ATC files always carry a facing angle. A track whose facing is not known yet (a person
who has stood still since appearing: front and back look alike from above) gets its motion
angle there by default, as the dataset's own tracker does for walkers
(``unknown_facing="motion"``); ``unknown_facing="nan"`` writes ``nan`` instead, which
:func:`read_atc_csv` reads back as ``None``.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, TextIO

from netrobot.perception.types import TrackEstimate, TrackState

COLUMNS = (
    "time",
    "person_id",
    "x_mm",
    "y_mm",
    "z_mm",
    "velocity_mm_s",
    "motion_angle_rad",
    "facing_angle_rad",
)
TimeUnit = Literal["s", "ms"]
PathOrFile = str | Path | TextIO


@dataclass(frozen=True, slots=True)
class AtcRow:
    """One row, in SI units (metres, m/s, radians; ``stamp_ns`` since the Unix epoch)."""

    stamp_ns: int
    person_id: int
    x: float
    y: float
    z: float
    speed_mps: float
    motion_angle_rad: float
    facing_rad: float | None

    @property
    def vx(self) -> float:
        return self.speed_mps * math.cos(self.motion_angle_rad)

    @property
    def vy(self) -> float:
        return self.speed_mps * math.sin(self.motion_angle_rad)


@contextlib.contextmanager
def _open(target: PathOrFile, mode: str) -> Iterator[TextIO]:
    if isinstance(target, str | Path):
        with open(target, mode, newline="", encoding="utf-8") as f:
            yield f
    else:
        yield target


def _motion_angle(track: TrackEstimate) -> float:
    """The tracker's held motion angle when it has one, else the velocity's direction."""
    angle = getattr(track, "motion_angle_rad", None)
    return float(angle) if angle is not None else math.atan2(track.vy, track.vx)


def write_atc_csv(
    tracks: Iterable[TrackEstimate],
    path_or_file: PathOrFile,
    *,
    states: Iterable[TrackState] | None = ("confirmed",),
    header: bool = False,
    time_unit: TimeUnit = "s",
    unknown_facing: Literal["motion", "nan"] = "motion",
) -> int:
    """Write one row per track estimate (in the order given); returns the rows written.

    Only estimates whose state is in ``states`` are written (``None``: all); the default
    leaves out tentative tracks and the predictions of lost ones, which the dataset, made of
    observations, does not contain."""
    if time_unit not in ("s", "ms"):
        raise ValueError(f"time_unit must be 's' or 'ms', not {time_unit!r}")
    allowed = None if states is None else set(states)
    rows = 0
    with _open(path_or_file, "w") as f:
        w = csv.writer(f, lineterminator="\n")
        if header:
            w.writerow(COLUMNS)
        for t in tracks:
            if allowed is not None and t.state not in allowed:
                continue
            motion = _motion_angle(t)
            if t.facing_rad is not None:
                facing = f"{t.facing_rad:.3f}"
            else:
                facing = f"{motion:.3f}" if unknown_facing == "motion" else "nan"
            if time_unit == "s":
                ms = round(t.stamp_ns / 1e6)
                stamp = f"{ms // 1000}.{ms % 1000:03d}"
            else:
                stamp = str(round(t.stamp_ns / 1e6))
            w.writerow(
                (
                    stamp,
                    t.track_id,
                    round(t.x * 1000),
                    round(t.y * 1000),
                    f"{t.height_m * 1000:.3f}",
                    f"{math.hypot(t.vx, t.vy) * 1000:.3f}",
                    f"{motion:.3f}",
                    facing,
                )
            )
            rows += 1
    return rows


def _stamp_ns(text: str, time_unit: TimeUnit | None) -> int:
    unit = time_unit or ("s" if "." in text or abs(float(text)) < 1e11 else "ms")
    if unit == "s":
        whole, _, frac = text.partition(".")
        sign = -1 if whole.startswith("-") else 1
        ns = abs(int(whole or "0")) * 10**9 + int((frac + "000000000")[:9])
        return sign * ns
    return round(float(text) * 1e6)


def read_atc_csv(
    path_or_file: PathOrFile, *, time_unit: TimeUnit | None = None
) -> list[AtcRow]:
    """Read an ATC-layout CSV (ours or the dataset's); a header line is skipped.

    ``time_unit=None`` tells seconds from milliseconds by the value (a decimal point, or a
    number too small for milliseconds since 1973, means seconds)."""
    out: list[AtcRow] = []
    with _open(path_or_file, "r") as f:
        for n, row in enumerate(csv.reader(f)):
            if not row or (n == 0 and row[0].strip() == COLUMNS[0]):
                continue
            if len(row) != len(COLUMNS):
                raise ValueError(f"line {n + 1}: {len(row)} columns, expected {len(COLUMNS)}")
            facing = float(row[7])
            out.append(
                AtcRow(
                    stamp_ns=_stamp_ns(row[0].strip(), time_unit),
                    person_id=int(row[1]),
                    x=float(row[2]) / 1000,
                    y=float(row[3]) / 1000,
                    z=float(row[4]) / 1000,
                    speed_mps=float(row[5]) / 1000,
                    motion_angle_rad=float(row[6]),
                    facing_rad=None if math.isnan(facing) else facing,
                )
            )
    return out


def atc_text(tracks: Iterable[TrackEstimate], **options: object) -> str:
    """The CSV as a string (for tests and small exports)."""
    buf = io.StringIO()
    write_atc_csv(tracks, buf, **options)  # type: ignore[arg-type]
    return buf.getvalue()
