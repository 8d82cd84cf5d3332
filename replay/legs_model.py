"""The leg classifier on disk: a forest's tree arrays (.npz) and its training manifest (.json).

The .npz holds only numeric arrays (:data:`replay.trackers.leg_forest.FOREST_ARRAYS`) and is read
with ``allow_pickle=False``, so loading a model runs no code and needs no scikit-learn. The .json
beside it (same stem) is the manifest, schema ``replay.legs_model/1``:

- ``schema``; ``feature_names`` (must equal :data:`replay.trackers.leg_features.FEATURE_NAMES`);
- ``npz_sha256``: the hash of the .npz, so a manifest never describes another model;
- ``sklearn_version``, ``replay_version``, ``created``;
- ``forest``: the training parameters (trees, depth, ...);
- ``recordings``: what it was trained on (path or scenario name, sha256, frames, clusters, legs);
- ``evaluation``: precision and recall on the held-back frames.

A model written by another scikit-learn version still loads (inference reads the arrays, not
scikit-learn), and :func:`load_model` says so in one warning line, naming both versions.
"""

from __future__ import annotations

import functools
import hashlib
import io
import json
import logging
import zipfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from replay.atomic import atomic_write_bytes, atomic_write_text
from replay.errors import ConfigError
from replay.trackers.leg_features import FEATURE_NAMES, N_FEATURES
from replay.trackers.leg_forest import FOREST_ARRAYS, LegForest

log = logging.getLogger("replay.legs")

SCHEMA = "replay.legs_model/1"


class ModelError(ConfigError):
    """A leg model file is missing, malformed or does not match its manifest."""


@dataclass(frozen=True, eq=False)
class LegModel:
    forest: LegForest
    manifest: dict[str, Any]
    path: str


def shipped_model_path() -> Path:
    """The model inside the package."""
    return Path(str(resources.files("replay") / "data" / "legs_model.npz"))


def manifest_path(npz: Path) -> Path:
    return npz.with_suffix(".json")


def installed_sklearn_version() -> str | None:
    try:
        from importlib.metadata import version

        return version("scikit-learn")
    except Exception:
        return None


@functools.lru_cache(maxsize=8)
def load_model(path: str = "") -> LegModel:
    """Load and check a model (``""``: the shipped one); raises ModelError on any problem."""
    npz = Path(path) if path else shipped_model_path()
    if not npz.is_file():
        raise ModelError("no such leg model file", path=npz)
    man_path = manifest_path(npz)
    if not man_path.is_file():
        raise ModelError(f"the leg model has no manifest {man_path.name} beside it", path=npz)
    data = npz.read_bytes()
    try:
        manifest = json.loads(man_path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ModelError(f"manifest is not JSON: {err}", path=man_path) from err
    if not isinstance(manifest, dict) or manifest.get("schema") != SCHEMA:
        raise ModelError(f"manifest schema is not {SCHEMA}", path=man_path)
    if manifest.get("npz_sha256") != hashlib.sha256(data).hexdigest():
        raise ModelError(f"the manifest does not describe this model (npz_sha256 differs from "
                         f"{npz.name})", path=man_path)
    if list(manifest.get("feature_names", [])) != list(FEATURE_NAMES):
        raise ModelError("the model's features are not this version's leg features",
                         path=man_path)
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            missing = sorted(set(FOREST_ARRAYS) - set(z.files))
            if missing:
                raise ModelError(f"not a leg model: array {missing[0]!r} is missing", path=npz)
            arrays = {k: z[k] for k in FOREST_ARRAYS}
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as err:
        raise ModelError(f"not a leg model (.npz of tree arrays): {err}", path=npz) from err
    try:
        forest = LegForest.from_arrays(arrays, N_FEATURES)
    except (ValueError, TypeError) as err:
        raise ModelError(f"not a leg model: {err}", path=npz) from err
    trained = manifest.get("sklearn_version")
    here = installed_sklearn_version()
    if here is not None and trained != here:
        log.warning("%s: leg model trained with scikit-learn %s, this is %s; inference reads "
                    "the exported trees and does not depend on it; retrain with `replay "
                    "train-legs` to match", npz, trained, here)
    return LegModel(forest, manifest, str(npz))


def export_forest(rf: Any) -> dict[str, np.ndarray]:
    """The tree arrays of a fitted scikit-learn RandomForestClassifier (classes 0 and 1)."""
    classes = list(getattr(rf, "classes_", []))
    if classes != [0, 1]:
        raise ValueError(f"the forest must have classes [0, 1], has {classes}")
    parts: dict[str, list[np.ndarray]] = {k: [] for k in FOREST_ARRAYS}
    offset = 0
    for est in rf.estimators_:
        t = est.tree_
        leaf = t.children_left < 0
        counts = t.value[:, 0, :]
        share = counts[:, 1] / np.maximum(counts.sum(axis=1), 1e-300)
        parts["feature"].append(np.where(leaf, 0, t.feature).astype(np.int32))
        parts["threshold"].append(np.where(leaf, 0.0, t.threshold))
        parts["left"].append(np.where(leaf, -1, t.children_left + offset).astype(np.int32))
        parts["right"].append(np.where(leaf, -1, t.children_right + offset).astype(np.int32))
        parts["value"].append(np.where(leaf, share, 0.0))
        parts["roots"].append(np.array([offset], dtype=np.int32))
        offset += t.node_count
    return {k: np.concatenate(v).astype(FOREST_ARRAYS[k]) for k, v in parts.items()}


def save_model(out: Path, arrays: dict[str, np.ndarray], manifest: dict[str, Any]) -> Path:
    """Write ``out`` (.npz, compressed) and its manifest atomically; returns the manifest path."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]
    data = buf.getvalue()
    full = {"schema": SCHEMA, "feature_names": list(FEATURE_NAMES),
            "npz_sha256": hashlib.sha256(data).hexdigest(), **manifest}
    atomic_write_bytes(out, data)
    man = manifest_path(out)
    atomic_write_text(man, json.dumps(full, indent=2, sort_keys=True) + "\n")
    load_model.cache_clear()
    return man
