"""calibrate: each ceiling sensor's pose from a recording of the shop's own depth frames."""

from __future__ import annotations

from pathlib import Path

import click

from netrobot.cli.options import skip_damaged_option
from netrobot.cli.paths import OUTPUT_FILE
from netrobot.recording.reader import DamageLog


def _mark(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise click.BadParameter(f"{text!r} is not a floor point X,Y in metres") from None
    return x, y


@click.command()
@click.argument("recordings", nargs=-1, required=True,
                type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--site", "site_ref", required=True, metavar="NAME|FILE",
              help="The site file whose sensors to calibrate (its poses are the first guess).")
@click.option("-o", "--output", required=True, type=OUTPUT_FILE,
              help="The calibrated site file to write.")
@click.option("--anchor", default=None, help="A sensor whose pose in the site file is exact "
                                              "(measured); fixes the shop's frame.")
@click.option("--mark", "marks", multiple=True, metavar="X,Y",
              help="A marked floor point (metres) someone stood on, alone, during the first "
                   "--marks-until seconds; two or more fix the shop's frame without an anchor.")
@click.option("--marks-until", type=float, default=None, metavar="S",
              help="Seconds from the recording's start during which the marks were stood on "
                   "(default: the whole recording).")
@click.option("--plot", "plot_path", type=OUTPUT_FILE, default=None,
              help="Also plot each sensor's residuals to this PNG.")
@skip_damaged_option
def calibrate(recordings: tuple[Path, ...], site_ref: str, output: Path, anchor: str | None,
              marks: tuple[str, ...], marks_until: float | None, plot_path: Path | None,
              damage: DamageLog | None) -> None:
    """Calibrate the site's ceiling sensors from recorded depth frames that start with the
    empty shop and then show people walking through the overlaps: height and tilt from the
    floor, x, y and yaw from people seen by two sensors at once. Writes the site with the
    calibrated poses and their uncertainty."""
    from netrobot import codec, keys
    from netrobot.perception.calibration import calibrate as run
    from netrobot.perception.services import millimetres
    from netrobot.recording.reader import read_messages
    from netrobot.shop.site import load_site, write_site

    site = load_site(site_ref)

    def frames():
        for msg in read_messages(recordings, topics=[f"{keys.ROOT}/*/perception/depth/*"],
                                 include_invalid=False, on_damage=damage):
            header, pixels = codec.decode_depth(msg.wire(), key=msg.topic)
            yield msg.topic.rsplit("/", 1)[-1], header.stamp_ns, millimetres(header, pixels)

    result = run(site, frames(), anchor=anchor, marks=[_mark(m) for m in marks],
                 marks_until_s=marks_until)
    write_site(result.site(site), output)
    for sid, pose in result.poses.items():
        floor = result.floors.get(sid)
        click.echo(f"{sid}: x {pose.x:.3f} ± {pose.sigma_x_m:.3f} m, y {pose.y:.3f} ± "
                   f"{pose.sigma_y_m:.3f} m, yaw {pose.yaw_rad * 57.29578:.2f} deg, "
                   f"{pose.observations} matched, residual {pose.residual_rms_m:.3f} m"
                   + (f", height {floor.height_m:.3f} m, tilt {floor.tilt_deg:.2f} deg"
                      if floor else ", no floor seen"), err=True)
    if plot_path is not None:
        from netrobot.perception.calibration import plot_residuals
        click.echo(f"plot: {plot_residuals(result, plot_path)}", err=True)
    click.echo(str(output))


COMMANDS = [calibrate]
