"""Report rows for runs scored without odometry (mu_basis time) and for CLEAR MOT, per group."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

#: Rows placed after the path length L (mu's basis, and l/L as times).
FIELD_ROWS = ("mu basis", "Average scored time until the run ended l, s",
              "Average scored time L, s")
#: CLEAR MOT rows, at the end of the table; the group's summed counts (replay.clear_mot).
MOT_ROWS = ("MOTA", "MOTP, m", "Misses (total)", "False positives, MOT (total)",
            "Identity switches (total)", "Ground-truth objects (total)")


def _mean(values: Sequence[Any]) -> float | None:
    arr = np.asarray([v for v in values if v is not None], dtype=float)
    arr = arr[np.isfinite(arr)]
    return float(arr.mean()) if arr.size else None


def _fmt(v: Any, fmt: str) -> str:
    return "-" if v is None else fmt.format(v)


def put_field_rows(put: Callable[[str, str, str], None], col: str, agg: Mapping[str, Any],
                   rows: Sequence[Mapping[str, Any]]) -> None:
    """Fill FIELD_ROWS and MOT_ROWS of one column from its group aggregate and scored runs."""
    basis = agg.get("mu_basis") or "distance"
    put(FIELD_ROWS[0], col, basis)
    if basis == "time":
        put(FIELD_ROWS[1], col, _fmt(_mean([r.get("l_s") for r in rows]), "{:.1f}"))
        put(FIELD_ROWS[2], col, _fmt(_mean([r.get("L_s") for r in rows]), "{:.1f}"))
    mot = agg.get("clear_mot") or {}
    if not mot.get("objects"):
        return
    put(MOT_ROWS[0], col, _fmt(mot.get("mota"), "{:.3f}"))
    put(MOT_ROWS[1], col, _fmt(mot.get("motp"), "{:.3f}"))
    for label, key in zip(MOT_ROWS[2:], ("misses", "false_positives", "id_switches", "objects"),
                          strict=True):
        put(label, col, _fmt(mot.get(key), "{:d}"))
