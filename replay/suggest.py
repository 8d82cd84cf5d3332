"""Candidate false positives for review (DESIGN 8), found in a run folder's per-frame tables.

Each finding becomes a ``candidate`` event (source ``auto``) over the frames where it holds
(consecutive frames are merged into one span):

* ``jump``: the estimate moved more than ``jump_m`` (0.5 m) between consecutive frames (in odom,
  or in the laser frame when there is no pose);
* ``n5``: the chosen patch has n5 = 1;
* ``rho``: min_rho spikes: above the run's median by more than ``rho_z`` (6) robust standard
  deviations (1.4826 x the median absolute deviation, at least 0.05);
* ``disagree``: two trackers' estimates are more than ``disagree_m`` (0.75 m) apart
  (tracker ``"*"``).

Findings of one tracker less than ``merge_gap_s`` (1 s) apart are merged into one candidate (a
run of single-frame jumps and spikes is one moment to review, not twenty), and the candidates are
ranked: most flagged frames first, then most kinds of finding, then time.

Ids are derived from the finding (tracker, reason, time), so suggesting twice adds nothing new.
"""

from __future__ import annotations

import hashlib
import itertools
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pandas as pd

from replay.annotations import AnnotationEvent, Kind, now_iso
from replay.scoring import runs_of


@dataclass(frozen=True)
class SuggestConfig:
    jump_m: float = 0.5
    rho_z: float = 6.0
    rho_min_sigma: float = 0.05
    disagree_m: float = 0.75
    merge_gap_s: float = 1.0


def _xy(df: pd.DataFrame) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The estimate in odom where there is one, else in the laser frame."""
    ox = df["odom_x_m"].to_numpy(dtype=float)
    oy = df["odom_y_m"].to_numpy(dtype=float)
    if np.isfinite(ox).any() or "target_x_m" not in df.columns:
        return ox, oy
    return df["target_x_m"].to_numpy(dtype=float), df["target_y_m"].to_numpy(dtype=float)


def _event(tracker: str, reason: str, stamps: npt.NDArray[np.int64], a: int, b: int,
           note: str) -> AnnotationEvent:
    t_ns, t_end = int(stamps[a]), (None if a == b else int(stamps[b]))
    digest = hashlib.sha1(f"{tracker}|{reason}|{t_ns}|{t_end}".encode()).hexdigest()[:11]
    return AnnotationEvent(id=f"c{digest}", tracker=tracker, kind=Kind.CANDIDATE, t_ns=t_ns,
                           t_end_ns=t_end, note=note, source="auto", created=now_iso())


def _spans(tracker: str, reason: str, mask: npt.NDArray[np.bool_],
           stamps: npt.NDArray[np.int64], describe: str) -> list[AnnotationEvent]:
    return [_event(tracker, reason, stamps, a, b, f"{describe} ({b - a + 1} frame(s))")
            for a, b in runs_of(mask)]


def suggest_table(df: pd.DataFrame, tracker: str,
                  cfg: SuggestConfig = SuggestConfig()) -> list[AnnotationEvent]:
    """Candidates from one tracker's table (jumps, n5 = 1, rho spikes)."""
    if len(df) < 2:
        return []
    df = df.sort_values("stamp_ns", kind="stable").reset_index(drop=True)
    stamps = df["stamp_ns"].to_numpy(dtype=np.int64)
    x, y = _xy(df)
    step = np.r_[np.nan, np.hypot(np.diff(x), np.diff(y))]
    out = _spans(tracker, "jump", np.nan_to_num(step, nan=0.0) > cfg.jump_m, stamps,
                 f"{tracker}: estimate jumped over {cfg.jump_m} m between frames")
    if "n5" in df.columns:
        n5 = df["n5"].to_numpy(dtype=float)
        out += _spans(tracker, "n5", np.isclose(n5, 1.0), stamps,
                      f"{tracker}: chosen patch has n5 = 1")
    if "min_rho" in df.columns:
        rho = df["min_rho"].to_numpy(dtype=float)
        ok = np.isfinite(rho)
        if ok.sum() >= 5:
            med = float(np.median(rho[ok]))
            sigma = max(1.4826 * float(np.median(np.abs(rho[ok] - med))), cfg.rho_min_sigma)
            spike = ok & (np.nan_to_num(rho, nan=med) > med + cfg.rho_z * sigma)
            out += _spans(tracker, "rho", spike, stamps,
                          f"{tracker}: min_rho spike above {med + cfg.rho_z * sigma:.3f} "
                          f"(median {med:.3f})")
    return out


