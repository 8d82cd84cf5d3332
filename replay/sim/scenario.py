"""Scenario files for the simulator: typed, frozen, validated (DESIGN 12, docs/scenarios.md).

A scenario is one TOML file. Every table maps onto one frozen dataclass below; unknown keys, wrong
types and impossible values raise :class:`~replay.errors.ScenarioError` naming the file and the
dotted key (``paper.toml: target.speed_mps: must be > 0``). Omitted keys take the defaults, which
describe the paper's set-up (TIAGo Base, Hokuyo URG-04LX at 10 cm, 640x480 webcam at 40 cm, the
built-in Fig. 1e world).

This module is pure (no pybullet), so suites and tests can build and change scenarios cheaply with
``dataclasses.replace``.
"""

from __future__ import annotations

import dataclasses
import enum
import itertools
import math
import re
import tomllib
import types
import typing
import zlib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from replay.config import read_toml
from replay.errors import ScenarioError

XY = tuple[float, float]
RGBA = tuple[float, float, float, float]


class Clothing(enum.StrEnum):
    """What the laser sees of the legs: two legs, or one garment curve."""

    TROUSERS = "trousers"
    SKIRT = "skirt"


#: How far the body reaches behind the pelvis ground point of a person standing: the heels, or
#: a skirt's hem (its radius along the walk, ``replay.sim.person``).
BODY_BACK_M = {Clothing.TROUSERS: 0.15, Clothing.SKIRT: 0.38}
#: The least room between the robot's front edge and the body at the start.
START_CLEARANCE_M = 0.05


def min_start_gap_m(clothing: Clothing) -> float:
    """The least ``start_gap_m`` (to the pelvis) that keeps the body clear of the robot: the
    paper's person stands 20 cm to 1.8 m from the robot, never in it (a skirt at 0.2 m would
    overlap the base and the laser, which then sees nothing of the person)."""
    return BODY_BACK_M[clothing] + START_CLEARANCE_M


class FurnitureKind(enum.StrEnum):
    TABLE = "table"  # pybullet_data table/table.urdf: four thin legs in the laser plane
    TABLE_SQUARE = "table_square"  # pybullet_data table_square/table_square.urdf
    CHAIR = "chair"  # four thin legs, a seat and a back (primitive shapes)
    PILLAR = "pillar"  # a vertical cylinder (a pillar, a pole, a table leg)
    BOX = "box"  # a cabinet or crate


class OutputFormat(enum.StrEnum):
    MCAP = "mcap"
    SQLITE3 = "sqlite3"
    ROS1 = "ros1"


class ImageEncoding(enum.StrEnum):
    JPEG = "jpeg"  # sensor_msgs/CompressedImage
    BGR8 = "bgr8"  # raw sensor_msgs/Image


@dataclass(frozen=True)
class Wall:
    """A straight wall segment on the floor, from ``start`` to ``end`` (odom metres)."""

    start: XY
    end: XY
    thickness_m: float = 0.10
    height_m: float = 2.0
    rgba: RGBA = (0.82, 0.82, 0.78, 1.0)


@dataclass(frozen=True)
class Door:
    """A door frame: two jambs around an opening of ``width_m`` centred at ``xy``.

    The opening runs along ``yaw_deg`` (the direction of the wall it sits in). ``wall_m`` > 0 also
    builds that much wall on each side, e.g. to put a narrow doorway across a corridor.
    """

    xy: XY
    yaw_deg: float = 0.0
    width_m: float = 0.9
    jamb_m: float = 0.10
    wall_m: float = 0.0
    height_m: float = 2.0
    rgba: RGBA = (0.55, 0.38, 0.22, 1.0)


@dataclass(frozen=True)
class Furniture:
    """A leg-like obstacle: tables and chairs put thin legs into the laser plane."""

    kind: FurnitureKind
    xy: XY
    yaw_deg: float = 0.0
    scale: float = 1.0  # globalScaling for the pybullet_data tables; size factor for chairs
    radius_m: float = 0.05  # pillar
    size_m: tuple[float, float, float] = (0.5, 0.5, 0.8)  # box
    height_m: float = 1.0  # pillar
    rgba: RGBA | None = None  # None keeps the asset's colours


