"""Training the leg classifier (``replay train-legs``): labelled clusters in, a forest out.

Where the labels come from:

- **Simulator scenarios** (``--suite``, or a recording that ``replay sim`` wrote from a suite
  or a built-in scenario, recognised by its name and checked scan by scan): the scenario is
  simulated again (laser only, the same seed, so the same ranges) and at every scan the humanoids'
  feet and shins are read from PyBullet. A cluster whose centroid lies within
  ``leg_radius_m`` (0.15 m) of a foot (its link's centre of mass) or a shin (the point of the
  knee-ankle segment at the laser's height) is a leg; every other cluster (walls, furniture,
  pillars, arms never reach 10 cm) is not. Clusters within 0.5 m of a person in a skirt are left
  out: the skirt hides the legs, and a skirt is neither a leg nor furniture.
- **Recordings with truth** (``/ground_truth/target`` and ``others``, or any truth replay
  reads): truth is a person's ground point, not their feet, so a cluster within
  ``truth_leg_radius_m`` (0.45 m) of a person is a leg, one farther than
  ``truth_clear_m`` (1.0 m) from everybody is not, and those in between are left out.
- **Recordings with annotations** and no truth: the spans annotated ``false_positive`` for the
  ``legs`` tracker are replayed through the current model, and the clusters its target was
  made of there become non-legs (hard negatives: what fooled it); spans annotated ``ok`` give
  legs.

The last ``holdout`` share of each source's frames (in time, so neighbouring frames do not
leak) is held back; precision and recall at P(leg) >= 0.5 on them go into the manifest.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from replay.config import FramesConfig
from replay.errors import ConfigError, ReplayError
from replay.legs_config import LegsConfig
from replay.trackers.leg_features import LegClusters, cluster_legs, scan_features
from replay.types import FloatArray, Frame, Scan

#: A cluster this close to a simulated foot or shin is a leg (the issue's 0.15 m).
LEG_RADIUS_M = 0.15
#: Truth-labelled recordings: legs within this of a person's ground point ...
TRUTH_LEG_RADIUS_M = 0.45
#: ... and non-legs farther than this from every person.
TRUTH_CLEAR_M = 1.0
#: Clusters this close to a skirt wearer are left out of simulator labels.
SKIRT_IGNORE_M = 0.5
IGNORE = -1
Progress = Callable[[str, int, int], None]  # (source, done, total)


@dataclass(frozen=True, eq=False)
class Samples:
    """Labelled clusters of one source: features (N, F), labels (N,) in {0, 1}, frame (N,)."""

    source: str
    sha256: str
    x: FloatArray
    y: np.ndarray
    frame: np.ndarray
    frames: int
    how: str

    def summary(self) -> dict[str, Any]:
        return {"source": self.source, "sha256": self.sha256, "labels": self.how,
                "frames": self.frames, "clusters": len(self.y),
                "legs": int(self.y.sum())}


def clusters_of(scan: Scan, cfg: LegsConfig) -> LegClusters:
    return cluster_legs(scan, join_m=cfg.cluster_join_m, window_beams=cfg.cluster_window_beams,
                        min_points=cfg.min_points, max_range_m=cfg.max_detect_range_m)


def label_by_points(cents: FloatArray, legs_xy: FloatArray, ignore_xy: FloatArray,
                    radius_m: float = LEG_RADIUS_M) -> np.ndarray:
    """1 within ``radius_m`` of a leg point, IGNORE near an ignored point, else 0."""
    y = np.zeros(len(cents), dtype=np.int64)
    if len(cents) == 0:
        return y
    if len(ignore_xy):
        d = np.linalg.norm(cents[:, None, :] - ignore_xy[None, :, :], axis=2).min(axis=1)
        y[d < SKIRT_IGNORE_M] = IGNORE
    if len(legs_xy):
        d = np.linalg.norm(cents[:, None, :] - legs_xy[None, :, :], axis=2).min(axis=1)
        y[d < radius_m] = 1
    return y


def label_by_truth(cents: FloatArray, people_xy: FloatArray) -> np.ndarray:
    """Truth labels: leg near a person's ground point, non-leg far from all, IGNORE between."""
    y = np.full(len(cents), IGNORE, dtype=np.int64)
    if len(cents) == 0:
        return y
    if len(people_xy) == 0:
        y[:] = 0
        return y
    d = np.linalg.norm(cents[:, None, :] - people_xy[None, :, :], axis=2).min(axis=1)
    y[d < TRUTH_LEG_RADIUS_M] = 1
    y[d > TRUTH_CLEAR_M] = 0
    return y


