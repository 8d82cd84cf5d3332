"""Truth from elsewhere: import a CSV/JSON of positions into the sidecar, export the sidecar as CSV.

Input (``replay annotate import``): rows of ``stamp, x, y[, id][, frame]``.

* CSV with a header row; the columns may be called ``stamp``/``t``/``time``/``stamp_ns``/
  ``t_ns``/``t_s``, ``x``/``x_m``, ``y``/``y_m``, ``id``/``track_id``/``person``, ``frame``/
  ``frame_id``. A ``record`` column (as ``annotate export`` writes) keeps only its ``truth`` rows.
* JSON: a list of such objects, or an object with a ``points`` list.
* **Stamps**: integer nanoseconds (above 1e15), ROS time in seconds (above 1e8), or seconds from
  the recording's first message (anything smaller), told apart by size per file (the largest
  stamp decides). A column named ``*_ns`` is always nanoseconds, ``t_s`` always seconds from the
  start.
* **Frame**: the row's, else ``--frame``, else the scan's frame (as for truth messages).

The truth is stored in the sidecar under ``truth`` (schema ``replay.annotations/1``)::

    "truth": {"source": "people.csv", "imported": "2026-...", "stamps": "seconds from start",
              "points": [{"t_ns": 1700000000100000000, "x_m": 1.4, "y_m": 0.1, "id": "7",
                          "frame": ""}, ...]}

Imported truth replaces the truth topics of the recording (unless ``--topic truth_target`` is
given) in frames, ``replay info`` and scoring; the target id follows the same rules (replay.truth).
Export (``replay annotate export``) writes one CSV of the whole sidecar: ``record`` is ``event``
or ``truth``; times are absolute nanoseconds.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from replay.errors import AnnotationError

STAMP_NAMES = ("stamp", "t", "time", "stamp_ns", "t_ns", "t_s", "timestamp")
X_NAMES = ("x", "x_m")
Y_NAMES = ("y", "y_m")
ID_NAMES = ("id", "track_id", "person", "person_id", "object_id")
FRAME_NAMES = ("frame", "frame_id")
NS_ABOVE = 1e15
ROS_S_ABOVE = 1e8
EXPORT_COLUMNS = ("record", "id", "tracker", "kind", "t_ns", "t_end_ns", "x_m", "y_m",
                  "person", "frame", "source", "note")


def _pick(row: Mapping[str, Any], names: Sequence[str]) -> tuple[str | None, Any]:
    for n in names:
        if n in row and row[n] not in (None, ""):
            return n, row[n]
    return None, None


def read_rows(path: Path) -> list[dict[str, Any]]:
    """The rows of a CSV or JSON file (keys lower-cased); AnnotationError naming the file."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as err:
        raise AnnotationError("no such file", path=path) from err
    except (OSError, UnicodeDecodeError) as err:
        raise AnnotationError(f"cannot read ({err})", path=path) from err
    if path.suffix.lower() == ".json" or text.lstrip().startswith(("[", "{")):
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as err:
            raise AnnotationError(f"not valid JSON ({err})", path=path) from err
        items = doc.get("points") if isinstance(doc, dict) else doc
        if not isinstance(items, list) or not all(isinstance(r, dict) for r in items):
            raise AnnotationError("expected a list of objects (or {\"points\": [...]})", path=path)
        rows = [{str(k).strip().lower(): v for k, v in r.items()} for r in items]
    else:
        reader = csv.DictReader(io.StringIO(text))
        if not reader.fieldnames:
            raise AnnotationError("empty CSV (no header row)", path=path)
        rows = [{str(k).strip().lower(): v for k, v in r.items() if k is not None}
                for r in reader]
    if rows and "record" in rows[0]:
        rows = [r for r in rows if str(r.get("record", "")).strip() in ("truth", "")]
    return rows


