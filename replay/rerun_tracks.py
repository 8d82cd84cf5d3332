"""Rerun entities for trackers that know a motion gate, person tracks and why each candidate was
refused (DESIGN 15: ``world/<t>/gate``, ``world/<t>/tracks``; issue 10).

Any tracker whose TrackStep carries ``gate``, ``tracks`` or ``candidates_why`` gets them, on the
same tree as alg1 under its own name:

- ``world/<t>/gate``: the predicted target and its chi-square ellipse in odom, labelled with the
  state (tracking / occluded / lost); ``lrf/<t>/gate`` the same in LRF_img pixels.
- ``world/<t>/tracks`` and ``lrf/<t>/tracks``: every person track with its id, the target
  marked.
- ``follow/odom/<t>/gate`` and ``follow/odom/<t>/tracks``: the same in 2D for the
  robot-centred map (replay.rerun_follow).
- ``lrf/<t>/why``: every candidate coloured by its reason (accepted, gate, other_track, rho,
  appearance); hover a point for its reason.

Laser-frame values go to odom through the rig and the frame's pose (without a pose, odom is
taken as base_footprint, as the runner scores them).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import rerun as rr

from replay.config import LrfImageConfig
from replay.lrf_image import laser_to_px
from replay.rig import Rig
from replay.trackers.base import Gate, PersonTrack, Rejection, TrackStep
from replay.types import Frame

#: Colour of each candidate's reason, and of the tracks and the gate.
REASON_COLOURS: dict[Rejection, tuple[int, int, int]] = {
    Rejection.ACCEPTED: (40, 220, 90),
    Rejection.GATE: (120, 120, 120),
    Rejection.OTHER_TRACK: (80, 160, 255),
    Rejection.RHO: (240, 150, 40),
    Rejection.APPEARANCE: (230, 50, 200),
    Rejection.NO_PERSON: (200, 200, 60),
}
TARGET_COLOUR = (255, 80, 60)
OTHER_COLOUR = (90, 170, 255)
GATE_COLOUR = (255, 220, 0)
#: Points on a gate ellipse.
ELLIPSE_POINTS = 48

Put = Callable[..., None]


def ellipse(gate: Gate, n: int = ELLIPSE_POINTS) -> npt.NDArray[np.float64]:
    """(n + 1, 2) closed outline of {p : (p - c)^T cov^-1 (p - c) = chi2} in laser metres."""
    vals, vecs = np.linalg.eigh(np.asarray(gate.cov, dtype=np.float64))
    a = np.linspace(0.0, 2.0 * np.pi, n + 1)
    unit = np.stack([np.cos(a), np.sin(a)], axis=1)
    radii = np.sqrt(np.maximum(vals, 0.0) * gate.chi2)
    return np.asarray(gate.center_xy_m) + (unit * radii) @ vecs.T


def to_odom(rig: Rig, frame: Frame, xy_laser: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """(N, 2) laser-frame points as (N, 3) odom points on the floor."""
    base = rig.laser_to_base(np.asarray(xy_laser, dtype=np.float64).reshape(-1, 2))[:, :2]
    odom = frame.pose.to_odom(base) if frame.pose is not None else base
    return np.column_stack([odom, np.zeros(len(odom))])


def _px(xy_laser: npt.ArrayLike, lrf: LrfImageConfig) -> npt.NDArray[np.float64]:
    """Laser metres as LRF_img (x = col, y = row) positions."""
    return laser_to_px(np.asarray(xy_laser, dtype=np.float64).reshape(-1, 2), lrf)[:, ::-1]


def _track_style(tracks: Sequence[PersonTrack]) -> dict[str, Any]:
    labels = [f"#{t.track_id} target" if t.is_target else f"#{t.track_id}" for t in tracks]
    colours = [TARGET_COLOUR if t.is_target else OTHER_COLOUR for t in tracks]
    return {"labels": labels, "colors": colours}


class TrackLayer:
    """Logs the gate, person tracks and reasons of every step that has them.

    A tracker whose steps never carried any (alg1, mil) gets no entities at all.
    """

    def __init__(self) -> None:
        self._shown: set[str] = set()

    def log(self, put: Put, rec: rr.RecordingStream, t: str, frame: Frame, step: TrackStep,
            rig: Rig, lrf: LrfImageConfig) -> None:
        """``put(rec, path, archetype, empty=...)`` logs (the sink's ``_put``: an empty batch on
        an entity that is already empty is skipped)."""
        if step.gate is not None or step.tracks or step.candidates_why:
            self._shown.add(t)
        elif t not in self._shown:
            return
        _log_gate(put, rec, t, frame, step, rig, lrf)
        _log_people(put, rec, t, frame, step, rig, lrf)


def _log_gate(put: Put, rec: rr.RecordingStream, t: str, frame: Frame, step: TrackStep, rig: Rig,
              lrf: LrfImageConfig) -> None:
    gate = step.gate
    if gate is None:
        for root in ("world", "follow/odom", "lrf"):
            put(rec, f"{root}/{t}/gate", rr.Clear(recursive=True), empty=True)
        return
    outline = ellipse(gate)
    label = f"{t} gate: {step.state} (chi2 {gate.chi2:.2f})"
    odom, centre = to_odom(rig, frame, outline), to_odom(rig, frame, [gate.center_xy_m])
    put(rec, f"world/{t}/gate", rr.LineStrips3D([odom], colors=GATE_COLOUR, labels=label,
                                             radii=0.01))
    put(rec, f"world/{t}/gate/prediction", rr.Points3D(
        centre, colors=GATE_COLOUR, radii=0.05, labels=f"{t} prediction ({step.state})"))
    # The robot-centred map (replay.rerun_follow) draws the same in 2D, labels on hover only.
    put(rec, f"follow/odom/{t}/gate", rr.LineStrips2D([odom[:, :2]], colors=GATE_COLOUR,
                                                    labels=label, show_labels=False, radii=0.015))
    put(rec, f"follow/odom/{t}/gate/prediction", rr.Points2D(
        centre[:, :2], colors=GATE_COLOUR, radii=0.05, labels=f"{t} prediction ({step.state})",
        show_labels=False))
    put(rec, f"lrf/{t}/gate", rr.LineStrips2D([_px(outline, lrf)], colors=GATE_COLOUR,
                                              labels=label))


def _log_people(put: Put, rec: rr.RecordingStream, t: str, frame: Frame, step: TrackStep, rig: Rig,
                lrf: LrfImageConfig) -> None:
    tracks = step.tracks
    if tracks:
        xy = [tr.xy_m for tr in tracks]
        style = _track_style(tracks)
        odom = to_odom(rig, frame, xy)
        put(rec, f"world/{t}/tracks", rr.Points3D(odom, radii=0.08, **style))
        put(rec, f"follow/odom/{t}/tracks", rr.Points2D(odom[:, :2], radii=0.08, **style))
        put(rec, f"lrf/{t}/tracks", rr.Points2D(_px(xy, lrf), radii=5.0, **style))
    else:
        put(rec, f"world/{t}/tracks", rr.Points3D(np.zeros((0, 3))), empty=True)
        put(rec, f"follow/odom/{t}/tracks", rr.Points2D(np.zeros((0, 2))), empty=True)
        put(rec, f"lrf/{t}/tracks", rr.Points2D(np.zeros((0, 2))), empty=True)
    why = step.candidates_why
    if why and len(why) == len(step.candidates_px):
        labels = [f"{w} (rho {r:.1f})" for w, r in zip(why, step.candidates_rho, strict=True)]
        put(rec, f"lrf/{t}/why", rr.Points2D(step.candidates_px[:, ::-1], radii=1.5,
                                         colors=[REASON_COLOURS[w] for w in why],
                                         labels=labels, show_labels=False))
    else:
        put(rec, f"lrf/{t}/why", rr.Points2D(np.zeros((0, 2))), empty=True)