# --------------------------------------------------------------------------- simulator


_PAPER_NAME = re.compile(r"^paper_(trousers|skirt)_v([0-9.]+)_s(\d+)$")
_SUITE_NAME = re.compile(r"^(.+)_s(\d+)$")


def scenario_for_name(name: str) -> Any | None:
    """The suite or built-in scenario that ``replay sim`` names ``name``, or None."""
    from replay.sim.scenario import Clothing, builtin_names, builtin_scenario
    from replay.sim.suites import paper_variant

    m = _PAPER_NAME.match(name)
    if m:
        return paper_variant(builtin_scenario("paper"), float(m.group(2)),
                             Clothing(m.group(1)), int(m.group(3)))
    m = _SUITE_NAME.match(name)
    if m and m.group(1) in builtin_names():
        sc = builtin_scenario(m.group(1))
        return dataclasses.replace(sc, seed=int(m.group(2)), name=name)
    if name in builtin_names():
        return builtin_scenario(name)
    return None


def _sim_frames(sc: Any, duration_s: float | None) -> Iterator[tuple[Scan, FloatArray,
                                                                     FloatArray]]:
    """(scan, leg points, skirt points) in the laser frame at every scan of scenario ``sc``."""
    from replay.sim.person import FEET
    from replay.sim.record import NS, Simulation, stamps_ns
    from replay.sim.scenario import Clothing

    sc = dataclasses.replace(sc, camera=dataclasses.replace(sc.camera, enabled=False))
    rng = np.random.default_rng(sc.seed)
    with Simulation(sc, duration_s=duration_s) as sim:
        p, cid = sim.world.p, sim.world.cid
        lz, rig = sim.laser, sim.rig
        bodies = [sim.target, *sim.others]
        for stamp in stamps_ns(sc.laser.rate_hz, sim.duration_s):
            t = stamp / NS
            ranges = sim.scan(t, rng)
            ranges = np.where(np.isfinite(ranges), ranges, np.nan)
            scan = Scan(stamp, rig.laser_frame, lz.angle_min, lz.angle_increment,
                        sc.laser.range_min_m, sc.laser.range_max_m, ranges)
            laser_world = sim.base_pose(t).compose(rig.laser_in_base)
            z_laser = float(laser_world.translation[2])
            legs, skirts = [], []
            for body in bodies:
                if p.getBasePositionAndOrientation(body.body, physicsClientId=cid)[0][2] < -10:
                    continue  # hidden
                for foot in FEET:
                    knee = p.getLinkState(body.body, foot - 1, computeForwardKinematics=True,
                                          physicsClientId=cid)[4]
                    ankle_state = p.getLinkState(body.body, foot, computeForwardKinematics=True,
                                                 physicsClientId=cid)
                    ankle, foot_com = np.asarray(ankle_state[4]), np.asarray(ankle_state[0])
                    knee = np.asarray(knee)
                    legs.append(foot_com)
                    if ankle[2] < z_laser < knee[2]:
                        k = (z_laser - ankle[2]) / (knee[2] - ankle[2])
                        legs.append(ankle + k * (knee - ankle))
                    else:
                        legs.append(ankle)
                if body.person.clothing is Clothing.SKIRT:
                    skirts.extend(legs[-4:])
            yield scan, _in_frame(laser_world, legs), _in_frame(laser_world, skirts)


def _in_frame(tf: Any, pts: list[np.ndarray]) -> FloatArray:
    """World points (N, 3) in the frame ``tf`` places, as (N, 2)."""
    return tf.inverse_apply(np.asarray(pts))[:, :2] if pts else np.zeros((0, 2))


