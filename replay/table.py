"""The per-frame table of one tracker: the TrackStep stream flattened to ``<tracker>.parquet``.

The columns are a public interface (DESIGN 11; notes/interfaces.md): other tools and notebooks
read them, so columns may be added but never renamed. The file is streamed in row groups of a
fixed size (memory stays flat) to a temp file that is renamed into place only when complete, and
the same rows always give the same bytes.
"""

from __future__ import annotations

import contextlib
import math
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from replay.atomic import atomic_path
from replay.rig import Rig
from replay.sinks import ScoredStep
from replay.trackers.base import RhoTerms, TrackStep
from replay.types import Frame

NAN = math.nan

#: Column name -> type, in file order: DESIGN 11's columns first, then the extra ones.
COLUMNS: dict[str, pa.DataType] = {
    "frame": pa.int64(),
    "stamp_ns": pa.int64(),
    "state": pa.string(),
    "target_x_m": pa.float64(),
    "target_y_m": pa.float64(),
    "odom_x_m": pa.float64(),
    "odom_y_m": pa.float64(),
    "min_rho": pa.float64(),
    "reinit": pa.bool_(),
    "camera_used": pa.bool_(),
    "truth_x_m": pa.float64(),
    "truth_y_m": pa.float64(),
    "error_m": pa.float64(),
    "frame_class": pa.string(),
    "log_ns": pa.int64(),
    "robot_x_m": pa.float64(),
    "robot_y_m": pa.float64(),
    "robot_yaw_rad": pa.float64(),
    "others_x_m": pa.list_(pa.float64()),
    "others_y_m": pa.list_(pa.float64()),
    "target_row_px": pa.float64(),
    "target_col_px": pa.float64(),
    **{f"n{i}": pa.float64() for i in range(1, 8)},
    "events": pa.string(),
    # CLEAR MOT (replay.clear_mot): the others' ids and the hypotheses in the truth's frame
    "others_id": pa.list_(pa.string()),
    "hyp_id": pa.list_(pa.int64()),
    "hyp_x_m": pa.list_(pa.float64()),
    "hyp_y_m": pa.list_(pa.float64()),
    "hyp_target": pa.list_(pa.bool_()),
    # rho at the truth (best within 0.2 m of it) and at the chosen point, as weighted terms
    # lambda_i * n_i (replay.inspection); NaN for trackers without rho.
    "truth_rho": pa.float64(),
    **{f"truth_n{i}": pa.float64() for i in range(8)},
    "chosen_rho": pa.float64(),
    **{f"chosen_n{i}": pa.float64() for i in range(8)},
    "has_c_p": pa.bool_(),
    "has_c_tau": pa.bool_(),
    # Valid scan returns within TRUTH_VISIBLE_M of the truth (-1 without truth or rig), and
    # whether the truth lies inside the tracker's motion gate (NaN without a gate).
    "truth_returns": pa.int64(),
    "truth_in_gate": pa.float64(),
}
SCHEMA = pa.schema(list(COLUMNS.items()))

#: Radius (m) around the truth within which scan returns count as seeing the person.
TRUTH_VISIBLE_M = 0.4

#: Rows per parquet row group; fixed so that identical runs give identical files.
ROW_GROUP_ROWS = 4096


def _terms_cells(prefix: str, terms: RhoTerms | None) -> dict[str, float]:
    vals = terms.terms if terms is not None else (NAN,) * 8
    out = {f"{prefix}_rho": float(terms.rho) if terms is not None else NAN}
    out.update({f"{prefix}_n{i}": float(v) for i, v in enumerate(vals)})
    return out


def _truth_cells(frame: Frame, step: TrackStep, rig: Rig | None) -> dict[str, Any]:
    """Scan returns near the truth and whether the gate holds it, in the laser frame."""
    from replay.inspection import truth_in_laser

    truth = truth_in_laser(frame, rig) if rig is not None else None
    if truth is None:
        return {"truth_returns": -1, "truth_in_gate": NAN}
    pts = frame.scan.points_xy[frame.scan.valid]
    near = np.hypot(pts[:, 0] - truth[0], pts[:, 1] - truth[1]) <= TRUTH_VISIBLE_M
    inside = NAN
    gate = step.gate
    if gate is not None:
        d = np.asarray(truth) - np.asarray(gate.center_xy_m)
        try:
            inside = float(float(d @ np.linalg.solve(np.asarray(gate.cov), d)) <= gate.chi2)
        except np.linalg.LinAlgError:
            inside = NAN
    return {"truth_returns": int(near.sum()), "truth_in_gate": inside}


