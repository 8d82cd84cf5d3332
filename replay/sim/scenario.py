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
import math
import tomllib
import types
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from replay.config import read_toml
from replay.errors import ScenarioError

XY = tuple[float, float]
RGBA = tuple[float, float, float, float]


class Clothing(enum.StrEnum):
    """What the laser sees of the legs: two legs, or one garment curve."""

    TROUSERS = "trousers"
    SKIRT = "skirt"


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


@dataclass(frozen=True)
class Stop:
    """Stand still for ``duration_s`` once ``at_m`` metres of the route are walked."""

    at_m: float
    duration_s: float


@dataclass(frozen=True)
class Person:
    """A walking person: a route of waypoints walked at ``speed_mps`` (kinematic, mocap legs).

    ``start_s`` is when the person starts walking (before that they stand at the first
    waypoint). A distractor whose ``hide_at_end`` is true leaves the scene at its last waypoint
    (and ``/ground_truth/others``); the target always stays.
    """

    route: tuple[XY, ...] = ()
    speed_mps: float = 0.5
    clothing: Clothing = Clothing.TROUSERS
    colors: Colors = field(default_factory=Colors)
    stops: tuple[Stop, ...] = ()
    start_s: float = 0.0
    hide_at_end: bool = True
    height_m: float = 1.7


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
class Scenario:
    """One simulated recording."""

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


def builtin_names() -> list[str]:
    root = resources.files("replay.sim").joinpath("scenarios")
    return sorted(e.name[:-5] for e in root.iterdir() if e.name.endswith(".toml"))


def scenario_from_dict(doc: dict[str, Any], *, origin: str | Path = "scenario") -> Scenario:
    """Build a Scenario from a parsed TOML mapping, then check the values that need context."""
    sc = _build(Scenario, doc, origin, "")
    _check(sc, origin)
    if not sc.target.route:
        sc = dataclasses.replace(sc, target=dataclasses.replace(sc.target, route=FIG1E_ROUTE))
    return sc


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
    for i, person in enumerate(sc.people):
        _check_person(person, origin, f"people[{i}]", need_route=True)
    r = sc.robot
    for name in ("radius_m", "height_m", "max_v_mps", "max_w_radps", "max_accel_mps2",
                 "follow_distance_m"):
        _positive(origin, f"robot.{name}", getattr(r, name))
    if not 0.2 <= r.start_gap_m <= 1.8:
        raise _err(origin, "robot.start_gap_m", f"must be in [0.2, 1.8], got {r.start_gap_m}")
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


__all__ = [
    "FIG1E_ROUTE", "Camera", "Clothing", "Colors", "Door", "Furniture", "FurnitureKind",
    "ImageEncoding", "Laser", "Odometry", "OutputFormat", "Person", "Robot", "Scenario", "Stop",
    "Wall", "World", "builtin_names", "builtin_scenario", "load_scenario", "scenario_from_dict",
]