def sim_samples(sc: Any, cfg: LegsConfig, *, duration_s: float | None = None,
                check: Sequence[Scan] = (), source: str | None = None,
                sha256: str = "") -> Samples:
    """Labelled clusters of scenario ``sc`` simulated again. ``check``: the recording's scans,
    which must equal the simulated ones (else the recording was not made from ``sc``)."""
    xs, ys, fs = [], [], []
    n = 0
    for i, (scan, legs, skirts) in enumerate(_sim_frames(sc, duration_s)):
        if i < len(check):
            rec = check[i].ranges_m
            if rec.shape != scan.ranges_m.shape or not np.allclose(
                    np.nan_to_num(rec, nan=-1.0), np.nan_to_num(scan.ranges_m, nan=-1.0),
                    atol=1e-4):
                raise ConfigError(f"the recording's scan {i} differs from scenario {sc.name} "
                                  f"simulated again: label it by truth instead",
                                  path=source)
        cl = clusters_of(scan, cfg)
        y = label_by_points(cl.centroids_xy_m, legs, skirts)
        keep = y != IGNORE
        xs.append(scan_features(scan, cl)[keep])
        ys.append(y[keep])
        fs.append(np.full(int(keep.sum()), i))
        n += 1
    return _samples(source or f"scenario:{sc.name}", sha256, xs, ys, fs, n, "simulator")


def _samples(source: str, sha256: str, xs: list[FloatArray], ys: list[np.ndarray],
             fs: list[np.ndarray], n: int, how: str) -> Samples:
    from replay.trackers.leg_features import N_FEATURES

    x = np.concatenate(xs) if xs else np.zeros((0, N_FEATURES))
    y = np.concatenate(ys) if ys else np.zeros(0, dtype=np.int64)
    f = np.concatenate(fs) if fs else np.zeros(0, dtype=np.int64)
    return Samples(source, sha256, x, y, f, n, how)


# --------------------------------------------------------------------------- recordings


def _people_in_laser(frame: Frame, rig: Any) -> FloatArray | None:
    """Truth people (target and others) in the laser frame, or None without truth."""
    t = frame.truth
    if t is None:
        return None
    pts: list[tuple[float, float]] = []
    if t.target_xy_m is not None:
        pts.append(t.target_xy_m)
    pts.extend((float(o[0]), float(o[1])) for o in np.asarray(t.others_xy_m).reshape(-1, 2))
    if not pts:
        return np.zeros((0, 2))
    odom = np.asarray(pts, dtype=np.float64)
    base = frame.pose.from_odom(odom) if frame.pose is not None else odom
    return rig.base_to_laser(np.column_stack([base, np.zeros(len(base))]))


def recording_samples(path: Path, cfg: LegsConfig, frames_cfg: FramesConfig,
                      progress: Progress | None = None) -> Samples:
    """Labelled clusters of one recording (module docstring: simulator, truth, annotations)."""
    from replay.annotations import load_annotations
    from replay.frames import open_frames
    from replay.manifest import recording_hash

    sha = recording_hash(path)
    with open_frames(path, frames_cfg) as fs:
        meta = fs.meta
        sc = scenario_for_name(meta.name)
        frames = list(fs)
    if not frames:
        raise ConfigError("the recording has no scans to learn from", path=path)
    if sc is not None and frames[0].truth is not None:
        try:
            duration = (frames[-1].stamp_ns - frames[0].stamp_ns) / 1e9 + 1e-6
            return sim_samples(sc, cfg, duration_s=duration, check=[f.scan for f in frames],
                               source=str(path), sha256=sha)
        except ReplayError:
            pass  # not made from that scenario after all: use its truth
    if any(f.truth is not None for f in frames):
        xs, ys, fis = [], [], []
        for i, frame in enumerate(frames):
            people = _people_in_laser(frame, meta.rig)
            if people is None:
                continue
            cl = clusters_of(frame.scan, cfg)
            y = label_by_truth(cl.centroids_xy_m, people)
            keep = y != IGNORE
            xs.append(scan_features(frame.scan, cl)[keep])
            ys.append(y[keep])
            fis.append(np.full(int(keep.sum()), i))
            if progress is not None:
                progress(str(path), i + 1, len(frames))
        return _samples(str(path), sha, xs, ys, fis, len(frames), "truth")
    events = [e for e in load_annotations(path) if e.tracker in ("legs", "*")
              and str(e.kind) in ("false_positive", "ok")]
    if not events:
        raise ConfigError("the recording has neither truth nor false_positive/ok annotations "
                          "of the legs tracker to learn from", path=path)
    return _annotated_samples(path, sha, frames, events, cfg, meta.rig)


