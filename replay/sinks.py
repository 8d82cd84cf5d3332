"""What the runner hands to its sinks (Rerun logger, table writer): frames with scored steps.

Sinks never feed back into trackers; they only observe.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from replay.config import ReplayConfig
from replay.rig import Rig
from replay.trackers.base import TrackStep
from replay.types import Frame


class FrameClass:
    """Per-frame classes of DESIGN 7 (plain strings: they are stored in parquet as they are)."""

    CORRECT = "correct"
    FALSE_POSITIVE = "false_positive"
    LOST = "lost"
    UNSCORED = "unscored"
    ALL = ("correct", "false_positive", "lost", "unscored")


@dataclass(frozen=True)
class ScoredStep:
    """A TrackStep with its estimate in odom and its per-frame class against truth."""

    step: TrackStep
    odom_xy_m: tuple[float, float] | None
    error_m: float
    frame_class: str
    #: CLEAR MOT hypotheses (id, x, y, is_target) in the truth's frame (replay.clear_mot).
    hyps: tuple[tuple[int, float, float, bool], ...] = ()


@dataclass(frozen=True, eq=False)
class RunMeta:
    """What a sink needs to know about a run before the first frame."""

    recording_path: Path
    recording_name: str
    recording_sha256: str
    recording_format: str
    rig: Rig
    config: ReplayConfig
    trackers: Sequence[str]
    replay_version: str
    extra: Mapping[str, Any] = field(default_factory=dict)


class Sink(Protocol):
    """Receives a run as it happens. ``close`` is always called, also after an error."""

    def open(self, meta: RunMeta) -> None: ...

    def frame(self, frame: Frame, steps: Mapping[str, ScoredStep]) -> None: ...

    def close(self, summary: Mapping[str, Any] | None) -> None: ...
