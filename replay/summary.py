"""``summary.json`` of a run (DESIGN 11): the recording, scores and config per tracker, a manifest.

The keys are a public interface: add to them, never rename them. Apart from
``manifest.created``, identical inputs and config give an identical file.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from replay.annotations import AnnotationEvent, sidecar_path
from replay.atomic import atomic_write_text
from replay.config import ReplayConfig, to_dict
from replay.jsonable import jsonable
from replay.manifest import manifest
from replay.scoring import RunScore
from replay.trackers.base import State

SCHEMA = "replay.summary/1"


def state_counts(counts: Mapping[str, int]) -> dict[str, int]:
    """Frames per tracker state, every state present, in a fixed order."""
    out = {str(s): int(counts.get(str(s), 0)) for s in State}
    out.update({k: int(v) for k, v in sorted(counts.items()) if k not in out})
    return out


def tracker_entry(score: RunScore, config: Any, states: Mapping[str, int]) -> dict[str, Any]:
    """One tracker's block: ``paper``, ``continuous``, ``config`` plus how it was scored."""
    return {
        "paper": score.paper,
        "continuous": score.continuous,
        "config": to_dict(config),
        "scored": score.scored,
        "source": score.source,
        "note": score.note,
        "disagreements": score.disagreements,
        "episodes": score.episodes,
        "states": state_counts(states),
        "clear_mot": score.clear_mot,
    }


def run_manifest(sha256: str, cfg: ReplayConfig, trackers: Sequence[str],
                 start_s: float | None = None, end_s: float | None = None) -> dict[str, Any]:
    """A run's manifest: summary.json's ``manifest`` and (less ``created``) every table's."""
    man = manifest(recording_sha256=sha256, config=cfg, seed=cfg.seed)
    man["schema"] = SCHEMA
    man["trackers"] = list(trackers)
    man["window_s"] = {"start": start_s, "end": end_s}
    return man


def build_summary(
    *,
    recording: Path,
    sha256: str,
    fmt: str,
    duration_s: float,
    frames: int,
    trackers: Mapping[str, Mapping[str, Any]],
    cfg: ReplayConfig,
    window_s: tuple[float | None, float | None] = (None, None),
    annotations: Sequence[AnnotationEvent] = (),
    scenario: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The whole summary; ``trackers`` maps a name to its :func:`tracker_entry`."""
    man = run_manifest(sha256, cfg, list(trackers), *window_s)
    if annotations:
        man["annotations"] = {"path": str(sidecar_path(recording)), "events": len(annotations)}
    rec: dict[str, Any] = {"path": str(recording), "sha256": sha256, "format": fmt,
                           "duration_s": duration_s, "frames": frames}
    if scenario:  # a simulated recording's /sim/scenario (replay.scenario_meta)
        rec["scenario"] = dict(scenario)
    return jsonable({
        "recording": rec,
        "trackers": dict(trackers),
        "manifest": man,
    })


def write_summary(path: Path, summary: Mapping[str, Any]) -> None:
    """Write ``summary`` as indented JSON, atomically."""
    atomic_write_text(path, json.dumps(jsonable(summary), indent=2, allow_nan=False) + "\n")


def without_created(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The summary minus ``manifest.created``: what must match between identical runs."""
    out = json.loads(json.dumps(summary))
    out.get("manifest", {}).pop("created", None)
    return out