def row(frame: Frame, scored: ScoredStep, rig: Rig | None = None) -> dict[str, Any]:
    """One table row for ``frame`` and one tracker's scored step (``rig`` for truth cells)."""
    step = scored.step
    tx, ty = step.target_xy_m if step.target_xy_m is not None else (NAN, NAN)
    ox, oy = scored.odom_xy_m if scored.odom_xy_m is not None else (NAN, NAN)
    pr, pc = step.target_px if step.target_px is not None else (NAN, NAN)
    truth = frame.truth
    gx, gy = (truth.target_xy_m if truth is not None and truth.target_xy_m is not None
              else (NAN, NAN))
    others = (np.asarray(truth.others_xy_m, dtype=np.float64).reshape(-1, 2)
              if truth is not None else np.zeros((0, 2)))
    pose = frame.pose
    feats = step.chosen.as_tuple() if step.chosen is not None else (NAN,) * 7
    out: dict[str, Any] = {
        "frame": int(frame.index),
        "stamp_ns": int(frame.stamp_ns),
        "state": str(step.state),
        "target_x_m": float(tx),
        "target_y_m": float(ty),
        "odom_x_m": float(ox),
        "odom_y_m": float(oy),
        "min_rho": float(step.min_rho),
        "reinit": bool(step.reinit),
        "camera_used": bool(step.camera_used),
        "truth_x_m": float(gx),
        "truth_y_m": float(gy),
        "error_m": float(scored.error_m),
        "frame_class": str(scored.frame_class),
        "log_ns": int(frame.log_ns),
        "robot_x_m": pose.x_m if pose is not None else NAN,
        "robot_y_m": pose.y_m if pose is not None else NAN,
        "robot_yaw_rad": pose.yaw_rad if pose is not None else NAN,
        "others_x_m": [float(v) for v in others[:, 0]],
        "others_y_m": [float(v) for v in others[:, 1]],
        "target_row_px": float(pr),
        "target_col_px": float(pc),
        "events": ",".join(str(e) for e in step.events),
    }
    for i, v in enumerate(feats, start=1):
        out[f"n{i}"] = float(v)
    out["others_id"] = list(truth.others_ids) if truth is not None else []
    for name, k in (("hyp_id", 0), ("hyp_x_m", 1), ("hyp_y_m", 2), ("hyp_target", 3)):
        out[name] = [h[k] for h in scored.hyps]
    out.update(_terms_cells("truth", step.truth_terms))
    out.update(_terms_cells("chosen", step.chosen_terms))
    out["has_c_p"] = step.c_p is not None
    out["has_c_tau"] = step.c_tau is not None
    out.update(_truth_cells(frame, step, rig))
    return out


class TableWriter:
    """Streams rows into ``path`` (a context manager); the file appears only on a clean exit."""

    def __init__(self, path: Path, metadata: dict[bytes, bytes] | None = None,
                 rig: Rig | None = None) -> None:
        self.path = Path(path)
        self.schema = SCHEMA.with_metadata(metadata) if metadata else SCHEMA
        self.rig = rig
        self.rows = 0
        self._buffer: dict[str, list[Any]] = {name: [] for name in COLUMNS}
        self._stack = contextlib.ExitStack()
        self._writer: pq.ParquetWriter | None = None

    def __enter__(self) -> TableWriter:
        tmp = self._stack.enter_context(atomic_path(self.path, suffix=".parquet.tmp"))
        self._writer = pq.ParquetWriter(tmp, self.schema, compression="zstd")
        self._stack.callback(self._writer.close)
        return self

    def add(self, frame: Frame, scored: ScoredStep) -> None:
        for name, value in row(frame, scored, self.rig).items():
            self._buffer[name].append(value)
        self.rows += 1
        if len(self._buffer["frame"]) >= ROW_GROUP_ROWS:
            self._flush()

    def _flush(self) -> None:
        if self._writer is None or not self._buffer["frame"]:
            return
        arrays = [pa.array(self._buffer[name], type=tp) for name, tp in COLUMNS.items()]
        self._writer.write_table(pa.Table.from_arrays(arrays, schema=self.schema),
                                 row_group_size=ROW_GROUP_ROWS)
        for values in self._buffer.values():
            values.clear()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is None:
            self._flush()
        self._stack.__exit__(exc_type, exc, tb)

