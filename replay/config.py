"""Typed, frozen configuration: loaded from TOML, overridden with ``--set section.field=value``.

Every tracker parameter has the paper's value as its default (DESIGN 5, 6). Unknown keys and
bad values raise ConfigError naming the file (or the override) and the key.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import json
import tomllib
import types
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from replay.errors import ConfigError, ReplayError

T = TypeVar("T")


class Clock(enum.StrEnum):
    """Which time stamps a frame: the scan's header stamp or the recording's log time."""

    HEADER = "header"
    LOG = "log"


class N0Columns(enum.StrEnum):
    """Columns over which the n0 term of rho takes its maximum (DESIGN 5.2)."""

    ALL = "all"  # the paper's literal reading: all d columns, f = 0 on empty columns
    COMMON = "common"  # only columns non-empty in both patches


def _check(cond: bool, message: str) -> None:
    if not cond:
        raise ConfigError(message)


@dataclass(frozen=True)
class TopicsConfig:
    """Topic role overrides; ``None`` means "find it by message type" (DESIGN 3)."""

    scan: str | None = None
    image: str | None = None
    camera_info: str | None = None
    odom: str | None = None
    tf: str | None = None
    tf_static: str | None = None
    truth_target: str | None = None
    truth_others: str | None = None


@dataclass(frozen=True)
class FramesConfig:
    """How scans are paired with images, poses and truth (DESIGN 3)."""

    topics: TopicsConfig = field(default_factory=TopicsConfig)
    max_image_skew_ms: float = 50.0
    clock: Clock = Clock.HEADER
    #: Rig profile name or TOML path; ``None``: tf_static + camera_info, else ``tiago-webcam``.
    rig: str | None = None

    def __post_init__(self) -> None:
        _check(self.max_image_skew_ms >= 0, "frames.max_image_skew_ms must be >= 0")


@dataclass(frozen=True)
class LrfImageConfig:
    """LRF_img geometry shared by both trackers (DESIGN 4)."""

    n: int = 500
    side_m: float = 5.0
    d: int = 75
    join_gap_m: float = 0.10

    def __post_init__(self) -> None:
        _check(self.n > 0, "n must be > 0")
        _check(self.side_m > 0, "side_m must be > 0")
        _check(0 < self.d <= self.n, "d must be in (0, n]")
        _check(self.join_gap_m >= 0, "join_gap_m must be >= 0")


@dataclass(frozen=True)
class MilParams:
    """OpenCV TrackerMIL parameters as in the paper (DESIGN 6)."""

    samplerInitInRadius: float = 3.0
    samplerSearchWinSize: float = 25.0
    samplerInitMaxNegNum: int = 65
    samplerTrackInRadius: float = 4.0
    samplerTrackMaxPosNum: int = 100000
    samplerTrackMaxNegNum: int = 65
    featureSetNumFeatures: int = 250


@dataclass(frozen=True)
class InitConfig:
    """Initialisation on the nearest object (DESIGN 5.4)."""

    init_sector_deg: float = 60.0
    init_max_range_m: float = 2.0
    cluster_gap_m: float = 0.10
    cluster_min_returns: int = 3

    def __post_init__(self) -> None:
        _check(0 < self.init_sector_deg <= 180, "init_sector_deg must be in (0, 180]")
        _check(self.init_max_range_m > 0, "init_max_range_m must be > 0")
        _check(self.cluster_gap_m > 0, "cluster_gap_m must be > 0")
        _check(self.cluster_min_returns >= 1, "cluster_min_returns must be >= 1")


@dataclass(frozen=True)
class Alg1Config:
    """Algorithm 1 (DESIGN 5). Defaults are the paper's values."""

    lrf: LrfImageConfig = field(default_factory=LrfImageConfig)
    init: InitConfig = field(default_factory=InitConfig)
    mil: MilParams = field(default_factory=MilParams)
    K: int = 100
    #: Candidate radius in pixels; ``None`` means epsilon = d (the paper).
    epsilon_px: float | None = None
    theta: float = 34.0
    sigma_tau: float = 7.0
    sigma_1: float = 0.9
    sigma_2: float = 0.8
    lambda_0: float = 1.0
    lambda_1: float = 1.0
    lambda_2: float = 1.0
    lambda_3: float = 1.0
    lambda_4: float = 1.0
    lambda_5: float = 1.0
    lambda_6: float = 1.0
    lambda_7: float = 1.0
    jump_px: int = 2
    line_min_px: int = 10
    n0_columns: N0Columns = N0Columns.ALL
    person_width_m: float = 0.5
    person_height_m: float = 1.0
    ego_motion: bool = False
    #: H-S histograms count every hist_stride_px-th pixel of a crop in both directions (1 = all).
    #: For DESIGN 13's budget. On simulated frames stride 2 moves corr by 0.001 (median; 0.005
    #: at p95) and flips 0.2% of n7 decisions; stride 3: 0.006 / 0.021 / 1.1%. alg1's own work
    #: per frame / one camera TrackerMIL update (benchmarks/tracker.py): about 0.6-0.75 at stride
    #: 1, 0.30-0.34 at 2, 0.16-0.26 at 3 (target 0.3), so 3 is the default.
    hist_stride_px: int = 3

    def __post_init__(self) -> None:
        _check(self.K >= 1, "K must be >= 1")
        _check(self.epsilon_px is None or self.epsilon_px > 0, "epsilon_px must be > 0")
        _check(self.theta > 0, "theta must be > 0")
        _check(self.sigma_tau >= 0, "sigma_tau must be >= 0")
        _check(-1 <= self.sigma_2 <= 1, "sigma_2 must be in [-1, 1]")
        _check(0 <= self.sigma_1 <= 1, "sigma_1 must be in [0, 1]")
        _check(all(v >= 0 for v in self.lambdas), "lambda_i must be >= 0")
        _check(self.person_width_m > 0 and self.person_height_m > 0, "person size must be > 0")
        _check(self.line_min_px >= 2, "line_min_px must be >= 2")
        _check(self.hist_stride_px >= 1, "hist_stride_px must be >= 1")

    @property
    def lambdas(self) -> tuple[float, ...]:
        return tuple(getattr(self, f"lambda_{i}") for i in range(8))

    @property
    def epsilon(self) -> float:
        return float(self.lrf.d if self.epsilon_px is None else self.epsilon_px)


