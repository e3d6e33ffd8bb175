"""Installation error: the simulated shop's sensors hang where a real installer put them, not
where the site file says.

A real site plan is never exact to the centimetre and degree; the simulator renders depth
from *true* poses drawn around the site file's nominal ones (Gaussian, seeded), while every
production service keeps reading the nominal site file, as in a real shop before
calibration. Tilt is not modelled (the camera model assumes a level sensor).
"""

from __future__ import annotations

import msgspec
import numpy as np

from netrobot.shop.site import Site

SIGMA_M = 0.05
SIGMA_DEG = 2.0


def installed_site(site: Site, *, seed: int, sigma_m: float = SIGMA_M,
                   sigma_deg: float = SIGMA_DEG) -> Site:
    """``site`` with every sensor moved by N(0, sigma_m) in x, y and height and turned by
    N(0, sigma_deg) in yaw: the poses the shop's sensors truly have."""
    rng = np.random.default_rng([seed, 18])
    sensors = []
    for sensor in site.sensors:
        dx, dy, dh = rng.normal(0.0, sigma_m, 3)
        sensors.append(msgspec.structs.replace(
            sensor, x=sensor.x + float(dx), y=sensor.y + float(dy),
            height_m=sensor.height_m + float(dh),
            yaw_deg=sensor.yaw_deg + float(rng.normal(0.0, sigma_deg))))
    return msgspec.structs.replace(site, sensors=sensors)