def points_from_rows(rows: Sequence[Mapping[str, Any]], start_ns: int, *, frame: str = "",
                     path: Path | None = None) -> tuple[list[dict[str, Any]], str]:
    """Rows -> sidecar points (absolute ns) and how the stamps were read."""
    parsed: list[tuple[str, Any, float, float, str | None, str]] = []
    for k, r in enumerate(rows):
        where = f"row {k + 1}"
        sname, stamp = _pick(r, STAMP_NAMES)
        _, x = _pick(r, X_NAMES)
        _, y = _pick(r, Y_NAMES)
        if sname is None or x is None or y is None:
            raise AnnotationError(f"{where}: needs a stamp, x and y (columns "
                                  f"{', '.join(STAMP_NAMES)}; x; y)", path=path)
        try:
            t, xf, yf = float(stamp), float(x), float(y)
        except (TypeError, ValueError) as err:
            raise AnnotationError(f"{where}: stamp, x and y must be numbers", path=path) from err
        if not all(math.isfinite(v) for v in (t, xf, yf)):
            raise AnnotationError(f"{where}: stamp, x and y must be finite", path=path)
        _, ident = _pick(r, ID_NAMES)
        if isinstance(ident, float) and ident.is_integer():
            ident = int(ident)
        _, fr = _pick(r, FRAME_NAMES)
        parsed.append((sname, stamp, xf, yf, None if ident is None else str(ident).strip(),
                       str(fr).strip().lstrip("/") if fr is not None else frame))
    if not parsed:
        raise AnnotationError("no truth rows", path=path)
    names = {p[0] for p in parsed}
    biggest = max(abs(float(p[1])) for p in parsed)
    if any(n.endswith("_ns") for n in names) or biggest > NS_ABOVE:
        how = "nanoseconds"
    elif names == {"t_s"} or biggest <= ROS_S_ABOVE:
        how = "seconds from the start"
    else:
        how = "ROS time in seconds"
    points = [{"t_ns": _to_ns(t, how, start_ns), "x_m": x, "y_m": y, "id": ident, "frame": fr}
              for _, t, x, y, ident, fr in parsed]
    points.sort(key=lambda p: (p["t_ns"], str(p["id"])))
    return points, how


def _to_ns(stamp: Any, how: str, start_ns: int) -> int:
    """A stamp as absolute integer ns; nanoseconds keep every digit (no float on the way)."""
    text = str(stamp).strip()
    if how == "nanoseconds":
        return int(text) if text.lstrip("-").isdigit() else round(float(text))
    from decimal import Decimal

    ns = round(Decimal(text) * 1_000_000_000)  # ROS seconds have more digits than a float
    return int(ns) + (start_ns if how == "seconds from the start" else 0)


def check_truth(truth: Any) -> None:
    """Validate the sidecar's ``truth`` block (AnnotationError without a path)."""
    if not isinstance(truth, Mapping) or not isinstance(truth.get("points"), list):
        raise AnnotationError("'truth' must be an object with a 'points' list")
    for k, p in enumerate(truth["points"]):
        ok = (isinstance(p, Mapping) and isinstance(p.get("t_ns"), int)
              and not isinstance(p.get("t_ns"), bool)
              and all(isinstance(p.get(c), int | float) and not isinstance(p.get(c), bool)
                      for c in ("x_m", "y_m"))
              and (p.get("id") is None or isinstance(p.get("id"), str))
              and isinstance(p.get("frame", ""), str))
        if not ok:
            raise AnnotationError(f"truth.points[{k}]: needs integer t_ns, numbers x_m and y_m, "
                                  "a string or null id and a string frame")


def import_truth(recording: Path, file: Path, *, frame: str = "", force: bool = False
                 ) -> dict[str, Any]:
    """Write the truth of ``file`` into ``recording``'s sidecar; returns what was imported."""
    from replay.annotations import now_iso, set_truth
    from replay.sources import source_for

    rows = read_rows(Path(file))
    with source_for(Path(recording)) as src:
        start_ns = int(src.start_ns)
    points, how = points_from_rows(rows, start_ns, frame=frame, path=Path(file))
    truth = {"source": Path(file).name, "imported": now_iso(), "stamps": how, "points": points}
    set_truth(Path(recording), truth, force=force)
    ids = sorted({str(p["id"]) for p in points if p["id"] is not None})
    return {"points": len(points), "ids": ids, "stamps": how,
            "from_s": (points[0]["t_ns"] - start_ns) / 1e9,
            "to_s": (points[-1]["t_ns"] - start_ns) / 1e9}


def sidecar_points(recording: Path) -> list[dict[str, Any]] | None:
    """The imported truth points of ``recording``, or None when its sidecar has none."""
    from replay.annotations import read_sidecar

    side = read_sidecar(Path(recording))
    if side is None or side.truth is None:
        return None
    return list(side.truth["points"])


def export_csv(recording: Path) -> str:
    """The sidecar of ``recording`` as CSV text (events and truth points)."""
    from replay.annotations import read_sidecar, sidecar_path

    side = read_sidecar(Path(recording))
    if side is None:
        raise AnnotationError("no annotation file", path=sidecar_path(Path(recording)))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=EXPORT_COLUMNS, lineterminator="\n")
    w.writeheader()
    for e in sorted(side.events, key=lambda e: (e.t_ns, e.id)):
        w.writerow({"record": "event", "id": e.id, "tracker": e.tracker, "kind": str(e.kind),
                    "t_ns": e.t_ns, "t_end_ns": "" if e.t_end_ns is None else e.t_end_ns,
                    "source": e.source, "note": e.note})
    for p in (side.truth or {}).get("points", []):
        w.writerow({"record": "truth", "t_ns": p["t_ns"], "x_m": repr(float(p["x_m"])),
                    "y_m": repr(float(p["y_m"])), "person": "" if p.get("id") is None
                    else p["id"], "frame": p.get("frame", "")})
    return buf.getvalue()
