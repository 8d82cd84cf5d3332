"""Lines that show how a run was scored: mu's basis (distance or time) and CLEAR MOT."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any


def _num(v: Any, fmt: str) -> str:
    return "-" if v is None else fmt.format(float(v))


def lengths(paper: Mapping[str, Any]) -> str:
    """``l/L 12.3/38.0 m`` on the distance basis, ``l/L 40.1/76.0 s (time)`` without odometry."""
    if paper.get("mu_basis") == "time":
        return (f"l/L {_num(paper.get('l_s'), '{:.1f}')}/{_num(paper.get('L_s'), '{:.1f}')} s "
                "(mu_basis time: no odometry)")
    return f"l/L {_num(paper.get('l_m'), '{:.1f}')}/{_num(paper.get('L_m'), '{:.1f}')} m"


def mot_line(mot: Mapping[str, Any] | None) -> str | None:
    """``CLEAR MOT: MOTA 0.97, MOTP 0.20 m, ...``, or None when there was nothing to match."""
    if not mot or mot.get("objects") is None:
        return None
    who = "target and others" if mot.get("others") else "target"
    return (f"CLEAR MOT ({who}, {mot.get('radius_m', 0.75):g} m): "
            f"MOTA {_num(mot.get('mota'), '{:.3f}')}, MOTP {_num(mot.get('motp'), '{:.2f}')} m, "
            f"misses {mot.get('misses')}, false positives {mot.get('false_positives')}, "
            f"id switches {mot.get('id_switches')} ({mot.get('objects')} objects)")
