"""The site description: the shop as its installation describes it, read by every service.

A site is YAML (``sites/camera-shop.yaml`` is the shipped example): the room and its
furniture, the product displays with each product's attribute table, the named places people
stop at (door, counter, viewpoints), the ceiling sensors with their model and pose, and the
robot's home. Nothing in it is simulated: the simulator's people, dialogue and recogniser
errors are a *scenario* (the simulator's, under ``scenarios/``), which names a site.

Coordinates are metres in the site's world frame: x along the room's width, y along its
depth, z up from the floor; angles are degrees in the file (radians in code),
counter-clockwise from +x. A site's ``name`` is its name on the bus, the ``<site>`` chunk of
every key (``netrobot/<site>/...``).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Literal

import msgspec
import msgspec.yaml

from netrobot.errors import ConfigError, KeyExprError
from netrobot.geometry import XY
from netrobot.keys import check_chunk
from netrobot.yamlfile import read_yaml, shipped_dir, shipped_names


class _Spec(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    pass


class Box(_Spec, kw_only=True):
    """An axis-aligned static solid on the floor (counter, display table, shelf)."""

    name: str
    x: float
    y: float
    width: float
    depth: float
    height: float

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        return (
            abs(x - self.x) <= self.width / 2 + margin
            and abs(y - self.y) <= self.depth / 2 + margin
        )


class Place(_Spec, kw_only=True):
    """A named spot people stop at; ``facing_deg`` is how a person there usually faces."""

    name: str
    x: float
    y: float
    facing_deg: float = 0.0


class Display(_Spec, kw_only=True):
    """A product display: the table it stands on and the spot a customer looks at it from."""

    product: str
    table: Box
    viewpoint: Place

    @property
    def product_point(self) -> tuple[float, float, float]:
        """Where the product itself is: above its table's centre (what people point at)."""
        return (self.table.x, self.table.y, self.table.height + 0.1)


class Product(_Spec, kw_only=True):
    """A product and its attribute table (``price: 650 dollars``): what the robot states."""

    id: str
    brand: str
    model: str
    attributes: dict[str, str]


class Room(_Spec, kw_only=True):
    width: float
    depth: float
    wall_height: float = 2.7
    door: Place
    counter: Box
    shopkeeper_home: Place
    obstacles: list[Box] = []


SensorModel = Literal["kinect_v1", "kinect_v2"]
SENSOR_MODELS: dict[str, dict[str, float]] = {
    # width, height (pixels), horizontal and vertical field of view (degrees), range (m)
    "kinect_v1": {"width": 640, "height": 480, "hfov": 57.0, "vfov": 43.0,
                  "min_m": 0.8, "max_m": 4.0},
    "kinect_v2": {"width": 512, "height": 424, "hfov": 70.6, "vfov": 60.0,
                  "min_m": 0.5, "max_m": 4.5},
}


class SensorCalibration(_Spec, kw_only=True):
    """How ``netrobot calibrate`` measured a sensor's pose: 1-sigma uncertainties, the
    tilt it found (the camera model assumes a level sensor), and the evidence."""

    sigma_x_m: float
    sigma_y_m: float
    sigma_yaw_deg: float
    tilt_deg: float
    observations: int
    """Detections of people matched with another sensor's (or on a marked point)."""
    residual_rms_m: float


class Sensor(_Spec, kw_only=True):
    """A ceiling depth camera looking straight down, rotated ``yaw_deg`` about the vertical."""

    id: str
    model: SensorModel = "kinect_v2"
    x: float
    y: float
    height_m: float = 3.0
    yaw_deg: float = 0.0
    fx: float | None = None
    fy: float | None = None
    calibration: SensorCalibration | None = None
    """Set by calibration: the pose above was measured, not planned."""

    @property
    def width(self) -> int:
        return int(SENSOR_MODELS[self.model]["width"])

    @property
    def height(self) -> int:
        return int(SENSOR_MODELS[self.model]["height"])

    @property
    def focal(self) -> tuple[float, float]:
        """(fx, fy) in pixels, from the model's field of view unless given."""
        d = SENSOR_MODELS[self.model]
        fx = self.fx or (d["width"] / 2) / math.tan(math.radians(d["hfov"]) / 2)
        fy = self.fy or (d["height"] / 2) / math.tan(math.radians(d["vfov"]) / 2)
        return fx, fy

    @property
    def range_m(self) -> tuple[float, float]:
        d = SENSOR_MODELS[self.model]
        return d["min_m"], d["max_m"]


class RobotSpec(_Spec, kw_only=True):
    """The robot's place in the shop: where it waits, and how much floor it needs."""

    home: str | None = None
    """A named place (default: the shopkeeper's home, the counter)."""
    radius_m: float = 0.25