@dataclass(frozen=True)
class World:
    """The static scene. ``preset = "fig1e"`` adds the built-in corridor and lab room first."""

    preset: str = "fig1e"
    floor_rgba: RGBA = (0.55, 0.52, 0.47, 1.0)
    walls: tuple[Wall, ...] = ()
    doors: tuple[Door, ...] = ()
    furniture: tuple[Furniture, ...] = ()


@dataclass(frozen=True)
class Colors:
    """Per-body-part colours of a person (changeVisualShape rgbaColor per link)."""

    top: RGBA = (0.75, 0.15, 0.15, 1.0)  # chest and arms
    bottom: RGBA = (0.15, 0.22, 0.55, 1.0)  # pelvis and legs (trousers) or the skirt
    skin: RGBA = (0.87, 0.69, 0.56, 1.0)  # head and hands; legs under a skirt
    shoes: RGBA = (0.12, 0.10, 0.10, 1.0)


class Posture(enum.StrEnum):
    """How a person spends a stop."""

    STAND = "stand"
    SIT = "sit"  # sit down (hips and knees at 90 deg, pelvis lowered) and stand up again


#: Turning on the spot during a stop, in degrees per second (180 deg take 1.5 s).
TURN_RATE_DEG_S = 120.0
#: Sitting down (and standing up) takes this long.
SIT_S = 1.2


@dataclass(frozen=True)
class Stop:
    """Stand still for ``duration_s`` once ``at_m`` metres of the route are walked.

    During the stop the person first turns on the spot by ``turn_deg`` (positive: to the left,
    at TURN_RATE_DEG_S), then sits down if ``posture`` is ``sit`` (over SIT_S); at the end they
    stand up and turn back before walking on, all within ``duration_s``.
    """

    at_m: float
    duration_s: float
    turn_deg: float = 0.0
    posture: Posture = Posture.STAND

    @property
    def turn_s(self) -> float:
        return abs(self.turn_deg) / TURN_RATE_DEG_S

    @property
    def min_duration_s(self) -> float:
        """Turning there and back, and sitting down and up, must fit into the stop."""
        return 2 * self.turn_s + (2 * SIT_S if self.posture is Posture.SIT else 0.0)


@dataclass(frozen=True)
class SpeedChange:
    """Walk at ``speed_mps`` from ``at_m`` metres of the route on (until the next change)."""

    at_m: float
    speed_mps: float


@dataclass(frozen=True)
class Meet:
    """Time a distractor by the target's progress instead of the clock: the distractor is
    ``at_m`` metres along its own route when the target is ``target_m`` metres along the
    target's, plus ``offset_s`` seconds. So a crossing stays between robot and target whatever
    the target's speed, start gap or stops."""

    target_m: float
    at_m: float = 0.0
    offset_s: float = 0.0


@dataclass(frozen=True)
class Person:
    """A walking person: a route of waypoints walked at ``speed_mps`` (kinematic, mocap legs).

    ``start_s`` is when the person starts walking (before that they stand at the first
    waypoint); a distractor may instead be timed by the target's progress (``meet``). A
    distractor whose ``hide_at_end`` is true leaves the scene at its last waypoint (its pose in
    ``/ground_truth/others``, whose index is its id, is then NaN), one whose
    ``hide_before_start`` is true enters it only when it starts walking; the target always
    stays. ``speeds`` change the speed along the route.
    """

    route: tuple[XY, ...] = ()
    speed_mps: float = 0.5
    clothing: Clothing = Clothing.TROUSERS
    colors: Colors = field(default_factory=Colors)
    stops: tuple[Stop, ...] = ()
    start_s: float = 0.0
    hide_at_end: bool = True
    height_m: float = 1.7
    speeds: tuple[SpeedChange, ...] = ()
    meet: Meet | None = None
    hide_before_start: bool = False

    def scaled(self, factor: float) -> Person:
        """This person walking ``factor`` times as fast everywhere."""
        return dataclasses.replace(
            self, speed_mps=self.speed_mps * factor,
            speeds=tuple(dataclasses.replace(c, speed_mps=c.speed_mps * factor)
                         for c in self.speeds))