@dataclass(frozen=True)
class MilConfig:
    """The MIL baseline on LRF_img (DESIGN 6)."""

    lrf: LrfImageConfig = field(default_factory=LrfImageConfig)
    init: InitConfig = field(default_factory=InitConfig)
    mil: MilParams = field(default_factory=MilParams)


@dataclass(frozen=True)
class ScoringConfig:
    """Per-frame classes and the paper's run-end rule (DESIGN 7)."""

    fp_radius_m: float = 0.75
    lost_timeout_s: float = 2.0
    #: Episodes of one kind closer than this are one episode (replay.attribution).
    merge_gap_s: float = 0.5

    def __post_init__(self) -> None:
        _check(self.fp_radius_m > 0, "scoring.fp_radius_m must be > 0")
        _check(self.lost_timeout_s >= 0, "scoring.lost_timeout_s must be >= 0")
        _check(self.merge_gap_s >= 0, "scoring.merge_gap_s must be >= 0")


#: Tracker name -> its config class. A new tracker adds itself here via ``register_config``.
TRACKER_CONFIGS: dict[str, type] = {"alg1": Alg1Config, "mil": MilConfig}


def register_config(name: str, cls: type) -> None:
    TRACKER_CONFIGS[name] = cls


@dataclass(frozen=True, eq=False)
class ReplayConfig:
    """Everything a run depends on besides the recording. Reproducible from this alone."""

    frames: FramesConfig = field(default_factory=FramesConfig)
    scoring: ScoringConfig = field(default_factory=ScoringConfig)
    trackers: Mapping[str, Any] = field(
        default_factory=lambda: types.MappingProxyType({k: v() for k, v in TRACKER_CONFIGS.items()})
    )
    seed: int = 0

    def tracker(self, name: str) -> Any:
        """The effective config of tracker ``name``."""
        try:
            return self.trackers[name]
        except KeyError as err:
            raise ConfigError(
                f"unknown tracker {name!r} (known: {', '.join(sorted(self.trackers))})"
            ) from err


# --------------------------------------------------------------------------- conversion


def to_dict(obj: Any) -> Any:
    """A config as plain TOML/JSON-able data (enums as values, None kept)."""
    if isinstance(obj, ReplayConfig):
        out: dict[str, Any] = {
            "seed": obj.seed,
            "frames": to_dict(obj.frames),
            "scoring": to_dict(obj.scoring),
        }
        for name, cfg in obj.trackers.items():
            out[name] = to_dict(cfg)
        return out
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, Mapping):
        return {k: to_dict(v) for k, v in obj.items()}
    if isinstance(obj, tuple | list):
        return [to_dict(v) for v in obj]
    return obj