class Site(_Spec, kw_only=True):
    """One shop: layout, products, sensors and robot (see the module docstring)."""

    name: str
    """The site's name on the bus (the ``<site>`` chunk of every key)."""
    description: str = ""
    room: Room
    displays: list[Display]
    products: list[Product]
    sensors: list[Sensor]
    robot: RobotSpec = RobotSpec()

    @property
    def places(self) -> dict[str, Place]:
        """Every named stop place: door, counter (shopkeeper's home) and product viewpoints."""
        out = {
            self.room.door.name: self.room.door,
            self.room.shopkeeper_home.name: self.room.shopkeeper_home,
        }
        out.update({d.product: d.viewpoint for d in self.displays})
        return out

    @property
    def obstacles(self) -> list[Box]:
        return [self.room.counter, *self.room.obstacles, *(d.table for d in self.displays)]

    @property
    def robot_home(self) -> Place:
        return self.places[self.robot.home or self.room.shopkeeper_home.name]

    def product(self, product_id: str) -> Product:
        return next(p for p in self.products if p.id == product_id)

    def display(self, product_id: str) -> Display:
        """The display of ``product_id``; a :class:`ConfigError` listing the known ones if none."""
        for display in self.displays:
            if display.product == product_id:
                return display
        known = ", ".join(d.product for d in self.displays)
        raise ConfigError(f"no display of {product_id!r} in site {self.name!r}; known: {known}")

    def sensor(self, sensor_id: str) -> Sensor:
        """The sensor ``sensor_id``; a :class:`ConfigError` listing the known ones if none."""
        for sensor in self.sensors:
            if sensor.id == sensor_id:
                return sensor
        known = ", ".join(s.id for s in self.sensors)
        raise ConfigError(f"no sensor {sensor_id!r} in site {self.name!r}; known: {known}")

    def place_positions(self) -> dict[str, XY]:
        """Named places by upper-case name (as learning names stop locations)."""
        return {name.upper(): (p.x, p.y) for name, p in self.places.items()}

    def product_positions(self) -> dict[str, XY]:
        """Each product's display table by upper-case product id (``PRESENT_X`` targets)."""
        return {d.product.upper(): (d.table.x, d.table.y) for d in self.displays}


def check_site(site: Site, origin: str = "site") -> Site:
    """Checks that types alone cannot express; raises :class:`ConfigError` naming the field."""

    def fail(where: str, what: str) -> None:
        raise ConfigError(f"{origin}: {where}: {what}")

    try:
        check_chunk(site.name, "site name")
    except KeyExprError as exc:
        fail("name", str(exc))
    room = site.room
    if room.width <= 0 or room.depth <= 0:
        fail("room", "width and depth must be positive")
    product_ids = [p.id for p in site.products]
    if len(set(product_ids)) != len(product_ids):
        fail("products", "product ids must be unique")
    for i, display in enumerate(site.displays):
        if display.product not in product_ids:
            fail(f"displays[{i}].product", f"{display.product!r} is not a product id {product_ids}")
    for where, place in [
        ("room.door", room.door),
        ("room.shopkeeper_home", room.shopkeeper_home),
        *((f"displays[{i}].viewpoint", d.viewpoint) for i, d in enumerate(site.displays)),
    ]:
        if not (0 <= place.x <= room.width and 0 <= place.y <= room.depth):
            fail(
                where, f"({place.x}, {place.y}) lies outside the {room.width} x {room.depth} m room"
            )
        for box in site.obstacles:
            if box.contains(place.x, place.y, margin=0.15):
                fail(where, f"({place.x}, {place.y}) is inside or touching {box.name!r}")
    if not site.sensors:
        fail("sensors", "at least one ceiling sensor is needed")
    sensor_ids = [s.id for s in site.sensors]
    if len(set(sensor_ids)) != len(sensor_ids):
        fail("sensors", "sensor ids must be unique")
    for i, sensor in enumerate(site.sensors):
        if not (1.5 <= sensor.height_m <= room.wall_height + 0.5):
            fail(f"sensors[{i}].height_m", f"{sensor.height_m} m is not a ceiling height")
    if site.robot.home is not None and site.robot.home not in site.places:
        fail("robot.home", f"{site.robot.home!r} is not a named place {sorted(site.places)}")
    if not 0.1 <= site.robot.radius_m <= 1.0:
        fail("robot.radius_m", f"{site.robot.radius_m} m is not a robot's radius")
    return site


def site_dir() -> Path:
    """Shipped sites: packaged copy in a wheel, ``sites/`` in a checkout."""
    return shipped_dir("sites")


def builtin_sites() -> list[str]:
    return shipped_names("sites")


def is_site_file(name_or_path: str | Path) -> bool:
    """Whether ``name_or_path`` names a file (a path or a ``.yaml`` name), not a site name."""
    text = str(name_or_path)
    return os.sep in text or text.endswith((".yaml", ".yml"))


def site_path(name_or_path: str | Path) -> Path:
    """The file of a shipped site name (``camera-shop``) or of a path; a
    :class:`ConfigError` when a name is not shipped."""
    if is_site_file(name_or_path):
        return Path(name_or_path)
    path = site_dir() / f"{name_or_path}.yaml"
    if not path.is_file():
        raise ConfigError(
            f"no site named {name_or_path!r}; shipped: {builtin_sites()} (or give a site file)")
    return path


def site_name(name_or_path: str | Path) -> str:
    """A site's name on the bus: a file's ``name``, or the name itself (which need not be a
    shipped site: commands that only build keys do not need the description)."""
    if is_site_file(name_or_path):
        return load_site(name_or_path).name
    return check_chunk(str(name_or_path), "site")


def write_site(site: Site, path: str | Path) -> Path:
    """Write ``site`` as a site file (what calibration and tools that derive a site write)."""
    path = Path(path)
    path.write_bytes(msgspec.yaml.encode(check_site(site, str(path))))
    return path


_cache: dict[Path, tuple[int, Site]] = {}


def load_site(name_or_path: str | Path = "camera-shop") -> Site:
    """A shipped site by name or any site file by path, validated.

    Read again when the file changed since the last call, so a service that reloads its
    site picks up an edited product table without a restart."""
    path = site_path(name_or_path).resolve()
    try:
        mtime = path.stat().st_mtime_ns
    except OSError:
        raise ConfigError(f"site file {path} does not exist") from None
    cached = _cache.get(path)
    if cached is not None and cached[0] == mtime:
        return cached[1]
    site = check_site(read_yaml(path, Site, "site"), str(path))
    _cache[path] = (mtime, site)
    return site
