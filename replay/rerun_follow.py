"""The robot-centred top-down map: ``follow/`` entities for a 2D view that follows the robot
(DESIGN 15, "Rerun world").

Everything the ``world/`` tree shows in 3D is logged here once more as 2D archetypes, so that a
``Spatial2DView`` (which draws only 2D archetypes) can show it:

- ``follow/robot`` has a static transform ``VIEW``: base_footprint to the view's pixels-like
  axes, the robot's heading pointing up the screen (a 2D view's y axis points down, so this
  is a mirror: base +x -> view -y, base +y -> view -x). Under it, in base_footprint metres: the
  footprint, the heading arrow, the camera wedge and the scan points.
- ``follow/odom`` has one transform per frame, ``VIEW`` times the inverse of the robot's pose.
  Under it, in odom metres: the truth and the other people, each tracker's estimate, gate and
  tracks, and the paths (one point per frame, shown as trails by the blueprint's visible time
  range). The viewer resolves a transform at the time cursor, also for the older points of a
  trail, so the whole map is drawn around the robot of the current frame.

Per frame this costs one transform, the scan once more in 2D, and a few points.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt
import rerun as rr

from replay.types import Frame, Pose2D

#: base_footprint (x forward, y left) to the 2D view (x right, y down): forward is up.
VIEW = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
ROOT = "follow"
ROBOT = "follow/robot"
ODOM = "follow/odom"
#: The odom-tree paths shown as trails (plus ``follow/odom/path/<t>`` per tracker).
PATHS = ("follow/odom/path/robot", "follow/odom/path/truth", "follow/odom/path/others")

Put = Callable[..., None]


def odom_to_view(pose: Pose2D | None) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """(M, t) with view = M @ odom + t: the robot's base at the origin, heading up.

    Without a pose, odom is taken as base_footprint (as the runner scores such runs).
    """
    if pose is None:
        return VIEW.copy(), np.zeros(3)
    c, s = np.cos(pose.yaw_rad), np.sin(pose.yaw_rad)
    base_from_odom = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    m = VIEW @ base_from_odom
    return m, -m @ np.array([pose.x_m, pose.y_m, 0.0])


def odom_transform(pose: Pose2D | None) -> rr.Transform3D:
    """The per-frame transform of ``follow/odom``."""
    m, t = odom_to_view(pose)
    return rr.Transform3D(translation=t, mat3x3=m)


def log_static(rec: rr.RecordingStream, body_xy: npt.ArrayLike, wedge_xy: npt.ArrayLike,
               *, robot_colour: Any, wedge_colour: Any) -> None:
    """The robot's frame and its static drawings (base_footprint metres)."""
    rec.log(ROBOT, rr.Transform3D(mat3x3=VIEW), static=True)
    rec.log(f"{ROBOT}/body", rr.LineStrips2D([np.asarray(body_xy)[:, :2]], colors=robot_colour,
                                             radii=0.015), static=True)
    rec.log(f"{ROBOT}/heading", rr.Arrows2D(vectors=[[0.4, 0.0]], colors=robot_colour,
                                            radii=0.015), static=True)
    rec.log(f"{ROBOT}/camera_wedge", rr.LineStrips2D([np.asarray(wedge_xy)[:, :2]],
                                                     colors=wedge_colour, radii=0.01),
            static=True)


def styles(trackers: list[tuple[str, Any]], *, robot: Any, truth: Any, others: Any,
           scan: Any) -> list[tuple[str, Any]]:
    """Static colours, sizes and labels of the per-frame ``follow/`` entities."""
    out: list[tuple[str, Any]] = [
        (f"{ROBOT}/scan", rr.Points2D.from_fields(colors=scan, radii=0.02)),
        ("follow/odom/path/robot", rr.Points2D.from_fields(colors=robot, radii=0.02)),
        ("follow/odom/truth/target", rr.Points2D.from_fields(colors=truth, radii=0.12,
                                                             labels="target")),
        ("follow/odom/path/truth", rr.Points2D.from_fields(colors=truth, radii=0.025)),
        ("follow/odom/truth/others", rr.Points2D.from_fields(colors=others, radii=0.12)),
        ("follow/odom/path/others", rr.Points2D.from_fields(colors=others, radii=0.025)),
    ]
    for t, colour in trackers:
        out += [
            (f"follow/odom/{t}/estimate", rr.Points2D.from_fields(colors=colour, radii=0.1,
                                                                  labels=t)),
            (f"follow/odom/path/{t}", rr.Points2D.from_fields(colors=colour, radii=0.03)),
        ]
    return out


def log_frame(put: Put, rec: rr.RecordingStream, frame: Frame,
              scan_base_xy: npt.NDArray[np.float64] | None, *, first: bool) -> None:
    """One frame of the map: the transform, the robot's trail, the scan (base_footprint, None
    to leave it out) and the truth. Without a pose the fixed transform is logged on the first
    frame only."""
    pose = frame.pose
    if pose is not None:
        rec.log(ODOM, odom_transform(pose))
        rec.log("follow/odom/path/robot", rr.Points2D([(pose.x_m, pose.y_m)]))
    elif first:
        rec.log(ODOM, odom_transform(None))
    if scan_base_xy is not None:
        rec.log(f"{ROBOT}/scan", rr.Points2D(scan_base_xy))
    truth = frame.truth
    if truth is None:
        return
    target = (np.zeros((0, 2)) if truth.target_xy_m is None
              else np.array([truth.target_xy_m], dtype=np.float64))
    put(rec, "follow/odom/truth/target", rr.Points2D(target), empty=not len(target))
    if len(target):
        rec.log("follow/odom/path/truth", rr.Points2D(target))
    others = np.asarray(truth.others_xy_m, dtype=np.float64).reshape(-1, 2)
    put(rec, "follow/odom/truth/others", rr.Points2D(others), empty=not len(others))
    if len(others):
        rec.log("follow/odom/path/others", rr.Points2D(others))


def log_estimate(put: Put, rec: rr.RecordingStream, t: str,
                 odom_xy: tuple[float, float] | None) -> None:
    """A tracker's estimate (odom) and one more point of its trail."""
    if odom_xy is None:
        put(rec, f"follow/odom/{t}/estimate", rr.Points2D(np.zeros((0, 2))), empty=True)
        return
    est = np.array([odom_xy], dtype=np.float64)
    put(rec, f"follow/odom/{t}/estimate", rr.Points2D(est))
    rec.log(f"follow/odom/path/{t}", rr.Points2D(est))
