"""The multi-sensor tracker, its CLEAR MOT metrics and the ATC CSV export.

Detections are synthesised from simulated ground truth: every sensor that sees a person
(its centre within ``radius`` of them, or the true field of view at head height) reports
them with 2.5 cm Gaussian noise, misses 5 % of the time, and now and then reports someone
where nobody is. The sensor layouts are fixed here, so these tests do not change when the
shipped scenario's layout does.
"""

from __future__ import annotations

import io
import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import pytest

from netrobot.geometry import wrap_angle as wrap
from netrobot.perception.atc import COLUMNS, atc_text, read_atc_csv, write_atc_csv
from netrobot.perception.metrics import clear_mot
from netrobot.perception.tracker import TrackedPerson, Tracker
from netrobot.perception.types import Detection
from netrobot.shop.site import SENSOR_MODELS, Sensor
from netrobot.sim.behaviour import shop_day
from netrobot.sim.scenario import load_scenario
from netrobot.sim.world import Frame, Script, Simulation

SCENARIO = load_scenario("camera-shop")
EPOCH_NS = 1_767_225_600 * 10**9
DT = 1 / 30
SIGMA = 0.025
SIX_SENSORS = [Sensor(id=f"s{i + 1}", x=x, y=y) for i, (x, y) in enumerate(
    [(1.0, 1.15), (3.0, 1.15), (5.0, 1.15), (1.0, 3.3), (3.0, 3.3), (5.0, 3.3)])]