def suggest_disagreements(tables: Mapping[str, pd.DataFrame],
                          cfg: SuggestConfig = SuggestConfig()) -> list[AnnotationEvent]:
    """Candidates where two trackers' estimates are far apart (matched by frame stamp)."""
    out: list[AnnotationEvent] = []
    for (ta, da), (tb, db) in itertools.combinations(sorted(tables.items()), 2):
        cols = ["stamp_ns", "odom_x_m", "odom_y_m"]
        m = da[cols].merge(db[cols], on="stamp_ns", suffixes=("_a", "_b")).sort_values("stamp_ns")
        if m.empty:
            continue
        d = np.hypot(m["odom_x_m_a"] - m["odom_x_m_b"], m["odom_y_m_a"] - m["odom_y_m_b"])
        far = np.nan_to_num(d.to_numpy(dtype=float), nan=0.0) > cfg.disagree_m
        out += _spans("*", f"disagree:{ta}:{tb}", far, m["stamp_ns"].to_numpy(dtype=np.int64),
                      f"{ta} and {tb} estimates over {cfg.disagree_m} m apart")
    return out


def suggest_run(run_dir: Path, cfg: SuggestConfig = SuggestConfig()) -> list[AnnotationEvent]:
    """All candidates of a ``runs/<recording>/`` folder, sorted by time."""
    from replay.corpus import find_runs, read_table
    from replay.errors import OutputError

    runs = find_runs(Path(run_dir))
    if len(runs) != 1:
        raise OutputError("expected one run folder (with <tracker>.parquet tables)", path=run_dir)
    tables = {t: read_table(p) for t, p in runs[0].tables.items()}
    for t, df in tables.items():
        missing = {"stamp_ns", "odom_x_m", "odom_y_m"} - set(df.columns)
        if missing:
            raise OutputError(f"missing column(s) {sorted(missing)}", path=runs[0].tables[t])
    out = [ev for t, df in tables.items() for ev in suggest_table(df, t, cfg)]
    out += suggest_disagreements(tables, cfg)
    return merge_and_rank(out, cfg.merge_gap_s)


_FRAMES = re.compile(r"\((\d+) frame\(s\)\)$")


def flagged_frames(ev: AnnotationEvent) -> int:
    """How many frames a candidate flags (its note ends ``(N frame(s))``)."""
    m = _FRAMES.search(ev.note)
    return int(m.group(1)) if m else 1


def _end(ev: AnnotationEvent) -> int:
    return ev.t_end_ns if ev.t_end_ns is not None else ev.t_ns


def _merged(group: list[AnnotationEvent]) -> AnnotationEvent:
    if len(group) == 1:
        return group[0]
    tracker = group[0].tracker
    t_ns, t_end = group[0].t_ns, max(_end(e) for e in group)
    frames = sum(flagged_frames(e) for e in group)
    whats = list(dict.fromkeys(_FRAMES.sub("", e.note).strip().removeprefix(f"{tracker}: ")
                               for e in group))
    digest = hashlib.sha1("|".join(e.id for e in group).encode()).hexdigest()[:11]
    note = (f"{tracker}: {len(group)} findings over {(t_end - t_ns) / 1e9:.1f} s: "
            f"{'; '.join(whats)} ({frames} frame(s))")
    return AnnotationEvent(id=f"c{digest}", tracker=tracker, kind=Kind.CANDIDATE, t_ns=t_ns,
                           t_end_ns=t_end, note=note, source="auto", created=group[0].created)


def merge_and_rank(events: list[AnnotationEvent], gap_s: float) -> list[AnnotationEvent]:
    """Merge each tracker's candidates less than ``gap_s`` apart, then rank (module docstring)."""
    gap_ns = round(gap_s * 1e9)
    merged: list[AnnotationEvent] = []
    for _, evs in itertools.groupby(sorted(events, key=lambda e: (e.tracker, e.t_ns, e.id)),
                                    key=lambda e: e.tracker):
        group: list[AnnotationEvent] = []
        for ev in evs:
            if group and ev.t_ns - max(_end(e) for e in group) >= gap_ns:
                merged.append(_merged(group))
                group = []
            group.append(ev)
        if group:
            merged.append(_merged(group))
    return sorted(merged, key=lambda e: (-flagged_frames(e), -e.note.count(";"), e.t_ns, e.id))
