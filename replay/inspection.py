"""rho at the truth, at the chosen point and at the runners-up, attached to each TrackStep.

The runner calls :func:`inspect_step` in the tracker's own process right after ``step`` on the
same frame (replay.stepping), so the tracker's last inputs are still the frame's. A tracker never
sees truth in ``step``; only trackers implementing ``Probing`` are asked, through ``probe`` (or a
vectorised ``probe_many`` when they have one).

Choices:
- The truth is the ground point under the pelvis, but rho is sharp around the leg contour: a
  patch centred between the legs scores much worse than one on the contour a few cm away. So
  ``truth_terms`` is the lowest rho among the truth and a fixed sunflower of points within
  ``TRUTH_RADIUS_M`` around it (the truth first, so it wins ties). This is "the best the objective
  could have said about the person".
- ``chosen_terms`` is probed at the chosen point when the tracker did not fill it: the estimate,
  or the centre of ``lrf_box`` (the rejected argmin while searching).
- The two runners-up are the best-rho candidates at least ``RUNNER_UP_GAP_M`` from the chosen
  point and from each other (neighbouring pixels of the chosen one are not alternatives).
- Pixels become metres through the tracker config's ``lrf`` geometry; a tracker without one gets
  no runners-up and no lrf_box probe.

This module is imported by the worker processes: numpy and replay's light modules only.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import numpy.typing as npt

from replay.rig import Rig
from replay.trackers.base import Probing, RhoTerms, TrackStep
from replay.types import Frame

#: Radius (m) around the truth in which the best rho counts as rho at the truth.
TRUTH_RADIUS_M = 0.2
#: Points of the sunflower around the truth (the truth itself comes on top).
TRUTH_POINTS = 32
#: Minimum distance (m) of a runner-up from the chosen point and from the other runner-up.
RUNNER_UP_GAP_M = 0.15
RUNNERS_UP = 2

FloatArray = npt.NDArray[np.float64]


def truth_in_laser(frame: Frame, rig: Rig) -> tuple[float, float] | None:
    """The target truth in laser-frame metres (odom taken as base_footprint without a pose)."""
    truth = frame.truth
    if truth is None or truth.target_xy_m is None:
        return None
    xy = np.asarray([truth.target_xy_m], dtype=np.float64)
    if not np.all(np.isfinite(xy)):
        return None
    base = frame.pose.from_odom(xy) if frame.pose is not None else xy
    laser = rig.base_to_laser(np.column_stack([base, np.zeros(1)]))[0]
    return (float(laser[0]), float(laser[1]))


def near_points(xy: tuple[float, float], radius_m: float = TRUTH_RADIUS_M,
                k: int = TRUTH_POINTS) -> FloatArray:
    """``xy`` then k sunflower points within ``radius_m`` of it, as (k + 1, 2)."""
    if radius_m <= 0 or k <= 0:
        return np.asarray([xy], dtype=np.float64)
    i = np.arange(1, k + 1, dtype=np.float64)
    r = radius_m * np.sqrt((i - 0.5) / k)
    a = i * math.pi * (3.0 - math.sqrt(5.0))
    ring = np.column_stack([xy[0] + r * np.cos(a), xy[1] + r * np.sin(a)])
    return np.vstack([np.asarray([xy], dtype=np.float64), ring])


def _probe_points(tracker: Any, frame: Frame, pts: FloatArray) -> list[RhoTerms | None]:
    many = getattr(tracker, "probe_many", None)
    if many is not None:
        return list(many(frame, pts))
    return [tracker.probe(frame, (float(x), float(y))) for x, y in pts]


def _best(terms: list[RhoTerms | None]) -> RhoTerms | None:
    found = [t for t in terms if t is not None and math.isfinite(t.rho)]
    return min(found, key=lambda t: t.rho) if found else None


def _px_to_m(px: npt.ArrayLike, lrf: Any) -> FloatArray:
    from replay.lrf_image import px_to_laser

    return px_to_laser(px, lrf)


def chosen_point(step: TrackStep, lrf: Any) -> tuple[float, float] | None:
    """The point the step chose: its estimate, else the centre of its LRF box (needs ``lrf``)."""
    if step.target_xy_m is not None:
        return step.target_xy_m
    box = step.lrf_box
    if box is None or lrf is None:
        return None
    xy = _px_to_m([(box.y + box.h // 2, box.x + box.w // 2)], lrf)[0]
    return (float(xy[0]), float(xy[1]))


def runner_up_points(step: TrackStep, chosen: tuple[float, float] | None, lrf: Any,
                     gap_m: float = RUNNER_UP_GAP_M, n: int = RUNNERS_UP) -> FloatArray:
    """Up to ``n`` best-rho candidates, each ``gap_m`` from the chosen point and each other."""
    rho = np.asarray(step.candidates_rho, dtype=np.float64)
    if lrf is None or len(rho) == 0 or len(rho) != len(step.candidates_px):
        return np.zeros((0, 2))
    xy = _px_to_m(step.candidates_px, lrf)
    taken: list[FloatArray] = [] if chosen is None else [np.asarray(chosen, dtype=np.float64)]
    out: list[FloatArray] = []
    for i in np.argsort(rho, kind="stable"):
        if not math.isfinite(rho[i]):
            break
        if all(math.hypot(*(xy[i] - p)) >= gap_m for p in taken):
            out.append(xy[i])
            taken.append(xy[i])
            if len(out) == n:
                break
    return np.asarray(out, dtype=np.float64).reshape(-1, 2)


def inspect_step(tracker: Any, frame: Frame, step: TrackStep, rig: Rig,
                 config: Any) -> TrackStep:
    """``step`` with truth, chosen and runner-up rho terms, for a ``Probing`` tracker.

    One probe call covers every point. Trackers that cannot probe get ``step`` back unchanged.
    """
    if not isinstance(tracker, Probing):
        return step
    lrf = getattr(config, "lrf", None)
    truth = truth_in_laser(frame, rig)
    best = chosen_point(step, lrf)
    chosen = best if step.chosen_terms is None else None
    ups = runner_up_points(step, best, lrf)
    parts: list[FloatArray] = []
    if truth is not None:
        parts.append(near_points(truth, TRUTH_RADIUS_M, TRUTH_POINTS))
    if chosen is not None:
        parts.append(np.asarray([chosen], dtype=np.float64))
    parts.append(ups)
    pts = np.vstack(parts) if parts else np.zeros((0, 2))
    if len(pts) == 0:
        return step
    terms = _probe_points(tracker, frame, pts)
    n_truth = len(parts[0]) if truth is not None else 0
    changes: dict[str, Any] = {}
    if truth is not None:
        changes["truth_terms"] = _best(terms[:n_truth])
    if chosen is not None:
        changes["chosen_terms"] = terms[n_truth]
    rest = terms[n_truth + (chosen is not None):]
    changes["runner_up_terms"] = tuple(t for t in rest if t is not None)
    return dataclasses.replace(step, **changes)
