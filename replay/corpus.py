"""Scoring a corpus: find run folders (or replay recordings), score every tracker's table, group.

This is the library behind ``replay score`` and ``replay report``. Stored tables are always
scored again from their parquet (so a changed rule or new annotations apply), with the scoring
config the run recorded in ``summary.json`` (``manifest.config.scoring``) unless one is given.

Groups (``group_by``):

* ``speed``: the target's walking speed. From ``summary.json`` ``recording.scenario`` when present
  (``speed_mps``, ``speed`` or ``target.speed_mps``), else a ``v<speed>`` token of the recording
  name (``paper_trousers_v0.5_s003``, ``01_paper_trousers_v0.5``), else the measured mean target
  speed rounded to 0.1 m/s, else ``unknown``.
* ``clothing``: ``recording.scenario.clothing``, else a clothing word in the name (``trousers``,
  ``skirt``, ``dress``, ``pants``), else ``unknown``.
* ``scenario``: ``recording.scenario.name``, else the name without a leading index (``01_``) and
  a trailing seed (``_s003``).
* ``group``: ``recording.scenario.group`` (the hard suite's families of cases, written into the
  recording by the simulator: ``replay.scenario_meta``), else the ``scenario``.
* none: one group, ``all``.

The JSON of ``replay score --json`` (schema ``replay.score/1``)::

    {
      "schema": "replay.score/1",
      "group_by": "speed",                        # or null
      "groups": {                                  # per tracker, per group: paper Eq. 5
        "mil": {"0.5": {"N": 4, "N_f": 2, "sum_l_m": 101.2, "sum_L_m": 152.0, "mu": 0.58,
                         "unscored": 0, "note": "", "mean_speed_mps": 0.5,
                         "mean_robot_m": 24.1, "mean_l_m": 25.3, "mu_basis": "distance",
                         "clear_mot": {"mota": 0.8, "motp": 0.21, "misses": 40, ...}}}
      },
      "runs": [                                    # one row per recording and tracker
        {"recording": "paper_trousers_v0.5_s003", "run_dir": "...", "recording_path": "...",
         "tracker": "mil", "speed": "0.5", "clothing": "trousers",
         "scenario": "paper_trousers_v0.5", "group": "paper_trousers_v0.5", "scored": true,
         "source": "truth", "note": "",
         "ended_by": "false_positive", "end_stamp_ns": 1, "end_s": 12.3, "l_m": 6.1,
         "L_m": 38.0, "robot_m": 5.9, "fp": 1, "duration_s": 76.0, "target_speed_mps": 0.5,
         "disagreements": 0, "mu_basis": "distance", "l_s": 30.1, "L_s": 76.0,
         "mota": 0.8, "motp": 0.21, "misses": 40, "false_positives": 12, "id_switches": 1,
         "objects": 760, "detections": 708, "mot_frames": 760,
         ...the continuous metrics of DESIGN 7.2...}
      ],
      "disagreements": [                           # truth vs annotations, each place
        {"recording": "...", "tracker": "mil", "t_s": 12.3, "t_end_s": 14.0,
         "annotation_id": "3f2a9c1b7d4e", "annotation": "false_positive", "truth": "correct",
         "frames": 17, "t_ns": 1, "t_end_ns": 2, "frames_in_span": 18}
      ]
    }

Without odometry ``mu_basis`` is ``time``: ``l_s``/``L_s`` (and ``sum_l_s``/``sum_L_s``) replace
the null ``l_m``/``L_m`` (replay.scoring). CLEAR MOT (replay.clear_mot) is per run in the row and
per group in ``clear_mot``.

Each run row also has ``config_sha256`` (of the tracker's config, the frames config and the
seed the run was made with). When one tracker's runs were made with different configs, they are
never pooled: their ``tracker`` becomes ``<tracker>@<first 8 hex of config_sha256>`` (the plain
name kept in ``tracker_name``) and a warning names the labels.

NaN is written as null. Unscored runs (no truth, no annotations) have ``scored: false`` and null
paper values and are left out of their group's mu (counted in ``unscored``).
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from replay.annotations import load_annotations
from replay.attribution import CAUSES
from replay.clear_mot import KEYS as MOT_KEYS
from replay.clear_mot import aggregate as aggregate_mot
from replay.config import ReplayConfig, ScoringConfig, from_dict
from replay.errors import ConfigError, OutputError
from replay.jsonable import jsonable
from replay.run_folders import recording_stem
from replay.scoring import effective_classes, mu, score_run

log = logging.getLogger("replay.corpus")

SCHEMA = "replay.score/1"
GROUP_BYS = ("speed", "clothing", "scenario", "group")
CLOTHING_WORDS = ("trousers", "skirt", "dress", "pants")
RECORDING_SUFFIXES = (".bag", ".mcap", ".db3")
#: The per-run table of a ``replay batch`` / ``replay protocol`` output folder.
RESULTS_FILE = "results.parquet"
#: Episodes per kind and cause in each run row and group: ``fp_scoring`` .. ``lost_init``.
CAUSE_COLUMNS = tuple(f"{k}_{c}" for k in ("fp", "lost") for c in CAUSES)
#: Columns kept per frame for the report's plots.
FRAME_COLUMNS = ("stamp_ns", "frame_class", "error_m", "odom_x_m", "odom_y_m", "truth_x_m",
                 "truth_y_m", "robot_x_m", "robot_y_m")


@dataclass(frozen=True, eq=False)
class RunFolder:
    """A stored run: ``runs/<recording>/`` with ``<tracker>.parquet`` and ``summary.json``."""

    path: Path
    summary: Mapping[str, Any]
    tables: Mapping[str, Path]

    @property
    def name(self) -> str:
        """The recording's name: the run folder is ``runs/<recording name>/``."""
        return self.path.name

    @property
    def recording_path(self) -> Path | None:
        rec = self.summary.get("recording", {}).get("path")
        return Path(rec) if rec else None