def config_hash(obj: Any) -> str:
    """A stable SHA-256 of a config's canonical JSON form."""
    blob = json.dumps(to_dict(obj), sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def from_dict(cls: type[T], data: Mapping[str, Any], *, where: str = "config") -> T:
    """Build dataclass ``cls`` from ``data``, checking keys and types strictly."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a table, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(
            f"{where}: unknown key {unknown[0]!r} (valid: {', '.join(sorted(names))})"
        )
    kwargs = {k: _convert(hints[k], v, f"{where}.{k}") for k, v in data.items()}
    try:
        return cls(**kwargs)
    except ConfigError as err:
        raise ConfigError(f"{where}: {err.reason}") from err


def _convert(tp: Any, value: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        is_none = value is None or (isinstance(value, str) and value.lower() in ("none", "null"))
        if is_none and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(arg, value, where)
            except ConfigError as err:
                errors.append(err)
        raise errors[0] if errors else ConfigError(f"{where}: bad value {value!r}")
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, where=where)  # type: ignore[arg-type]
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        try:
            return tp(value)
        except ValueError as err:
            choices = ", ".join(str(m.value) for m in tp)
            raise ConfigError(f"{where}: {value!r} is not one of {choices}") from err
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{where}: expected true or false, got {value!r}")
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        raise ConfigError(f"{where}: expected an integer, got {value!r}")
    if tp is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        raise ConfigError(f"{where}: expected a number, got {value!r}")
    if tp is str:
        if isinstance(value, str):
            return value
        raise ConfigError(f"{where}: expected a string, got {value!r}")
    return value


def replay_config_from_dict(data: Mapping[str, Any], *, where: str = "config") -> ReplayConfig:
    """Build a ReplayConfig; each tracker's table is named after the tracker."""
    data = dict(data)
    seed = _convert(int, data.pop("seed", 0), f"{where}.seed")
    frames = from_dict(FramesConfig, data.pop("frames", {}), where=f"{where}.frames")
    scoring = from_dict(ScoringConfig, data.pop("scoring", {}), where=f"{where}.scoring")
    trackers: dict[str, Any] = {}
    for name, cls in TRACKER_CONFIGS.items():
        trackers[name] = from_dict(cls, data.pop(name, {}), where=f"{where}.{name}")
    if data:
        valid = ["seed", "frames", "scoring", *TRACKER_CONFIGS]
        raise ConfigError(
            f"{where}: unknown section {sorted(data)[0]!r} (valid: {', '.join(valid)})"
        )
    return ReplayConfig(frames, scoring, types.MappingProxyType(trackers), seed)


def parse_override(text: str) -> tuple[list[str], Any]:
    """Split ``alg1.theta=30`` into its key path and a TOML-typed value (bare words are strings)."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"--set {text!r}: expected section.field=value")
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return [p for p in key.strip().split(".") if p], value


def apply_overrides(cfg: ReplayConfig, overrides: Iterable[str]) -> ReplayConfig:
    """Return ``cfg`` with each ``section.field=value`` override applied and re-validated."""
    overrides = list(overrides)
    if not overrides:
        return cfg
    data = to_dict(cfg)
    for text in overrides:
        path, value = parse_override(text)
        node = data
        for i, part in enumerate(path[:-1]):
            child = node.get(part) if isinstance(node, dict) else None
            if not isinstance(child, dict):
                raise ConfigError(f"--set {text!r}: unknown section {'.'.join(path[: i + 1])!r}")
            node = child
        if path[-1] not in node:
            raise ConfigError(
                f"--set {text!r}: unknown key {'.'.join(path)!r}"
                f" (valid here: {', '.join(sorted(node))})"
            )
        node[path[-1]] = value
    return replay_config_from_dict(data, where="--set")


def read_toml(
    path: str | Path, *, what: str, error: type[ReplayError] = ConfigError
) -> dict[str, Any]:
    """Read a TOML file; a missing or malformed one raises ``error`` naming the file."""
    p = Path(path)
    if not p.is_file():
        raise error(f"no such {what} file", path=p)
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise error(f"malformed TOML: {err}", path=p) from err


def load_config(path: str | Path | None = None, overrides: Iterable[str] = ()) -> ReplayConfig:
    """Load a ReplayConfig from a TOML file (or the defaults) and apply overrides."""
    if path is None:
        cfg = ReplayConfig()
    else:
        p = Path(path)
        data = read_toml(p, what="config")
        try:
            cfg = replay_config_from_dict(data, where="config")
        except ConfigError as err:
            raise ConfigError(err.reason, path=p) from err
    return apply_overrides(cfg, overrides)

from replay import fusion_config as fusion_config  # noqa: E402  registers [fusion]
from replay import legs_config as legs_config  # noqa: E402  (registers [legs])