@dataclass(frozen=True)
class Robot:
    """TIAGo Base and its oracle follower (drives from truth, DESIGN 12)."""

    radius_m: float = 0.27
    height_m: float = 0.30
    max_v_mps: float = 1.0
    max_w_radps: float = 2.0
    max_accel_mps2: float = 1.0
    #: Front edge of the base to the target's pelvis ground point. 1.2 m leaves about 1 m to
    #: the person's back and lets the camera at 40 cm see the hips (60 deg HFOV, 4:3).
    follow_distance_m: float = 1.2
    #: The target starts this far in front of the robot's front edge (paper: 0.2 to 1.8 m).
    start_gap_m: float = 0.8
    #: ``"oracle"`` drives from truth; a tracker name (``"alg1"``, ``"mil"``) closes the loop.
    follow: str = "oracle"


@dataclass(frozen=True)
class Laser:
    """Hokuyo URG-04LX-UG01."""

    topic: str = "/scan_raw"
    beams: int = 683
    fov_deg: float = 240.0
    range_min_m: float = 0.02
    range_max_m: float = 5.6
    rate_hz: float = 10.0
    noise_sigma_m: float = 0.01
    dropout_rate: float = 0.002  # share of beams written as inf


@dataclass(frozen=True)
class Camera:
    """The webcam (geometry from the rig profile). An empty ``topic`` picks the usb_cam name
    for the encoding: ``/usb_cam/image_raw/compressed`` (jpeg) or ``/usb_cam/image_raw``."""

    topic: str = ""
    info_topic: str = "/usb_cam/camera_info"
    rate_hz: float = 10.0
    encoding: ImageEncoding = ImageEncoding.JPEG
    jpeg_quality: int = 75
    enabled: bool = True


    @property
    def image_topic(self) -> str:
        if self.topic:
            return self.topic
        return "/usb_cam/image_raw" + ("/compressed" if self.encoding is ImageEncoding.JPEG else "")


@dataclass(frozen=True)
class Odometry:
    topic: str = "/mobile_base_controller/odom"
    rate_hz: float = 50.0


@dataclass(frozen=True)
class Vary:
    """Seeded variation across the runs of a scenario (drawn from the scenario's ``seed``).

    Each range is ``[low, high]`` (uniform); omitted ranges do not vary. ``start_gap_m`` sets the
    robot's start gap, ``speed_factor`` scales every person's speeds (so a look-alike stays
    alongside), ``start_s`` shifts each distractor's start (one draw per distractor, added to
    ``start_s`` or to ``meet.offset_s``), and ``route_jitter_m`` moves the target's inner
    waypoints by up to that much in x and y.
    """

    start_gap_m: tuple[float, float] | None = None
    speed_factor: tuple[float, float] | None = None
    start_s: tuple[float, float] | None = None
    route_jitter_m: float = 0.0


@dataclass(frozen=True)
class Scenario:
    """One simulated recording. ``group`` names the family of hard cases it belongs to; it is
    written into the recording (``/sim/scenario``) so that scoring can group by it."""

    name: str = "scenario"
    duration_s: float = 60.0
    seed: int = 0
    format: OutputFormat = OutputFormat.MCAP
    log_delay_ms: float = 0.0  # log time = header stamp + this
    rig: str = "tiago-webcam"  # a built-in rig profile name or a rig TOML path
    world: World = field(default_factory=World)
    target: Person = field(default_factory=Person)
    people: tuple[Person, ...] = ()
    robot: Robot = field(default_factory=Robot)
    laser: Laser = field(default_factory=Laser)
    camera: Camera = field(default_factory=Camera)
    odom: Odometry = field(default_factory=Odometry)
    group: str = ""
    vary: Vary = field(default_factory=Vary)
    #: UTC date and time of the first message (ISO 8601): header stamps start there, not at 1970.
    start_utc: str = "2024-05-14T10:00:00Z"

    @property
    def start_ns(self) -> int:
        """``start_utc`` as nanoseconds since the Unix epoch."""
        return start_utc_ns(self.start_utc)