@dataclass(frozen=True, eq=False)
class CorpusScore:
    """Rows per recording and tracker, Eq. 5 per tracker and group, and every disagreement."""

    group_by: str | None
    runs: list[dict[str, Any]]
    groups: dict[str, dict[str, dict[str, Any]]]
    disagreements: list[dict[str, Any]]
    #: Per tracker, the per-frame columns of FRAME_COLUMNS over all runs (only when asked).
    frames: dict[str, pd.DataFrame] = field(default_factory=dict)
    #: Run folders reused for recordings instead of replaying them (same bytes and config).
    reused: list[str] = field(default_factory=list)
    #: Every false-positive and lost episode with its cause (replay.attribution), per run.
    episodes: list[dict[str, Any]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return jsonable({"schema": SCHEMA, "group_by": self.group_by, "groups": self.groups,
                          "runs": self.runs, "disagreements": self.disagreements,
                          "episodes": self.episodes})

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n"


# --------------------------------------------------------------------------- finding runs


def _load_folder(folder: Path) -> RunFolder:
    summary: dict[str, Any] = {}
    sp = folder / "summary.json"
    if sp.is_file():
        try:
            summary = json.loads(sp.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            raise OutputError(f"unreadable summary.json ({err})", path=sp) from err
        if not isinstance(summary, dict):
            raise OutputError("summary.json is not an object", path=sp)
    tables = {p.stem: p for p in sorted(folder.glob("*.parquet"))}
    return RunFolder(folder, summary, tables)


def find_runs(path: Path) -> list[RunFolder]:
    """Run folders at or under ``path`` (a ``runs/<recording>/`` folder or a ``runs/`` tree)."""
    path = Path(path)
    if not path.is_dir():
        return []
    if (path / RESULTS_FILE).is_file() and not (path / "summary.json").is_file():
        return _batch_folders(path)
    if (path / "summary.json").is_file() or any(path.glob("*.parquet")):
        return [_load_folder(path)]
    batches = sorted(p.parent for p in path.rglob(RESULTS_FILE)
                     if not (p.parent / "summary.json").is_file())
    out = [run for b in batches for run in _batch_folders(b)]
    seen = {run.path for run in out}
    folders = sorted({p.parent for p in path.rglob("*.parquet") if p.name != RESULTS_FILE}
                     | {p.parent for p in path.rglob("summary.json")})
    return out + [_load_folder(f) for f in folders if f not in seen]


def _batch_folders(root: Path) -> list[RunFolder]:
    """The run folders of a ``replay batch`` or ``replay protocol`` output (its results.parquet)."""
    from replay.batch import run_folders  # lazy: batch pulls in the executors

    df = read_table(root / RESULTS_FILE)
    missing = {"unit_dir", "tables"} - set(df.columns)
    if missing:
        raise OutputError(f"not a batch results table: missing column(s) {sorted(missing)}",
                          path=root / RESULTS_FILE)
    return [_load_folder(f) for f in run_folders(df, root) if f.is_dir()] if len(df) else []


def is_recording(path: Path) -> bool:
    """A bag file, a bare .db3/.mcap, or a ROS 2 bag folder."""
    p = Path(path)
    if p.is_file():
        return p.suffix.lower() in RECORDING_SUFFIXES
    if p.is_dir():
        return (p / "metadata.yaml").is_file() or any(
            f.suffix.lower() in RECORDING_SUFFIXES for f in p.iterdir() if f.is_file())
    return False


def resolve_runs(paths: Sequence[Path], trackers: Sequence[str], *,
                 replay_cfg: ReplayConfig | None = None,
                 runs_root: Path | None = None,
                 reused: list[Path] | None = None) -> list[RunFolder]:
    """Run folders for ``paths``; a recording is replayed first (``replay.runner.run_replay``)
    unless its run folder already holds a whole run of the same bytes, config and trackers
    (appended to ``reused``)."""
    out: list[RunFolder] = []
    for raw in paths:
        p = Path(raw)
        if not p.exists():
            raise OutputError("no such file or folder", path=p)
        if is_recording(p):
            # lazy: the runner pulls in trackers and sinks
            from replay.config import config_hash
            from replay.manifest import recording_hash
            from replay.run_folders import matching_run
            from replay.runner import run_folder, run_replay

            cfg = replay_cfg or ReplayConfig()
            names = list(trackers) or ["alg1", "mil"]
            folder = run_folder(p, cfg, runs_root)
            sha = recording_hash(p)
            if matching_run(folder, sha256=sha, config_sha256=config_hash(cfg), trackers=names):
                if reused is not None:
                    reused.append(folder)
                out.append(_load_folder(folder))
                continue
            result = run_replay(p, names, cfg, out_dir=runs_root, recording_sha256=sha)
            out.append(_load_folder(Path(result.out_dir)))
            continue
        found = find_runs(p)
        if not found:
            raise OutputError("neither a recording nor a run folder (no summary.json or .parquet)",
                              path=p)
        out.extend(found)
    return out


# --------------------------------------------------------------------------- groups


def _fmt_speed(v: float) -> str:
    return f"{round(float(v), 2):g}"


def _scenario_meta(summary: Mapping[str, Any]) -> Mapping[str, Any]:
    sc = summary.get("recording", {}).get("scenario")
    if isinstance(sc, Mapping):
        return sc
    return {"name": sc} if isinstance(sc, str) else {}


def group_keys(name: str, summary: Mapping[str, Any],
               measured_speed_mps: float | None = None) -> dict[str, str]:
    """``speed``, ``clothing``, ``scenario`` and ``group`` of a run (see the module docstring)."""
    meta = _scenario_meta(summary)
    speed: str | None = None
    t = meta.get("target")
    target: Mapping[str, Any] = t if isinstance(t, Mapping) else {}
    for v in (meta.get("speed_mps"), meta.get("speed"), target.get("speed_mps")):
        if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v):
            speed = _fmt_speed(v)
            break
    if speed is None:
        m = re.search(r"(?:^|[_\-.])v(\d+(?:\.\d+)?)(?=$|[_\-])", name)
        if m:
            speed = _fmt_speed(float(m.group(1)))
    if speed is None and measured_speed_mps is not None and math.isfinite(measured_speed_mps):
        speed = _fmt_speed(round(measured_speed_mps, 1))
    clothing = meta.get("clothing") or target.get("clothing")
    if not isinstance(clothing, str):
        tokens = re.split(r"[_\-.]", name.lower())
        clothing = next((w for w in CLOTHING_WORDS if w in tokens), None)
    scenario = meta.get("name") if isinstance(meta.get("name"), str) else None
    if not scenario:
        scenario = re.sub(r"_s\d+$", "", re.sub(r"^\d+_", "", name)) or name
    group = meta.get("group") if isinstance(meta.get("group"), str) else None
    return {"speed": speed or "unknown", "clothing": clothing or "unknown", "scenario": scenario,
            "group": group or scenario}


# --------------------------------------------------------------------------- scoring


def _scoring_cfg(summary: Mapping[str, Any], override: ScoringConfig | None) -> ScoringConfig:
    if override is not None:
        return override
    data = summary.get("manifest", {}).get("config", {})
    data = data.get("scoring") if isinstance(data, Mapping) else None
    if isinstance(data, Mapping):
        try:
            return from_dict(ScoringConfig, data, where="summary.json scoring")
        except ConfigError as err:
            log.warning("%s; using the default scoring config", err)
    return ScoringConfig()


def read_table(path: Path) -> pd.DataFrame:
    try:
        return pd.read_parquet(path)
    except Exception as err:  # pyarrow raises several unrelated types for a bad file
        raise OutputError(f"unreadable per-frame table ({type(err).__name__})", path=path) from err


def cause_columns(episodes: Sequence[Mapping[str, Any]]) -> dict[str, int]:
    """Episode counts per kind and cause, as the flat CAUSE_COLUMNS."""
    out = dict.fromkeys(CAUSE_COLUMNS, 0)
    for e in episodes:
        out[f"{'fp' if e['kind'] == 'false_positive' else 'lost'}_{e['cause']}"] += 1
    return out


def score_folder(run: RunFolder, trackers: Sequence[str] = (), *,
                 scoring: ScoringConfig | None = None, keep_frames: bool = False,
                 ) -> list[tuple[dict[str, Any], list[dict[str, Any]], pd.DataFrame | None]]:
    """Score each tracker's table of one run: ``(row, disagreements, frames)`` per tracker."""
    cfg = _scoring_cfg(run.summary, scoring)
    rec = run.recording_path
    annotations = load_annotations(rec) if rec is not None else []
    out = []
    for tracker, table_path in run.tables.items():
        if trackers and tracker not in trackers:
            continue
        df = read_table(table_path)
        missing = {"stamp_ns"} - set(df.columns)
        if missing:
            raise OutputError(f"missing column(s) {sorted(missing)}", path=table_path)
        theta = run.summary.get("trackers", {}).get(tracker, {}).get("config", {}).get("theta")
        s = score_run(df, cfg, tracker=tracker, annotations=annotations, theta=theta)
        stamps = df["stamp_ns"].to_numpy(dtype=np.int64)
        start_ns = int(stamps.min()) if len(stamps) else 0
        duration_s = float(stamps.max() - stamps.min()) / 1e9 if len(stamps) else 0.0
        speed = (s.paper["L_m"] / duration_s if s.scored and "truth" in s.source
                 and duration_s > 0 and s.paper["L_m"] is not None else None)
        row: dict[str, Any] = {
            "recording": run.name, "run_dir": str(run.path),
            "recording_path": None if rec is None else str(rec), "tracker": tracker,
            "config_sha256": tracker_config_hash(run.summary, tracker),
            **group_keys(recording_stem(run.name), run.summary, speed),
            "scored": s.scored, "source": s.source, "note": s.note, **s.paper,
            "end_s": (None if s.paper["end_stamp_ns"] is None
                      else (s.paper["end_stamp_ns"] - start_ns) / 1e9),
            "duration_s": duration_s, "target_speed_mps": speed,
            "disagreements": len(s.disagreements), **s.continuous,
            **{k: v for k, v in s.clear_mot.items() if k in MOT_KEYS},
            **cause_columns(s.episodes),
        }
        # Taken out into CorpusScore.episodes by score_corpus; rows stay flat for CSV.
        row["episodes"] = [{"recording": run.name, "tracker": tracker,
                            "t_s": (e["start_ns"] - start_ns) / 1e9, **e} for e in s.episodes]
        dis = [{"recording": run.name, "tracker": tracker,
                "t_s": (d["t_ns"] - start_ns) / 1e9,
                "t_end_s": None if d["t_end_ns"] is None else (d["t_end_ns"] - start_ns) / 1e9,
                **d} for d in s.disagreements]
        frames = None
        if keep_frames:
            frames = pd.DataFrame({c: df[c] if c in df.columns else np.nan
                                   for c in FRAME_COLUMNS})
            frames["frame_class"] = effective_classes(df, cfg, tracker=tracker,
                                                      annotations=annotations)
            frames.insert(0, "recording", run.name)
        out.append((row, dis, frames))
    return out


def tracker_config_hash(summary: Mapping[str, Any], tracker: str) -> str | None:
    """SHA-256 of the tracker's config, the frames config and the seed a run was made with."""
    entry = summary.get("trackers", {}).get(tracker, {})
    man = summary.get("manifest", {})
    if not isinstance(entry, Mapping) or "config" not in entry:
        return None
    frames = man.get("config", {}).get("frames") if isinstance(man, Mapping) else None
    blob = json.dumps({"tracker": entry["config"], "frames": frames,
                       "seed": man.get("seed") if isinstance(man, Mapping) else None},
                      sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def split_configs(rows: Sequence[dict[str, Any]]) -> dict[str, list[str]]:
    """Label the rows of a tracker run with several configs ``tracker@<hash8>``, in place, so
    that they are never pooled; returns tracker -> the labels given."""
    hashes: dict[str, set[str | None]] = {}
    for r in rows:
        hashes.setdefault(str(r["tracker"]), set()).add(r.get("config_sha256"))
    split = {t: hs for t, hs in hashes.items() if len(hs) > 1}
    labels: dict[str, list[str]] = {}
    for r in rows:
        t = str(r["tracker"])
        if t in split:
            h = r.get("config_sha256")
            r["tracker_name"] = t
            r["tracker"] = f"{t}@{h[:8] if h else 'unknown'}"
            if r["tracker"] not in labels.setdefault(t, []):
                labels[t].append(r["tracker"])
    for t, labs in labels.items():
        labs.sort()
        log.warning("%s: runs made with %d different configs; scored apart as %s, never pooled",
                    t, len(labs), ", ".join(labs))
    return labels


def aggregate(runs: Sequence[Mapping[str, Any]], group_by: str | None
              ) -> dict[str, dict[str, dict[str, Any]]]:
    """Eq. 5 per tracker and group, plus the Table 1 averages (speed, robot distance, l)."""
    out: dict[str, dict[str, dict[str, Any]]] = {}
    keyed: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for r in runs:
        g = str(r.get(group_by, "unknown")) if group_by else "all"
        keyed.setdefault((str(r["tracker"]), g), []).append(r)
    for (tracker, g), rows in sorted(keyed.items(),
                                     key=lambda kv: (kv[0][0], _group_sort(kv[0][1]))):
        agg = mu(rows)
        scored = [r for r in rows if r.get("scored")]
        agg["mean_speed_mps"] = _mean(r.get("target_speed_mps") for r in scored)
        agg["mean_robot_m"] = _mean(r.get("robot_m") for r in scored)
        agg["mean_l_m"] = _mean(r.get("l_m") for r in scored)
        agg["mean_L_m"] = _mean(r.get("L_m") for r in scored)
        agg["clear_mot"] = aggregate_mot(scored)
        for key in CAUSE_COLUMNS:
            agg[key] = int(sum(int(r.get(key) or 0) for r in scored))
        out.setdefault(tracker, {})[g] = agg
    return out


def _group_sort(g: str) -> tuple[int, float, str]:
    try:
        return (0, float(g), g)
    except ValueError:
        return (1, 0.0, g)


def _mean(values: Any) -> float | None:
    arr = np.asarray([v for v in values if v is not None], dtype=float)
    arr = arr[np.isfinite(arr)]
    return float(arr.mean()) if arr.size else None


def score_corpus(paths: Sequence[Path], trackers: Sequence[str] = (), *,
                 group_by: str | None = None, scoring: ScoringConfig | None = None,
                 replay_cfg: ReplayConfig | None = None, runs_root: Path | None = None,
                 keep_frames: bool = False,
                 progress: Callable[[str], None] | None = None) -> CorpusScore:
    """Score every run under ``paths`` (replaying recordings first) and group them."""
    if group_by is not None and group_by not in GROUP_BYS:
        raise ConfigError(f"unknown group {group_by!r} (known: {', '.join(GROUP_BYS)})")
    reused: list[Path] = []
    folders = resolve_runs(paths, trackers, replay_cfg=replay_cfg, runs_root=runs_root,
                           reused=reused)
    rows: list[dict[str, Any]] = []
    dis: list[dict[str, Any]] = []
    kept: list[tuple[dict[str, Any], pd.DataFrame]] = []
    eps: list[dict[str, Any]] = []
    for folder in folders:
        if progress is not None:
            progress(folder.name)
        for row, d, f in score_folder(folder, trackers, scoring=scoring, keep_frames=keep_frames):
            eps.extend(row.pop("episodes", []))
            rows.append(row)
            dis.extend(d)
            if f is not None:
                kept.append((row, f))
    split_configs(rows)
    frames: dict[str, list[pd.DataFrame]] = {}
    for row, f in kept:
        frames.setdefault(row["tracker"], []).append(f)
    if not rows:
        raise OutputError("no per-frame tables found" + (f" for {', '.join(trackers)}"
                                                         if trackers else ""),
                          path=", ".join(str(p) for p in paths))
    rows.sort(key=lambda r: (r["tracker"], r["recording"]))
    eps.sort(key=lambda e: (e["tracker"], e["recording"], e["start_ns"]))
    return CorpusScore(group_by, rows, aggregate(rows, group_by), dis,
                       {t: pd.concat(v, ignore_index=True) for t, v in frames.items()},
                       reused=[str(p) for p in reused], episodes=eps)


def ensure_run(recording: Path | None = None, trackers: Sequence[str] = ("alg1", "mil"), *,
               runs_root: Path | None = None, cfg: ReplayConfig | None = None,
               end_s: float | None = None) -> RunFolder:
    """The run folder of ``recording`` (default: the bundled sample), replaying it once (up to
    ``end_s``) with a Rerun file when it has no tables yet. For notebooks that start from a
    recording."""
    from replay.rerun_log import RerunSink
    from replay.runner import run_folder, run_replay
    from replay.samples import default_sample

    cfg = cfg or ReplayConfig()
    rec = Path(recording) if recording is not None else default_sample()
    folder = run_folder(rec, cfg, runs_root)
    if not all((folder / f"{t}.parquet").is_file() for t in trackers):
        sink = RerunSink(rrd_path=folder / "replay.rrd", annotations=load_annotations(rec))
        run_replay(rec, list(trackers), cfg, out_dir=runs_root, end_s=end_s, sinks=[sink])
    return _load_folder(folder)
