"""Rerun logging of what the ``legs`` tracker saw, under ``lrf/<t>/...`` on LRF_img's pixels.

Called by the Rerun sink for every step; it logs only for :class:`LegsStep` steps:

| path | what |
|---|---|
| ``lrf/<t>/clusters`` | every kept cluster's returns, coloured by P(leg) (blue 0 .. red 1) |
| ``lrf/<t>/leg_tracks`` | leg tracks (``L<id>``, confidence), ``.../velocity`` arrows (1 s) |
| ``lrf/<t>/people`` | person tracks (``P<id>``, the target starred), ``.../velocity`` arrows |
| ``lrf/<t>/grid`` | the occupancy grid warped onto LRF_img (PNG, when the step carries one): |
|  | orange occupied, cyan free |

The grid lives in odom; it is warped into the laser's pixels with the frame's pose, so it lines
up with LRF_img. Clusters, tracks and the grid are drawn over LRF_img (draw order).
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
import rerun as rr

from replay.config import LrfImageConfig
from replay.lrf_image import laser_to_px
from replay.rig import Rig
from replay.sinks import RunMeta
from replay.trackers.base import TrackStep
from replay.types import Frame

TARGET_COLOUR = (255, 40, 40)
PERSON_COLOUR = (255, 220, 0)
LEG_COLOUR = (0, 220, 255)
OCCUPIED_RGB = (255, 140, 0)
FREE_RGB = (0, 170, 255)


def p_colours(p: npt.NDArray[np.float64]) -> npt.NDArray[np.uint8]:
    """P(leg) 0 .. 1 as blue .. red."""
    q = np.clip(np.asarray(p, dtype=np.float64), 0.0, 1.0)[:, None]
    blue, red = np.array([40.0, 90.0, 240.0]), np.array([240.0, 40.0, 40.0])
    return np.asarray(np.round(blue + q * (red - blue)), dtype=np.uint8)


def grid_on_lrf(step: Any, frame: Frame, rig: Rig, cfg: LrfImageConfig) -> npt.NDArray[np.uint8]:
    """The step's occupancy grid warped into LRF_img pixels as an RGBA overlay."""
    res_l, half = cfg.side_m / cfg.n, cfg.n / 2.0
    to_laser = np.array([[0.0, res_l, -res_l * half], [res_l, 0.0, -res_l * half], [0, 0, 1]])
    lb = np.eye(3)
    lb[:2, :2] = rig.laser_in_base.rotation[:2, :2]
    lb[:2, 2] = rig.laser_in_base.translation[:2]
    bo = np.eye(3)
    if frame.pose is not None:
        c, s = np.cos(frame.pose.yaw_rad), np.sin(frame.pose.yaw_rad)
        bo[:2, :2] = [[c, -s], [s, c]]
        bo[:2, 2] = (frame.pose.x_m, frame.pose.y_m)
    gx, gy = step.grid_origin_xy_m
    g = step.grid_res_m
    to_grid = np.array([[0.0, 1.0 / g, -gy / g], [1.0 / g, 0.0, -gx / g], [0, 0, 1]])
    m = (to_grid @ bo @ lb @ to_laser)[:2]
    p = cv2.warpAffine(step.grid, m, (cfg.n, cfg.n), flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                       borderMode=cv2.BORDER_CONSTANT, borderValue=128).astype(np.float64) / 255.0
    occ = p > 0.5
    rgba = np.zeros((cfg.n, cfg.n, 4), dtype=np.uint8)
    rgba[occ, :3] = OCCUPIED_RGB
    rgba[~occ, :3] = FREE_RGB
    rgba[..., 3] = np.round(np.abs(p - 0.5) * 2.0 * 150.0).astype(np.uint8)
    return rgba


def _px(xy: npt.ArrayLike, cfg: LrfImageConfig) -> npt.NDArray[np.float64]:
    """Laser metres as Rerun 2D positions (col, row) on LRF_img."""
    return laser_to_px(np.asarray(xy, dtype=np.float64).reshape(-1, 2), cfg)[:, ::-1]


def _vel_px(v: npt.ArrayLike, cfg: LrfImageConfig) -> npt.NDArray[np.float64]:
    """Velocities (m/s) as 1 s arrows in LRF_img pixels (col, row)."""
    return np.asarray(v, dtype=np.float64).reshape(-1, 2)[:, ::-1] * (cfg.n / cfg.side_m)


def log_legs_step(rec: rr.RecordingStream, t: str, frame: Frame, step: TrackStep,
                  meta: RunMeta | None, cfg: LrfImageConfig) -> None:
    """Log a LegsStep's clusters, leg and person tracks and grid; anything else is ignored."""
    from replay.trackers.legs import LegsStep

    if not isinstance(step, LegsStep) or meta is None:
        return
    cl = step.clusters
    if cl is not None and len(cl):
        pts = np.concatenate(cl.points_xy_m)
        which = np.concatenate([np.full(len(b), i) for i, b in enumerate(cl.beams)])
        rec.log(f"lrf/{t}/clusters", rr.Points2D(_px(pts, cfg), colors=p_colours(
            step.p_leg[which]), radii=1.5, draw_order=20.0))
    else:
        rec.log(f"lrf/{t}/clusters", rr.Clear(recursive=False))
    legs = step.legs
    rec.log(f"lrf/{t}/leg_tracks", rr.Points2D(
        _px([leg.xy_m for leg in legs], cfg), colors=LEG_COLOUR, radii=3.0, draw_order=30.0,
        labels=[f"L{leg.track_id} {leg.confidence:.2f}" for leg in legs]))
    rec.log(f"lrf/{t}/leg_tracks/velocity", rr.Arrows2D(
        origins=_px([leg.xy_m for leg in legs], cfg),
        vectors=_vel_px([leg.velocity_mps for leg in legs], cfg), colors=LEG_COLOUR,
        radii=0.8, draw_order=30.0))
    people = step.tracks
    colours = [TARGET_COLOUR if p.is_target else PERSON_COLOUR for p in people]
    rec.log(f"lrf/{t}/people", rr.Points2D(
        _px([p.xy_m for p in people], cfg), colors=colours, radii=6.0, draw_order=31.0,
        labels=[f"P{p.track_id}{' *' if p.is_target else ''}" for p in people]))
    rec.log(f"lrf/{t}/people/velocity", rr.Arrows2D(
        origins=_px([p.xy_m for p in people], cfg),
        vectors=_vel_px([p.velocity_mps for p in people], cfg), colors=colours, radii=1.2,
        draw_order=31.0))
    if step.grid is not None:
        rgba = grid_on_lrf(step, frame, meta.rig, cfg)
        ok, png = cv2.imencode(".png", np.ascontiguousarray(rgba[..., [2, 1, 0, 3]]))
        if ok:
            rec.log(f"lrf/{t}/grid", rr.EncodedImage(contents=png.tobytes(),
                                                     media_type="image/png", draw_order=-5.0))