TWELVE_SENSORS = [Sensor(id=f"s{i + 1}", x=0.75 + 1.5 * (i % 4), y=0.8 + 1.45 * (i // 4))
                  for i in range(12)]


@dataclass(frozen=True)
class Body:
    """The ground truth a sensor needs (a PersonSnapshot has the same fields)."""

    id: int
    x: float
    y: float
    heading: float = 0.0
    height_m: float = 1.7
    vx: float = 0.0
    vy: float = 0.0


def stamp(t_s: float) -> int:
    return EPOCH_NS + round(t_s * 1e9)


def sees_radius(radius: float) -> Callable[[Sensor, Body], bool]:
    return lambda s, p: math.hypot(p.x - s.x, p.y - s.y) <= radius


def sees_fov(s: Sensor, p: Body) -> bool:
    """The head inside the image (the camera looks down; its u axis along yaw)."""
    d = SENSOR_MODELS[s.model]
    below = s.height_m - p.height_m
    c, si = math.cos(math.radians(s.yaw_deg)), math.sin(math.radians(s.yaw_deg))
    dx, dy = p.x - s.x, p.y - s.y
    u, v = dx * c + dy * si, -dx * si + dy * c
    return (abs(u) <= below * math.tan(math.radians(d["hfov"] / 2))
            and abs(v) <= below * math.tan(math.radians(d["vfov"] / 2)))


def sense(
    people: Iterable[Body],
    t_s: float,
    rng: np.random.Generator,
    *,
    sensors: Sequence[Sensor] = TWELVE_SENSORS,
    sees: Callable[[Sensor, Body], bool] | None = None,
    sigma: float = SIGMA,
    p_miss: float = 0.05,
    p_fp: float = 0.005,
    sigma_axis: float | None = 0.1,
    offsets_s: Sequence[float] | None = None,
) -> dict[str, list[Detection]]:
    """Each sensor's detections at ``t_s`` (``offsets_s``: per-sensor capture delays, the
    person moved on by their velocity)."""
    people = list(people)
    sees = sees or sees_radius(1.5)
    cov = (sigma**2, 0.0, 0.0, sigma**2)
    out: dict[str, list[Detection]] = {}
    for k, s in enumerate(sensors):
        off = offsets_s[k] if offsets_s else 0.0
        st = stamp(t_s + off)
        found = []
        for p in people:
            if not sees(s, p) or rng.random() < p_miss:
                continue
            axis = None
            if sigma_axis is not None:
                axis = wrap(p.heading + rng.normal(0, sigma_axis) + math.pi * rng.integers(2))
            found.append(Detection(s.id, st, p.x + p.vx * off + rng.normal(0, sigma),
                                   p.y + p.vy * off + rng.normal(0, sigma),
                                   p.height_m + rng.normal(0, 0.01), cov, 0.9, axis))
        if rng.random() < p_fp:
            x, y = s.x + rng.uniform(-0.9, 0.9), s.y + rng.uniform(-0.7, 0.7)
            if all(math.hypot(x - p.x, y - p.y) > 1.0 for p in people):
                found.append(Detection(s.id, st, x, y, 1.6, cov, 0.5))
        out[s.id] = found
    return out


def flat(per_sensor: dict[str, list[Detection]]) -> list[Detection]:
    return [d for ds in per_sensor.values() for d in ds]


def _later(delay_s: float, make: Callable[[], Script]) -> Script:
    yield delay_s
    yield from make()


def wanderer(sim: Simulation, stops: int, spacing: float = 0.8) -> Script:
    """A customer stopping at random free spots at least ``spacing`` from everyone else's
    spot (the simulator's browsers, when a display is crowded, stand inside each other)."""
    room, rng = sim.scenario.site.room, sim.rng
    person = sim.spawn("customer", room.door.name)
    for _ in range(stops):
        x, y = room.door.x, room.door.y + 1.0
        for _try in range(50):
            x, y = rng.uniform(0.4, room.width - 0.4), rng.uniform(0.8, room.depth - 0.4)
            taken = [(p.path[-1] if p.path else (p.x, p.y)) for p in sim.people.values()
                     if p.id != person.id]
            if sim.grid.is_free(x, y) and all(math.dist((x, y), t) >= spacing for t in taken):
                break
        sim.walk(person, room.door.name, xy=(x, y), facing=float(rng.uniform(-3.1, 3.1)))
        yield lambda: not person.walking
        yield float(rng.uniform(2.0, 8.0))
    sim.walk(person, room.door.name)
    yield lambda: not person.walking
    sim.remove(person)


def crowd(seed: int, people: int, duration_s: float, *, every_s: float = 1.0,
          stops: int = 12, interactions: int = 0) -> list[Frame]:
    sim = Simulation(SCENARIO, seed=seed, dt=DT)
    if interactions:
        sim.run_script(shop_day(sim, interactions))
    start = 3.0 if interactions else 0.2  # the visit's customer leaves the door first
    for i in range(people):
        sim.run_script(_later(start + i * every_s, lambda: wanderer(sim, stops)))
    return list(sim.frames(max_s=duration_s))


def bodies(frame: Frame) -> list[Body]:
    return [Body(p.id, p.x, p.y, p.heading, p.height_m, p.vx, p.vy) for p in frame.people]


def track_frames(
    frames: Sequence[Frame], *, seed: int = 0, per_sensor: bool = False,
    offsets_s: Sequence[float] | None = None, tracker: Tracker | None = None, **sense_kw: object
) -> tuple[list[dict[int, tuple[float, float]]], list[list[TrackedPerson]], list[float]]:
    """Run a tracker over simulated frames: ground truth, outputs, seconds per update."""
    rng = np.random.default_rng(seed)
    tracker = tracker or Tracker()
    gt, outs, costs = [], [], []
    for f in frames:
        seen = sense(bodies(f), f.t_s, rng, offsets_s=offsets_s, **sense_kw)  # type: ignore[arg-type]
        t0 = time.perf_counter()
        if per_sensor:  # one update per sensor message, as the bus service does
            out: list[TrackedPerson] = []
            for ds in seen.values():
                out = tracker.update(ds, ds[0].stamp_ns if ds else stamp(f.t_s))
        else:
            out = tracker.update(flat(seen), stamp(f.t_s))
        costs.append(time.perf_counter() - t0)
        late = (out[0].stamp_ns - stamp(f.t_s)) * 1e-9 if out else 0.0  # the last call's stamp
        gt.append({p.id: (p.x + p.vx * late, p.y + p.vy * late) for p in f.people})
        outs.append(out)
    return gt, outs, costs


def confirmed(outs: Sequence[Sequence[TrackedPerson]]) -> list[dict[int, tuple[float, float]]]:
    return [{t.track_id: (t.x, t.y) for t in out if t.state == "confirmed"} for out in outs]


def run_straight(
    paths: dict[int, Callable[[float], tuple[float, float, float]]],
    duration_s: float,
    *,
    seed: int = 0,
    drop: Callable[[int, float], bool] = lambda pid, t: False,
    tracker: Tracker | None = None,
    **sense_kw: object,
) -> tuple[list[dict[int, tuple[float, float]]], list[list[TrackedPerson]]]:
    """Hand-made trajectories ``pid -> t -> (x, y, heading)``; ``drop`` hides a person."""
    rng = np.random.default_rng(seed)
    tracker = tracker or Tracker()
    gt, outs = [], []
    for n in range(round(duration_s / DT)):
        t = n * DT
        people = []
        for pid, path in paths.items():
            x, y, h = path(t)
            x2, y2, _ = path(t + 1e-3)
            people.append(Body(pid, x, y, h, 1.7, (x2 - x) / 1e-3, (y2 - y) / 1e-3))
        visible = [p for p in people if not drop(p.id, t)]
        outs.append(tracker.update(flat(sense(visible, t, rng, **sense_kw)), stamp(t)))  # type: ignore[arg-type]
        gt.append({p.id: (p.x, p.y) for p in people})
    return gt, outs


def walk(x0: float, y0: float, speed: float, angle: float,
         t_start: float = 0.0) -> Callable[[float], tuple[float, float, float]]:
    def path(t: float) -> tuple[float, float, float]:
        s = speed * max(0.0, t - t_start)
        return x0 + s * math.cos(angle), y0 + s * math.sin(angle), angle
    return path


def ids_per_person(gt, hyp, threshold=0.3) -> dict[int, set[int]]:
    """For every ground-truth person, the nearest confirmed track ids within threshold while
    nobody else is near (passing through each other, the nearest may be the other's)."""
    seen: dict[int, set[int]] = {}
    for g, h in zip(gt, hyp, strict=True):
        for pid, xy in g.items():
            if any(math.dist(xy, other) < 2 * threshold for o, other in g.items() if o != pid):
                continue
            near = [(math.dist(xy, p), tid) for tid, p in h.items()]
            if near and min(near)[0] < threshold:
                seen.setdefault(pid, set()).add(min(near)[1])
    return seen


# --- scenes shared by several tests ---------------------------------------------------------


@pytest.fixture(scope="module")
def shop_scene() -> list[Frame]:
    """30 s: a customer-shopkeeper visit and four wandering customers."""
    return crowd(seed=3, people=4, duration_s=30.0, every_s=2.0, stops=4, interactions=1)


@pytest.fixture(scope="module")
def shop_tracked(shop_scene):
    return track_frames(shop_scene, seed=1)


# --- (a) one track per person, stable ids, accuracy -------------------------------------------


def test_one_stable_track_per_person_within_4_cm(shop_scene, shop_tracked):
    gt, outs, _ = shop_tracked
    hyp = confirmed(outs)
    mot = clear_mot(gt, hyp, 0.3)
    assert mot.idsw == 0
    assert mot.rmse_m < 0.04, mot
    assert mot.mota > 0.98, mot
    per_person = ids_per_person(gt, hyp)
    assert len(per_person) == len({p.id for f in shop_scene for p in f.people})
    assert all(len(ids) == 1 for ids in per_person.values()), per_person
    used = set().union(*per_person.values())
    assert len(used) == len(per_person), "one person, one track; no track shared"


def test_one_update_per_sensor_message_gives_the_same_tracks(shop_scene):
    """The bus service calls update() once per sensor frame; sensors are not in sync."""
    offsets = [k * 0.0025 for k in range(len(TWELVE_SENSORS))]
    gt, outs, _ = track_frames(shop_scene, seed=1, per_sensor=True, offsets_s=offsets)
    mot = clear_mot(gt, confirmed(outs), 0.3)
    assert mot.idsw == 0
    assert mot.rmse_m < 0.04, mot
    assert mot.mota > 0.98, mot


# --- (b) sensor overlaps --------------------------------------------------------------------


def test_overlapping_sensors_never_make_two_tracks(shop_scene, shop_tracked):
    _, outs, _ = shop_tracked
    overlap_frames = 0
    for f, out in zip(shop_scene, outs, strict=True):
        tracks = [(t.x, t.y) for t in out if t.state != "tentative"]
        for p in f.people:
            alone = all(math.hypot(p.x - q.x, p.y - q.y) > 0.8 for q in f.people if q.id != p.id)
            seen_by = sum(sees_radius(1.5)(s, Body(p.id, p.x, p.y)) for s in TWELVE_SENSORS)
            if alone and seen_by >= 2:
                overlap_frames += 1
                assert sum(math.dist((p.x, p.y), xy) < 0.5 for xy in tracks) <= 1
    assert overlap_frames > 1000  # most of the shop is seen by two to six sensors


# --- (c) people 40 cm apart -----------------------------------------------------------------


@pytest.mark.parametrize("speed", [0.0, 1.1])
def test_two_people_40_cm_apart_stay_two_tracks(speed):
    # side by side across the boundary between two sensor rows (both rows see both)
    paths = {1: walk(0.5, 1.33, speed, 0.0), 2: walk(0.5, 1.73, speed, 0.0)}
    gt, outs = run_straight(paths, 4.0)
    hyp = confirmed(outs)
    mot = clear_mot(gt[10:], hyp[10:], 0.15)
    assert mot.fn == mot.fp == mot.idsw == 0, mot
    assert mot.rmse_m < 0.03
    assert all(len(h) == 2 for h in hyp[10:])


# --- (d) occlusions and sensor gaps ---------------------------------------------------------


@pytest.mark.parametrize("speed", [0.0, 1.1])
@pytest.mark.parametrize("gap_s", [0.15, 1.0])
def test_identity_survives_a_gap_without_detections(speed, gap_s):
    """Short gaps coast as confirmed; longer ones are reported lost, then re-acquired."""
    paths = {1: walk(0.8, 2.0, speed, 0.0), 2: walk(4.5, 3.0, 0.0, 0.0)}
    _, outs = run_straight(paths, 4.0, drop=lambda pid, t: pid == 1 and 1.5 <= t < 1.5 + gap_s)
    ids = {t.track_id for out in outs[10:] for t in out if t.state == "confirmed"}
    assert len(ids) == 2
    states = [next(t.state for t in out if t.track_id == min(ids)) for out in outs]
    middle = states[round((1.5 + gap_s - 0.05) / DT)]
    assert middle == ("confirmed" if gap_s < Tracker().lost_after_s else "lost")
    assert states[-1] == "confirmed"


def test_identity_survives_walking_through_a_gap_between_sensor_views():
    """Six sensors 2.15 m apart in y see heads only 1.5 m deep: a 0.6 m gap between rows."""
    path = walk(3.0, 0.6, 1.1, math.pi / 2)
    gaps = [t for t in np.arange(0, 3.2, DT)
            if not any(sees_fov(s, Body(1, *path(t)[:2])) for s in SIX_SENSORS)]
    assert 0.4 < len(gaps) * DT < 0.8
    gt, outs = run_straight({1: path}, 3.2, sensors=SIX_SENSORS, sees=sees_fov)
    ids = {t.track_id for out in outs for t in out if t.state == "confirmed"}
    assert ids == {1}
    mot = clear_mot(gt[5:], confirmed(outs)[5:], 0.3)
    assert mot.idsw == 0 and mot.fp == 0


def test_a_split_view_of_a_walker_does_not_revive_a_lost_track():
    """Someone leaves where a walker then passes; a second sensor sees the walker's head
    0.27 m off (an oblique view, too far to fuse): the walker keeps one id and the lost
    track of the one who left stays lost instead of taking that view."""
    cov = (SIGMA**2, 0.0, 0.0, SIGMA**2)

    def det(sensor: str, t: float, x: float, y: float) -> Detection:
        return Detection(sensor, stamp(t), x, y, 1.7, cov, 0.9)

    tracker = Tracker()
    for n in range(30):  # someone stands at (3, 2), then leaves unseen
        tracker.update([det("a", n * DT, 3.0, 2.0)], stamp(n * DT))
    outs = []
    for n in range(30, 120):
        t = n * DT
        x = 2.0 + 0.9 * (t - 1.0)  # a walker crossing that spot along y = 2
        views = [det("a", t, x, 2.0)] + ([det("b", t, x, 2.27)] if t > 1.4 else [])
        outs.append(tracker.update(views, stamp(t)))
    after = outs[15:]  # from t = 1.5 s: the one who left is no longer coasting
    walker = {t.track_id for out in after for t in out if t.state == "confirmed"}
    assert len(walker) == 1
    assert all(abs(t.x - (2.0 + 0.9 * (t.stamp_ns - EPOCH_NS) / 1e9 - 0.9)) < 0.1
               for out in after for t in out if t.track_id in walker)


# --- (e) births need confirmation -----------------------------------------------------------


def test_false_positives_never_become_confirmed():
    rng = np.random.default_rng(5)
    tracker = Tracker()
    cov = (SIGMA**2, 0.0, 0.0, SIGMA**2)
    for n in range(300):  # a false positive at a new random place in every frame
        x, y = rng.uniform(0, 6), rng.uniform(0, 4.5)
        out = tracker.update([Detection("s1", stamp(n * DT), x, y, 1.6, cov, 0.4)], stamp(n * DT))
        assert all(t.state == "tentative" for t in out)
        assert len(out) <= 2  # the last frame's lives on for one missed frame
    for n in range(300, 303):
        tracker.update([], stamp(n * DT))
    # one real person: tentative for two frames, confirmed at the third
    states = []
    for n in range(303, 307):
        det = Detection("s1", stamp(n * DT), 2.0, 2.0, 1.7, cov, 0.9)
        states.append([t.state for t in tracker.update([det], stamp(n * DT))])
    assert states[:2] == [["tentative"], ["tentative"]] and states[2] == ["confirmed"]


def test_a_person_seen_by_several_sensors_in_one_frame_still_needs_three_frames():
    tracker = Tracker()
    cov = (SIGMA**2, 0.0, 0.0, SIGMA**2)
    for n in range(2):
        for sensor in ("s1", "s2", "s3"):
            out = tracker.update([Detection(sensor, stamp(n * DT), 2.0, 2.0, 1.7, cov, 0.9)],
                                 stamp(n * DT))
            assert [t.state for t in out] == ["tentative"]


# --- (f) velocity and motion angle ----------------------------------------------------------


def test_velocity_and_motion_angle_of_a_straight_walk():
    angle = math.radians(25)
    _, outs = run_straight({1: walk(0.6, 0.9, 1.1, angle)}, 4.0)
    for out in outs[30:]:  # after the first second
        (t,) = [t for t in out if t.state == "confirmed"]
        assert abs(t.speed_mps - 1.1) < 0.1
        assert abs(math.degrees(wrap(t.motion_angle_rad - angle))) < 10
        assert math.hypot(t.vx, t.vy) == pytest.approx(t.speed_mps)


def test_motion_angle_is_held_while_standing():
    def path(t: float) -> tuple[float, float, float]:
        s = 1.1 * min(t, 1.5)
        return 1.0 + s * math.cos(2.0), 1.0 + s * math.sin(2.0), 2.0
    _, outs = run_straight({1: path}, 4.0, sigma_axis=None)
    last = next(t for t in outs[-1] if t.state == "confirmed")
    assert last.speed_mps < 0.1
    assert abs(wrap(last.motion_angle_rad - 2.0)) < math.radians(10)
    assert last.facing_rad is None  # no orientation detections: facing unknown


# --- (g) facing -----------------------------------------------------------------------------


def test_facing_resolved_by_walking_then_followed_while_turning():
    heading = math.radians(-60)
    turn_to = heading + math.radians(120)

    def path(t: float) -> tuple[float, float, float]:
        s = 1.1 * min(t, 2.0)
        x, y = 1.5 + s * math.cos(heading), 3.5 + s * math.sin(heading)
        if t < 2.5:
            return x, y, heading
        # standing, then turning on the spot at 2 rad/s
        return x, y, heading + min(turn_to - heading, 2.0 * (t - 2.5))

    _, outs = run_straight({1: path}, 5.0)
    errors = []
    for n, out in enumerate(outs):
        t = n * DT
        (tr,) = [x for x in out if x.state == "confirmed"] or [None]
        if tr is None or t < 0.5:
            continue
        assert tr.facing_rad is not None
        if t < 2.0 or t > 3.8:  # walking, or done turning
            errors.append(abs(wrap(tr.facing_rad - path(t)[2])))
    assert max(errors) < math.radians(15), math.degrees(max(errors))
    assert abs(wrap(outs[-1][0].facing_rad - turn_to)) < math.radians(10)


def test_facing_stays_unknown_for_someone_who_only_stood():
    _, outs = run_straight({1: walk(2.0, 2.0, 0.0, 1.0)}, 2.0)
    assert all(t.facing_rad is None for t in outs[-1])


# --- (h) the robot's own pose -----------------------------------------------------------------


def test_robot_pose_labels_its_track_and_the_label_sticks():
    rng = np.random.default_rng(2)
    tracker = Tracker()
    robot = walk(1.0, 2.0, 0.5, 0.0)
    person = walk(4.0, 2.25, 0.9, math.pi)  # passes the robot 25 cm away
    labels: dict[int, str | None] = {}
    for n in range(round(4.0 / DT)):
        t = n * DT
        rx, ry, _ = robot(t)
        px, py, _ = person(t)
        seen = flat(sense([Body(1, rx, ry), Body(2, px, py)], t, rng, sigma_axis=None))
        poses = {"robot-1": (rx + 0.04, ry - 0.03)} if n % 3 == 0 else None  # pose at 10 Hz
        out = tracker.update(seen, stamp(t), known_poses=poses)
        for tr in out:
            if tr.state == "confirmed":
                labels[tr.track_id] = tr.label
                if tr.label == "robot-1":
                    assert math.hypot(tr.x - rx, tr.y - ry) < 0.1
    assert len(labels) == 2 and set(labels.values()) == {"robot-1", None}


def test_robot_label_moves_to_a_new_track_when_its_track_dies():
    tracker = Tracker()
    cov = (SIGMA**2, 0.0, 0.0, SIGMA**2)
    det = lambda n, x: [Detection("s1", stamp(n * DT), x, 2.0, 1.2, cov, 0.9)]  # noqa: E731
    for n in range(10):
        out = tracker.update(det(n, 1.0), stamp(n * DT), known_poses={"robot-1": (1.0, 2.0)})
    first = [t.track_id for t in out if t.label == "robot-1"]
    assert len(first) == 1
    for n in range(10, 120):  # the old track is deleted, the robot reappears elsewhere
        out = tracker.update(det(n, 3.0) if n > 100 else [], stamp(n * DT),
                             known_poses={"robot-1": (3.0, 2.0)})
    assert [t.label for t in out if t.state == "confirmed"] == ["robot-1"]
    assert out[0].track_id != first[0]


# --- (i) ATC CSV ------------------------------------------------------------------------------


def _track(**kw: object) -> TrackedPerson:
    base = dict(track_id=7, stamp_ns=1_351_039_728_980_000_000, x=-22.366, y=2.452, vx=-0.58,
                vy=-0.522, height_m=1.261421, state="confirmed", facing_rad=-2.441,
                speed_mps=0.780711, motion_angle_rad=-2.415)
    base.update(kw)
    return TrackedPerson(**base)  # type: ignore[arg-type]


def test_atc_row_layout():
    assert atc_text([_track()]).strip() == (
        "1351039728.980,7,-22366,2452,1261.421,780.310,-2.415,-2.441")
    # velocity is |(vx, vy)|; header on request; integer milliseconds on request
    text = atc_text([_track()], header=True, time_unit="ms")
    head, row = text.strip().split("\n")
    assert head.split(",") == list(COLUMNS)
    assert row.startswith("1351039728980,7,")


def test_atc_unknown_facing_and_states():
    rows = [_track(facing_rad=None), _track(state="tentative"), _track(state="lost")]
    assert atc_text(rows).strip().endswith(",-2.415,-2.415")  # motion angle stands in
    assert atc_text(rows[:1], unknown_facing="nan").strip().endswith(",nan")
    assert len(atc_text(rows, states=None).strip().split("\n")) == 3
    assert read_atc_csv(io.StringIO(atc_text(rows[:1], unknown_facing="nan")))[0].facing_rad is None


def test_atc_round_trip_of_tracker_output(tmp_path):
    _, outs = run_straight({1: walk(0.6, 0.9, 1.1, 0.4), 2: walk(3.0, 3.0, 0.0, 0.0)}, 2.0)
    tracks = [t for out in outs for t in out]
    path = tmp_path / "tracks.csv"
    n = write_atc_csv(tracks, path)
    kept = [t for t in tracks if t.state == "confirmed"]
    rows = read_atc_csv(path)
    assert n == len(rows) == len(kept) > 0
    for t, r in zip(kept, rows, strict=True):
        assert r.person_id == t.track_id
        assert abs(r.stamp_ns - t.stamp_ns) <= 500_000  # millisecond resolution
        assert abs(r.x - t.x) <= 0.0005 and abs(r.y - t.y) <= 0.0005
        assert r.z == pytest.approx(t.height_m, abs=1e-6)
        assert r.speed_mps == pytest.approx(t.speed_mps, abs=1e-6)
        if t.speed_mps > 0.5:  # slower, the motion angle is not the velocity's direction
            assert abs(r.vx - t.vx) < 0.002 and abs(r.vy - t.vy) < 0.002
        assert r.motion_angle_rad == pytest.approx(t.motion_angle_rad, abs=6e-4)
        expected = t.facing_rad if t.facing_rad is not None else t.motion_angle_rad
        assert r.facing_rad == pytest.approx(expected, abs=6e-4)
    # the dataset's own files read too, header or not
    sample = "1351039728.980,9471001,-22366,2452,1261.421,780.711,-2.415,-2.441\n"
    (row,) = read_atc_csv(io.StringIO(sample))
    assert row.stamp_ns == 1_351_039_728_980_000_000 and row.person_id == 9471001
    assert (row.x, row.y, row.z) == pytest.approx((-22.366, 2.452, 1.261421))


# --- CLEAR MOT ------------------------------------------------------------------------------


def test_clear_mot_hand_made_cases():
    gt = [{1: (0.0, 0.0), 2: (1.0, 0.0)}] * 3
    perfect = clear_mot(gt, [{10: (0.01, 0.0), 20: (1.0, 0.02)}] * 3, 0.3)
    assert (perfect.mota, perfect.fn, perfect.fp, perfect.idsw) == (1.0, 0, 0, 0)
    assert perfect.rmse_m == pytest.approx(math.sqrt((0.01**2 + 0.02**2) / 2))
    # a miss, a false positive far away, a track too far to match
    r = clear_mot(gt, [{10: (0.0, 0.0)}, {10: (0.0, 0.0), 20: (1.0, 0.0), 30: (5, 5)},
                       {10: (0.0, 0.0), 20: (1.5, 0.0)}], 0.3)
    assert (r.fn, r.fp, r.idsw, r.gt) == (2, 2, 0, 6)
    assert r.mota == pytest.approx(1 - 4 / 6)
    # the two tracks swap people: two identity switches
    r = clear_mot(gt, [{10: (0.0, 0.0), 20: (1.0, 0.0)}, {20: (0.0, 0.0), 10: (1.0, 0.0)},
                       {20: (0.0, 0.0), 10: (1.0, 0.0)}], 0.3)
    assert (r.idsw, r.fn, r.fp) == (2, 0, 0)
    # a match is kept while within the threshold even if another hypothesis is nearer
    r = clear_mot([{1: (0.0, 0.0)}] * 2, [{10: (0.2, 0.0)}, {10: (0.2, 0.0), 11: (0.0, 0.0)}])
    assert (r.idsw, r.fp) == (0, 1)
    # a track taken over after a gap is a switch; empty sequences are fine
    r = clear_mot([{1: (0, 0)}, {}, {1: (0, 0)}], [{10: (0, 0)}, {}, {11: (0, 0)}])
    assert r.idsw == 1
    assert clear_mot([], []).mota == 1.0
    with pytest.raises(ValueError):
        clear_mot([{}], [])


# --- the benchmark scene, cost and the gtsam smoother ---------------------------------------


def test_two_minute_scene_with_ten_people(capsys):
    frames = crowd(seed=1, people=10, duration_s=120.0)
    assert max(len(f.people) for f in frames) == 10
    gt, outs, costs = track_frames(frames, seed=2)
    mot = clear_mot(gt, confirmed(outs), 0.3)
    person_min = mot.gt * DT / 60
    with capsys.disabled():
        print(f"\n2-min scene: {person_min:.1f} person-min, MOTA {mot.mota:.4f}, "
              f"RMSE {mot.rmse_m:.4f} m, IDSW {mot.idsw}, FN {mot.fn}, FP {mot.fp}, "
              f"{1e3 * float(np.mean(costs)):.3f} ms/update (12 sensors)")
    assert mot.mota >= 0.95 and mot.rmse_m <= 0.05
    assert mot.idsw / person_min * 10 <= 1


def _ten_walkers(t: float) -> list[Body]:
    out = []
    for k in range(10):  # ten people on ellipses through the whole shop, 1 m/s
        cx, cy, r = 1.0 + 1.0 * (k % 5), 1.3 + 1.9 * (k // 5), 0.45
        a = t * 1.0 / r + k
        out.append(Body(k, cx + r * math.cos(a), cy + r * math.sin(a), a + math.pi / 2))
    return out


@pytest.mark.parametrize("sensors", [SIX_SENSORS, TWELVE_SENSORS], ids=["6", "12"])
def test_ten_people_whether_fed_per_time_step_or_per_sensor(sensors):
    """Ten walkers are ten confirmed tracks whether each sensor's detections come as their
    own update or all of a time step's in one (what it costs is bench/tracking.py's job)."""
    rng = np.random.default_rng(0)
    frames = [sense(_ten_walkers(n * DT), n * DT, rng, sensors=sensors) for n in range(300)]
    for per_sensor in (False, True):
        tracker = Tracker()
        for n, seen in enumerate(frames):
            if per_sensor:
                for ds in seen.values():
                    out = tracker.update(ds, stamp(n * DT))
            else:
                out = tracker.update(flat(seen), stamp(n * DT))
        assert len([t for t in out if t.state == "confirmed"]) == 10


def test_gtsam_smoother_matches_the_kalman_filter_and_smooths_with_lag():
    pytest.importorskip("gtsam")
    frames = crowd(seed=4, people=2, duration_s=12.0, every_s=1.0, stops=3)
    gt, kalman, _ = track_frames(frames, seed=3)
    smoother = Tracker(smoother="gtsam", lag_s=0.3)
    rng = np.random.default_rng(3)
    newest, lagged = [], {}
    for f in frames:
        out = smoother.update(flat(sense(bodies(f), f.t_s, rng)), stamp(f.t_s))
        newest.append(out)
        for t in smoother.smoothed_:
            if t.state == "confirmed":
                lagged.setdefault(t.stamp_ns, {})[t.track_id] = (t.x, t.y)
    diffs = [abs(a.x - b.x) + abs(a.vy - b.vy)
             for ka, kb in zip(kalman, newest, strict=True) for a, b in zip(ka, kb, strict=True)]
    assert max(diffs) < 1e-6
    stamps = [stamp(f.t_s) for f in frames]
    pairs = [(g, lagged[s]) for g, s in zip(gt, stamps, strict=True) if s in lagged]
    assert len(pairs) > 0.8 * len(frames)
    filt = clear_mot([g for g, s in zip(gt, stamps, strict=True) if s in lagged],
                     [h for h, s in zip(confirmed(kalman), stamps, strict=True) if s in lagged])
    smooth = clear_mot([g for g, _ in pairs], [h for _, h in pairs])
    assert smooth.rmse_m < 0.85 * filt.rmse_m
    # one call per unsynchronised sensor frame (a few ms apart) works too
    offsets = [k * 0.0025 for k in range(len(TWELVE_SENSORS))]
    gt, outs, _ = track_frames(frames[:60], seed=3, per_sensor=True, offsets_s=offsets,
                               tracker=Tracker(smoother="gtsam"))
    assert clear_mot(gt[10:], confirmed(outs)[10:]).mota > 0.95


def test_reset_and_parameter_checks():
    tracker = Tracker()
    cov = (SIGMA**2, 0.0, 0.0, SIGMA**2)
    for n in range(5):
        tracker.update([Detection("s1", stamp(n * DT), 2.0, 2.0, 1.7, cov, 0.9)], stamp(n * DT))
    assert tracker.n_tracks == 1
    tracker.reset()
    assert tracker.n_tracks == 0 and tracker.next_id_ == 1
    # a late stamp is processed at the latest time, not back in time
    out = tracker.update([Detection("s1", stamp(1.0), 2.0, 2.0, 1.7, cov, 0.9)], stamp(1.0))
    out = tracker.update([Detection("s2", stamp(0.99), 2.02, 2.0, 1.7, cov, 0.9)], stamp(0.99))
    assert len(out) == 1 and out[0].stamp_ns == stamp(1.0)
    with pytest.raises(ValueError):
        Tracker(smoother="rts")  # type: ignore[arg-type]


def test_malformed_detections_are_ignored_or_repaired():
    tracker = Tracker()
    good = (SIGMA**2, 0.0, 0.0, SIGMA**2)
    for n in range(5):
        st = stamp(n * DT)
        out = tracker.update([
            Detection("s1", st, 2.0, 2.0, 1.7, good, 0.9),
            Detection("s2", st, math.nan, 2.0, 1.7, good, 0.9),  # no position: ignored
            Detection("s3", st, 4.0, 1.0, math.nan, (0.0, 0.0, 0.0, 0.0), 0.9),  # repaired
            Detection("s4", st, 1.0, 3.0, 1.6, (1e-4, 5e-4, 5e-4, 1e-4), 0.9),  # not pos. def.
            Detection("s5", 0, 3.0, 3.0, 1.6, good, 0.9),  # a stamp from 1970: lag clipped
        ], st)
    assert len(out) == 4
    assert all(t.state == "confirmed" and math.isfinite(t.x) for t in out)
    assert {round(t.x) for t in out} == {2, 4, 1, 3}
    assert math.isnan(next(t for t in out if round(t.x) == 4).height_m)