def _annotated_samples(path: Path, sha: str, frames: list[Frame], events: list[Any],
                       cfg: LegsConfig, rig: Any) -> Samples:
    """The target's clusters of the legs tracker inside annotated spans (hard examples)."""
    from replay.trackers.legs import LegsTracker

    tracker = LegsTracker()
    tracker.reset(rig, cfg)
    xs, ys, fis = [], [], []
    for i, frame in enumerate(frames):
        step = tracker.step(frame)
        label = None
        for e in events:
            end = e.t_end_ns if e.t_end_ns is not None else e.t_ns
            if e.t_ns <= frame.stamp_ns <= end:
                label = 0 if str(e.kind) == "false_positive" else 1
        if label is None or not step.target_clusters or step.clusters is None:
            continue
        feats = scan_features(frame.scan, step.clusters)[list(step.target_clusters)]
        xs.append(feats)
        ys.append(np.full(len(feats), label))
        fis.append(np.full(len(feats), i))
    return _samples(str(path), sha, xs, ys, fis, len(frames), "annotations")


# --------------------------------------------------------------------------- training


@dataclass(frozen=True)
class ForestParams:
    """The random forest's parameters (scikit-learn names)."""

    n_estimators: int = 20
    max_depth: int = 12
    min_samples_leaf: int = 3
    seed: int = 0
    holdout: float = 0.2


def split(samples: Sequence[Samples], holdout: float) -> tuple[np.ndarray, ...]:
    """(x_train, y_train, x_test, y_test); the last ``holdout`` of each source's frames is held
    back."""
    parts: list[list[np.ndarray]] = [[], [], [], []]
    for s in samples:
        cut = math.floor(s.frames * (1.0 - holdout))
        test = s.frame >= cut
        parts[0].append(s.x[~test])
        parts[1].append(s.y[~test])
        parts[2].append(s.x[test])
        parts[3].append(s.y[test])
    return tuple(np.concatenate(p) for p in parts)


def precision_recall(y: np.ndarray, p: np.ndarray, threshold: float = 0.5) -> dict[str, float]:
    pred = p >= threshold
    tp = int(np.sum(pred & (y == 1)))
    fp = int(np.sum(pred & (y == 0)))
    fn = int(np.sum(~pred & (y == 1)))
    return {"threshold": threshold, "tp": tp, "fp": fp, "fn": fn,
            "precision": tp / (tp + fp) if tp + fp else float("nan"),
            "recall": tp / (tp + fn) if tp + fn else float("nan")}


def train(samples: Sequence[Samples], params: ForestParams) -> tuple[Any, dict[str, Any]]:
    """Fit the forest on the training frames; returns it and the held-back evaluation."""
    try:
        from sklearn.ensemble import RandomForestClassifier
    except ImportError as err:
        raise ConfigError("train-legs needs scikit-learn: pip install 'replay[train]'") from err
    from replay.legs_model import export_forest
    from replay.trackers.leg_features import N_FEATURES
    from replay.trackers.leg_forest import LegForest

    x_tr, y_tr, x_te, y_te = split(samples, params.holdout)
    if len(set(y_tr.tolist())) < 2:
        raise ConfigError("the training clusters need both legs and non-legs; give more or "
                          "other recordings")
    rf = RandomForestClassifier(
        n_estimators=params.n_estimators, max_depth=params.max_depth,
        min_samples_leaf=params.min_samples_leaf, class_weight="balanced",
        random_state=params.seed, n_jobs=1)
    rf.fit(x_tr.astype(np.float32), y_tr)
    forest = LegForest.from_arrays(export_forest(rf), N_FEATURES)
    evaluation: dict[str, Any] = {"train_clusters": len(y_tr),
                                  "train_legs": int(y_tr.sum()),
                                  "test_clusters": len(y_te), "test_legs": int(y_te.sum())}
    if len(y_te):
        evaluation["held_back"] = precision_recall(y_te, forest.predict(x_te))
    return rf, evaluation


def write_model(out: Path, rf: Any, samples: Sequence[Samples], params: ForestParams,
                evaluation: dict[str, Any]) -> Path:
    """Export the trees and write the model with its manifest; returns the manifest path."""
    from replay import __version__
    from replay.annotations import now_iso
    from replay.legs_model import export_forest, installed_sklearn_version, save_model

    manifest = {
        "sklearn_version": installed_sklearn_version(), "replay_version": __version__,
        "created": now_iso(), "forest": dataclasses.asdict(params),
        "recordings": [s.summary() for s in samples], "evaluation": evaluation,
    }
    return save_model(out, export_forest(rf), manifest)