def start_utc_ns(text: str) -> int:
    """An ISO 8601 date-time (``Z`` or an offset; naive means UTC) as Unix nanoseconds."""
    import datetime as dt

    when = dt.datetime.fromisoformat(text.replace("Z", "+00:00"))
    if when.tzinfo is None:
        when = when.replace(tzinfo=dt.UTC)
    delta = when - dt.datetime(1970, 1, 1, tzinfo=dt.UTC)
    return (delta.days * 86_400 + delta.seconds) * 1_000_000_000 + delta.microseconds * 1_000


#: The Fig. 1e route (38 m): along the corridor, left through the lab door, round the lab.
FIG1E_ROUTE: tuple[XY, ...] = ((0.0, 0.0), (22.0, 0.0), (22.0, 3.5), (27.0, 3.5), (27.0, 7.5),
                               (23.5, 7.5))


# ---------------------------------------------------------------------------- loading


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file."""
    p = Path(path)
    doc = read_toml(p, what="scenario", error=ScenarioError)
    return scenario_from_dict(doc, origin=p)


def builtin_scenario(name: str) -> Scenario:
    """A scenario shipped under replay/sim/scenarios/ (``"paper"``, ``"hard_crossing"``, ...)."""
    res = resources.files("replay.sim").joinpath(f"scenarios/{name}.toml")
    if not res.is_file():
        raise ScenarioError(f"no built-in scenario {name!r} (have: {', '.join(builtin_names())})")
    doc = tomllib.loads(res.read_text(encoding="utf-8"))
    return scenario_from_dict(doc, origin=f"scenarios/{name}.toml")


def builtin_names(under: str = "") -> list[str]:
    """Names of the shipped scenarios (``under="hard"``: the hard suite's, as ``hard/<case>``)."""
    root = resources.files("replay.sim").joinpath("scenarios")
    if under:
        root = root.joinpath(under)
    prefix = f"{under}/" if under else ""
    return sorted(prefix + e.name[:-5] for e in root.iterdir() if e.name.endswith(".toml"))


def scenario_from_dict(doc: dict[str, Any], *, origin: str | Path = "scenario") -> Scenario:
    """Build a Scenario from a parsed TOML mapping, then check the values that need context."""
    sc = _build(Scenario, doc, origin, "")
    if not sc.target.route:
        sc = dataclasses.replace(sc, target=dataclasses.replace(sc.target, route=FIG1E_ROUTE))
    _check(sc, origin)
    return sc


def case_name(name: str) -> str:
    """A recording's scenario without the run's seed suffix (``crossing_ltr_s002`` ->
    ``crossing_ltr``), as ``replay sim --runs`` and the suites name runs."""
    return re.sub(r"_s\d+$", "", name) or name


def scenario_meta(case: Scenario, varied: Scenario) -> dict[str, Any]:
    """What ``/sim/scenario`` says about a run (``replay.scenario_meta``): ``case`` as given,
    ``varied`` after its ``[vary]`` draws."""
    return {"name": case_name(case.name), "recording": case.name, "group": case.group,
            "seed": case.seed, "speed_mps": case.target.speed_mps,
            "walk_speed_mps": varied.target.speed_mps, "clothing": case.target.clothing.value,
            "start_gap_m": varied.robot.start_gap_m}


def vary_scenario(sc: Scenario) -> Scenario:
    """The scenario with its ``[vary]`` table drawn from its seed (and removed); unchanged when
    it has none. The draws come from their own stream, apart from the sensor noise's, and
    differ between cases with the same seed (the case's name is part of the stream)."""
    v = sc.vary
    if v == Vary():
        return sc
    rng = np.random.default_rng([sc.seed, 2, zlib.crc32(case_name(sc.name).encode())])
    robot, target, people = sc.robot, sc.target, list(sc.people)
    if v.start_gap_m is not None:
        gap = max(float(rng.uniform(*v.start_gap_m)), min_start_gap_m(target.clothing))
        robot = dataclasses.replace(robot, start_gap_m=gap)
    if v.speed_factor is not None:
        k = float(rng.uniform(*v.speed_factor))
        target, people = target.scaled(k), [p.scaled(k) for p in people]
    if v.start_s is not None:
        for i, p in enumerate(people):
            dt = float(rng.uniform(*v.start_s))
            people[i] = (dataclasses.replace(p, start_s=max(p.start_s + dt, 0.0)) if p.meet is None
                         else dataclasses.replace(p, meet=dataclasses.replace(
                             p.meet, offset_s=p.meet.offset_s + dt)))
    if v.route_jitter_m > 0:
        route = list(target.route)
        for i in range(1, len(route) - 1):
            dx, dy = rng.uniform(-v.route_jitter_m, v.route_jitter_m, 2)
            route[i] = (route[i][0] + float(dx), route[i][1] + float(dy))
        target = dataclasses.replace(target, route=tuple(route))
    return dataclasses.replace(sc, robot=robot, target=target, people=tuple(people), vary=Vary())


def _err(origin: str | Path, key: str, reason: str) -> ScenarioError:
    return ScenarioError(f"{key}: {reason}" if key else reason, path=origin)


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def _build(cls: type, doc: Any, origin: str | Path, prefix: str) -> Any:
    if not isinstance(doc, dict):
        raise _err(origin, prefix, f"must be a table, got {type(doc).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(doc) - names)
    if unknown:
        raise _err(origin, _join(prefix, unknown[0]),
                   f"unknown key (allowed: {', '.join(sorted(names))})")
    kwargs = {k: _convert(hints[k], v, origin, _join(prefix, k)) for k, v in doc.items()}
    return cls(**kwargs)


def _convert(tp: Any, value: Any, origin: str | Path, key: str) -> Any:
    origin_tp = typing.get_origin(tp)
    if origin_tp in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return _convert(args[0], value, origin, key)
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, origin, key)  # type: ignore[arg-type]
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        try:
            return tp(value)
        except ValueError:
            allowed = ", ".join(str(m.value) for m in tp)
            raise _err(origin, key, f"{value!r} is not one of {allowed}") from None
    if origin_tp is tuple:
        parts = typing.get_args(tp)
        if not isinstance(value, list):
            raise _err(origin, key, f"must be an array, got {type(value).__name__}")
        if len(parts) == 2 and parts[1] is Ellipsis:
            return tuple(_convert(parts[0], v, origin, f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(parts):
            raise _err(origin, key, f"must have {len(parts)} numbers, got {len(value)}")
        return tuple(_convert(a, v, origin, f"{key}[{i}]") for i, (a, v) in
                     enumerate(zip(parts, value, strict=True)))
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(
                value):
            raise _err(origin, key, f"must be a finite number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _err(origin, key, f"must be an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise _err(origin, key, f"must be true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise _err(origin, key, f"must be a string, got {value!r}")
        return value
    raise _err(origin, key, f"unsupported type {tp}")  # pragma: no cover - schema bug


def _positive(origin: str | Path, key: str, value: float, *, allow_zero: bool = False) -> None:
    if value < 0 or (value == 0 and not allow_zero):
        raise _err(origin, key, f"must be {'>= 0' if allow_zero else '> 0'}, got {value}")


def _check_person(p: Person, origin: str | Path, key: str, *, need_route: bool) -> None:
    if need_route and len(p.route) < 2:
        raise _err(origin, f"{key}.route", "needs at least two waypoints")
    if len(p.route) == 1:
        raise _err(origin, f"{key}.route", "needs at least two waypoints")
    _positive(origin, f"{key}.speed_mps", p.speed_mps)
    _positive(origin, f"{key}.start_s", p.start_s, allow_zero=True)
    if not 1.0 <= p.height_m <= 2.2:
        raise _err(origin, f"{key}.height_m", f"must be in [1.0, 2.2], got {p.height_m}")
    for i, s in enumerate(p.stops):
        _positive(origin, f"{key}.stops[{i}].at_m", s.at_m, allow_zero=True)
        _positive(origin, f"{key}.stops[{i}].duration_s", s.duration_s)
        if not -180.0 <= s.turn_deg <= 180.0:
            raise _err(origin, f"{key}.stops[{i}].turn_deg", f"must be in [-180, 180], got "
                       f"{s.turn_deg}")
        if s.duration_s < s.min_duration_s:
            raise _err(origin, f"{key}.stops[{i}].duration_s", f"must be >= "
                       f"{s.min_duration_s:.2f} s to turn and sit there and back, got "
                       f"{s.duration_s}")
        if s.posture is Posture.SIT and p.clothing is Clothing.SKIRT:
            raise _err(origin, f"{key}.stops[{i}].posture", "sitting is modelled in trousers only")
    last = -1.0
    for i, c in enumerate(p.speeds):
        _positive(origin, f"{key}.speeds[{i}].at_m", c.at_m, allow_zero=True)
        _positive(origin, f"{key}.speeds[{i}].speed_mps", c.speed_mps)
        if c.at_m <= last:
            raise _err(origin, f"{key}.speeds[{i}].at_m", "must increase along the list")
        last = c.at_m
    length = _length(p.route)
    if p.meet is not None:
        if p.start_s > 0:
            raise _err(origin, f"{key}.meet", "give start_s or meet, not both")
        _positive(origin, f"{key}.meet.target_m", p.meet.target_m, allow_zero=True)
        if not 0.0 <= p.meet.at_m <= length:
            raise _err(origin, f"{key}.meet.at_m", f"must be in [0, {length:.2f}] (the route's "
                       f"length), got {p.meet.at_m}")
    for part in ("top", "bottom", "skin", "shoes"):
        rgba = getattr(p.colors, part)
        if any(not 0.0 <= c <= 1.0 for c in rgba):
            raise _err(origin, f"{key}.colors.{part}", "components must be in [0, 1]")


def _check(sc: Scenario, origin: str | Path) -> None:
    _positive(origin, "duration_s", sc.duration_s)
    try:
        start_ns = start_utc_ns(sc.start_utc)
    except (ValueError, TypeError) as err:
        raise _err(origin, "start_utc", f"not an ISO 8601 date-time: {sc.start_utc!r}") from err
    if start_ns < 0:
        raise _err(origin, "start_utc", f"must be after 1970, got {sc.start_utc!r}")
    _positive(origin, "log_delay_ms", sc.log_delay_ms, allow_zero=True)
    if not sc.name or any(c in sc.name for c in "/\\"):
        raise _err(origin, "name", "must be a non-empty file name")
    if sc.world.preset not in ("fig1e", "none"):
        raise _err(origin, "world.preset", f"{sc.world.preset!r} is not one of fig1e, none")
    _check_person(sc.target, origin, "target", need_route=False)
    if sc.target.meet is not None:
        raise _err(origin, "target.meet", "only distractors are timed by the target")
    target_m = _length(sc.target.route)
    for i, person in enumerate(sc.people):
        _check_person(person, origin, f"people[{i}]", need_route=True)
        if person.meet is not None and person.meet.target_m > target_m:
            raise _err(origin, f"people[{i}].meet.target_m", f"must be at most the target's "
                       f"route length {target_m:.2f}, got {person.meet.target_m}")
    if any(c in sc.group for c in "/\\") or sc.group != sc.group.strip():
        raise _err(origin, "group", f"must be a plain name, got {sc.group!r}")
    _check_vary(sc.vary, origin)
    r = sc.robot
    for name in ("radius_m", "height_m", "max_v_mps", "max_w_radps", "max_accel_mps2",
                 "follow_distance_m"):
        _positive(origin, f"robot.{name}", getattr(r, name))
    if not 0.2 <= r.start_gap_m <= 1.8:
        raise _err(origin, "robot.start_gap_m", f"must be in [0.2, 1.8], got {r.start_gap_m}")
    least = min_start_gap_m(sc.target.clothing)
    if r.start_gap_m < least:
        raise _err(origin, "robot.start_gap_m", f"a person in {sc.target.clothing.value} "
                   f"reaches {BODY_BACK_M[sc.target.clothing]:g} m behind the pelvis, so it must "
                   f"be at least {least:g}, got {r.start_gap_m}")
    lz = sc.laser
    if lz.beams < 2:
        raise _err(origin, "laser.beams", f"must be >= 2, got {lz.beams}")
    if not 0 < lz.fov_deg <= 360:
        raise _err(origin, "laser.fov_deg", f"must be in (0, 360], got {lz.fov_deg}")
    if not 0 <= lz.range_min_m < lz.range_max_m:
        raise _err(origin, "laser.range_max_m", "must be above laser.range_min_m >= 0")
    _positive(origin, "laser.rate_hz", lz.rate_hz)
    _positive(origin, "laser.noise_sigma_m", lz.noise_sigma_m, allow_zero=True)
    if not 0 <= lz.dropout_rate < 1:
        raise _err(origin, "laser.dropout_rate", f"must be in [0, 1), got {lz.dropout_rate}")
    _positive(origin, "camera.rate_hz", sc.camera.rate_hz)
    if not 1 <= sc.camera.jpeg_quality <= 100:
        raise _err(origin, "camera.jpeg_quality", "must be in [1, 100]")
    _positive(origin, "odom.rate_hz", sc.odom.rate_hz)
    for i, f in enumerate(sc.world.furniture):
        _positive(origin, f"world.furniture[{i}].scale", f.scale)
        _positive(origin, f"world.furniture[{i}].radius_m", f.radius_m)
    for i, d in enumerate(sc.world.doors):
        _positive(origin, f"world.doors[{i}].width_m", d.width_m)
    for i, w in enumerate(sc.world.walls):
        if w.start == w.end:
            raise _err(origin, f"world.walls[{i}]", "start and end are the same point")


def _length(route: tuple[XY, ...]) -> float:
    return sum(math.dist(a, b) for a, b in itertools.pairwise(route))


def _check_vary(v: Vary, origin: str | Path) -> None:
    limits = {"start_gap_m": (0.2, 1.8), "speed_factor": (1e-3, math.inf),
              "start_s": (-math.inf, math.inf)}
    for name, (lo, hi) in limits.items():
        rng: tuple[float, float] | None = getattr(v, name)
        if rng is None:
            continue
        if rng[0] > rng[1]:
            raise _err(origin, f"vary.{name}", f"low must not exceed high, got {list(rng)}")
        if rng[0] < lo or rng[1] > hi:
            raise _err(origin, f"vary.{name}", f"must lie in [{lo:g}, {hi:g}], got {list(rng)}")
    _positive(origin, "vary.route_jitter_m", v.route_jitter_m, allow_zero=True)


__all__ = [
    "FIG1E_ROUTE", "SIT_S", "TURN_RATE_DEG_S", "Camera", "Clothing", "Colors", "Door",
    "Furniture", "FurnitureKind", "ImageEncoding", "Laser", "Meet", "Odometry", "OutputFormat",
    "Person", "Posture", "Robot", "Scenario", "SpeedChange", "Stop", "Vary", "Wall", "World",
    "builtin_names", "builtin_scenario", "case_name", "load_scenario", "scenario_from_dict",
    "scenario_meta",
    "vary_scenario",
]
