"""The tracker protocol, the TrackStep every tracker returns, and the registry (DESIGN 5.4, 6).

Tracker cores are pure: no Rerun, no file I/O, no printing. Sinks consume TrackSteps.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from replay.rig import Rig
from replay.types import Frame


class State(enum.StrEnum):
    INIT = "init"
    TRACKING = "tracking"
    SEARCHING = "searching"
    #: The target is believed hidden: no output, no jump, the filter coasts (fusion).
    OCCLUDED = "occluded"
    LOST = "lost"


class Event(enum.StrEnum):
    """What happened at a step, for the event log (DESIGN 9)."""

    INIT = "init"
    LOST = "lost"
    REACQUIRED = "reacquired"
    REINIT = "reinit"


@dataclass(frozen=True)
class Box:
    """An axis-aligned pixel box: top-left (x, y), width and height."""

    x: int
    y: int
    w: int
    h: int

    @property
    def area(self) -> int:
        return self.w * self.h

    def as_xywh(self) -> tuple[int, int, int, int]:
        return (self.x, self.y, self.w, self.h)


@dataclass(frozen=True)
class Features:
    """Scalar features of a point P (DESIGN 5.1). n6, n7 are NaN for the reference P."""

    n1: float
    n2: float
    n3: float
    n4: float
    n5: float
    n6: float = float("nan")
    n7: float = float("nan")

    def as_tuple(self) -> tuple[float, ...]:
        return (self.n1, self.n2, self.n3, self.n4, self.n5, self.n6, self.n7)


@dataclass(frozen=True)
class PersonTrack:
    """One tracked person (fusion, legs): an identity with a laser-frame position and velocity.

    Trackers that know the other people report every person track, the target among them, so
    that CLEAR MOT can count them as hypotheses and the viewer can draw them with their ids.
    """

    track_id: int
    #: Laser-frame metres (x forward, y left), like ``TrackStep.target_xy_m``.
    xy_m: tuple[float, float]
    velocity_mps: tuple[float, float] = (0.0, 0.0)
    is_target: bool = False
    #: The tracker's own confidence in [0, 1] that this is a person.
    confidence: float = 1.0


@dataclass(frozen=True)
class Gate:
    """A motion gate in laser-frame metres: where the target is predicted and how far it may be.

    A point p is inside when (p - center)^T cov^-1 (p - center) <= chi2.
    """

    center_xy_m: tuple[float, float]
    cov: tuple[tuple[float, float], tuple[float, float]]
    chi2: float


class Rejection(enum.StrEnum):
    """Why a candidate was not taken, per candidate, for the viewer and attribution."""

    ACCEPTED = "accepted"
    GATE = "gate"  # outside the motion gate, whatever its rho
    RHO = "rho"  # rho over theta
    APPEARANCE = "appearance"  # the camera vetoed it
    OTHER_TRACK = "other_track"  # it belongs to another person's track
    NO_PERSON = "no_person"  # on no person-like cluster (or no leg, when legs are required)


@dataclass(frozen=True)
class RhoTerms:
    """rho at one point and its eight weighted terms lambda_i * n_i (i = 0..7; DESIGN 5.2)."""

    rho: float
    terms: tuple[float, float, float, float, float, float, float, float]


@runtime_checkable
class Probing(Protocol):
    """A tracker that can evaluate its objective at any laser-frame point of the current frame.

    Called by the runner after ``step`` on the same frame, with the truth; never by the tracker
    itself, and a tracker never sees truth in ``step``. ``None`` where it cannot evaluate there.
    """

    def probe(self, frame: Frame, xy_m: tuple[float, float]) -> RhoTerms | None: ...


def _empty_px() -> npt.NDArray[np.int64]:
    return np.zeros((0, 2), dtype=np.int64)


def _empty_rho() -> npt.NDArray[np.float64]:
    return np.zeros(0, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class TrackStep:
    """Everything a tracker computed at one frame: what is logged and scored (DESIGN 5.4)."""

    frame: int
    stamp_ns: int
    state: State
    #: Estimate in laser-frame metres (x forward, y left), or None.
    target_xy_m: tuple[float, float] | None = None
    #: Estimate as an LRF_img pixel (row, col), or None.
    target_px: tuple[int, int] | None = None
    min_rho: float = float("nan")
    #: Candidate pixels (K, 2) as (row, col), and their rho (K,). Empty for trackers without rho.
    candidates_px: npt.NDArray[np.int64] = field(default_factory=_empty_px)
    candidates_rho: npt.NDArray[np.float64] = field(default_factory=_empty_rho)
    reference: Features | None = None
    chosen: Features | None = None
    c_p: Box | None = None
    c_tau: Box | None = None
    reinit: bool = False
    camera_used: bool = False
    events: tuple[Event, ...] = ()
    #: The sample S (BGR crop), only on the step that saved it.
    sample: npt.NDArray[np.uint8] | None = None
    #: The box the tracker itself tracks in LRF_img (x, y, w, h), e.g. the LRF_p square or MIL box.
    lrf_box: Box | None = None
    #: Every person track the tracker keeps (fusion, legs), the target flagged; empty otherwise.
    tracks: tuple[PersonTrack, ...] = ()
    #: The motion gate the candidates were tested against (fusion), or None.
    gate: Gate | None = None
    #: Per candidate, aligned with ``candidates_px``: why it was or was not taken. Empty when
    #: the tracker does not say.
    candidates_why: tuple[Rejection, ...] = ()
    #: rho and its terms at the chosen point, for trackers with rho.
    chosen_terms: RhoTerms | None = None
    #: rho and its terms at the truth, filled by the runner through ``Probing`` (never by step).
    truth_terms: RhoTerms | None = None
    #: rho and its terms at the two best alternatives to the chosen point, filled by the runner.
    runner_up_terms: tuple[RhoTerms, ...] = ()


@runtime_checkable
class Tracker(Protocol):
    """``reset`` once per recording, then ``step`` once per frame, in order."""

    name: str

    def reset(self, rig: Rig, config: Any) -> None: ...

    def step(self, frame: Frame) -> TrackStep: ...


_REGISTRY: dict[str, Callable[[], Tracker]] = {}


def register(name: str) -> Callable[[Callable[[], Tracker]], Callable[[], Tracker]]:
    """Class decorator: make a tracker available by ``name``."""

    def deco(factory: Callable[[], Tracker]) -> Callable[[], Tracker]:
        _REGISTRY[name] = factory
        return factory

    return deco


def create(name: str) -> Tracker:
    """A fresh tracker by name; raises ConfigError for unknown names."""
    from replay.errors import ConfigError

    try:
        factory = _REGISTRY[name]
    except KeyError as err:
        raise ConfigError(
            f"unknown tracker {name!r} (known: {', '.join(sorted(_REGISTRY))})"
        ) from err
    return factory()


def names() -> list[str]:
    return sorted(_REGISTRY)
