"""Synthetic per-frame tables and run folders (the runner's output layout, DESIGN 11) for tests.

The target walks along odom +x at ``speed_mps`` from x = 1, the robot follows 1 m behind, and the
tracker's estimate sits ``offset_m`` beside the target, except on the rows named in ``lost``
(no estimate) and ``fp`` (an estimate 2 m off the target). 10 Hz by default.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

NS = 1_000_000_000
T0_NS = 1_700_000_000 * NS


def make_table(n: int = 100, *, dt_s: float = 0.1, speed_mps: float = 0.5, offset_m: float = 0.1,
               lost: Iterable[int] = (), fp: Iterable[int] = (), truth: bool = True,
               t0_ns: int = T0_NS, others: Mapping[int, tuple[float, float]] | None = None,
               rho: Mapping[int, float] | None = None) -> pd.DataFrame:
    """A per-frame table with every column of interfaces.md."""
    i = np.arange(n)
    stamp = t0_ns + np.round(i * dt_s * NS).astype(np.int64)
    tx = 1.0 + speed_mps * dt_s * i
    ty = np.zeros(n)
    rx, ry = tx - 1.0, np.zeros(n)
    ex, ey = tx.copy(), ty + offset_m
    lost_i, fp_i = list(lost), list(fp)
    ex[lost_i] = np.nan
    ey[lost_i] = np.nan
    ey[fp_i] = 2.0
    state = np.where(np.isnan(ex), "lost", "tracking").astype(object)
    state[:1] = "init"
    err = np.hypot(ex - tx, ey - ty) if truth else np.full(n, np.nan)
    cls = np.where(np.isnan(ex), "lost", np.where(err > 0.75, "false_positive", "correct"))
    if not truth:
        cls = np.full(n, "unscored")
    others = others or {}
    min_rho = np.full(n, 0.2)
    for k, v in (rho or {}).items():
        min_rho[k] = v
    df = pd.DataFrame({
        "frame": i.astype(np.int64), "stamp_ns": stamp, "state": state.astype(str),
        "target_x_m": ex - rx, "target_y_m": ey - ry, "odom_x_m": ex, "odom_y_m": ey,
        "min_rho": min_rho, "reinit": np.zeros(n, bool), "camera_used": np.ones(n, bool),
        "truth_x_m": tx if truth else np.full(n, np.nan),
        "truth_y_m": ty if truth else np.full(n, np.nan),
        "error_m": err, "frame_class": cls.astype(str), "log_ns": stamp,
        "robot_x_m": rx, "robot_y_m": ry, "robot_yaw_rad": np.zeros(n),
        "others_x_m": [[others[k][0]] if k in others else [] for k in range(n)],
        "others_y_m": [[others[k][1]] if k in others else [] for k in range(n)],
        "target_row_px": np.full(n, 60.0), "target_col_px": np.full(n, 70.0),
        **{f"n{j}": np.full(n, 0.5) for j in range(1, 8)},
        "events": [""] * n,
    })
    df.loc[np.isnan(ex), ["target_row_px", "target_col_px"]] = np.nan
    return df


def write_run(runs_root: Path, name: str, tables: Mapping[str, pd.DataFrame], *,
              recording: Path | None = None, scenario: Mapping[str, Any] | None = None) -> Path:
    """Write ``runs_root/name/<tracker>.parquet`` and a summary.json like the runner's."""
    out = runs_root / name
    out.mkdir(parents=True, exist_ok=True)
    for tracker, df in tables.items():
        df.to_parquet(out / f"{tracker}.parquet", index=False)
    first = next(iter(tables.values()))
    rec: dict[str, Any] = {
        "path": str(recording) if recording else f"/nonexistent/{name}.mcap", "sha256": None,
        "format": "ros2-mcap", "frames": len(first),
        "duration_s": float(first["stamp_ns"].iloc[-1] - first["stamp_ns"].iloc[0]) / NS,
        "start_ns": int(first["stamp_ns"].iloc[0]),
    }
    if scenario is not None:
        rec["scenario"] = dict(scenario)
    summary = {"recording": rec, "trackers": {t: {"paper": {}, "continuous": {}, "config": {}}
                                              for t in tables},
               "manifest": {"replay_version": "0", "dependencies": {}, "seed": 0, "created": ""}}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return out
