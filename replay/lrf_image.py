"""LRF_img: the scan drawn as an n x n binary top view, and pixel <-> metre conversion (DESIGN 4).

The laser origin is the image centre. Forward (+x) points down the image and left (+y) to the
right: ``row = n/2 + x/res``, ``col = n/2 + y/res`` with ``res = side_m / n``. Forward is down so
that "the lowest row index of a column" (the paper's f) is the return nearest the robot.
Pixels are (row, col) integers; a point's pixel is its rounded position.
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt
from numpy.lib.stride_tricks import sliding_window_view

from replay.config import LrfImageConfig
from replay.types import FloatArray, Scan

LrfImage = npt.NDArray[np.uint8]


def _res(cfg: LrfImageConfig) -> float:
    return cfg.side_m / cfg.n


def laser_to_px(xy_m: FloatArray, cfg: LrfImageConfig) -> FloatArray:
    """(N, 2) laser-frame metres (x, y) -> (N, 2) float pixel positions (row, col)."""
    xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    return cfg.n / 2.0 + xy / _res(cfg)


def px_to_laser(px: npt.ArrayLike, cfg: LrfImageConfig) -> FloatArray:
    """(N, 2) pixel positions (row, col) -> (N, 2) laser-frame metres (x, y)."""
    rc = np.asarray(px, dtype=np.float64).reshape(-1, 2)
    return (rc - cfg.n / 2.0) * _res(cfg)


def round_px(px: FloatArray) -> npt.NDArray[np.int64]:
    """Float pixel positions -> the integer pixels they fall in (half-way rounds up)."""
    return np.floor(np.asarray(px, dtype=np.float64) + 0.5).astype(np.int64)


def lrf_image(scan: Scan, cfg: LrfImageConfig) -> LrfImage:
    """Draw ``scan`` as LRF_img: (n, n) uint8, 1 on returns and the lines joining them, else 0.

    Consecutive valid returns (in beam order, invalid beams skipped) closer than ``join_gap_m``
    are joined by a 1-px line; returns whose pixel falls outside the square are dropped first.
    """
    img = np.zeros((cfg.n, cfg.n), dtype=np.uint8)
    pts = scan.points_xy[scan.valid]
    if len(pts) == 0:
        return img
    rc = round_px(laser_to_px(pts, cfg))
    inside = np.all((rc >= 0) & (rc < cfg.n), axis=1)
    pts, rc = pts[inside], rc[inside]
    if len(rc) == 0:
        return img
    img[rc[:, 0], rc[:, 1]] = 1
    if len(rc) > 1:
        joined = np.hypot(*(pts[1:] - pts[:-1]).T) < cfg.join_gap_m
        if joined.any():
            # Runs of joined neighbours become polylines; cv2 takes (x, y) = (col, row).
            breaks = np.flatnonzero(~joined) + 1
            xy = np.ascontiguousarray(rc[:, ::-1], dtype=np.int32)
            runs = [r.reshape(-1, 1, 2) for r in np.split(xy, breaks) if len(r) > 1]
            cv2.polylines(img, runs, isClosed=False, color=1, thickness=1, lineType=cv2.LINE_8)
    return img


def patch_stack(img: LrfImage, centers_px: npt.ArrayLike, d: int) -> LrfImage:
    """The d x d crops centred on each of the (K, 2) pixels, as a (K, d, d) stack, zero-padded.

    A crop centred on (r, c) covers rows ``r - d//2 .. r - d//2 + d - 1`` (likewise columns).
    LRF_img is zero-padded by d once, and one gather over its sliding-window view copies every
    crop; centres more than d/2 outside the image clamp to an all-zero window.
    """
    c = np.asarray(centers_px, dtype=np.int64).reshape(-1, 2)
    padded = np.pad(img, d)
    windows = sliding_window_view(padded, (d, d))  # windows[i, j] = padded[i:i+d, j:j+d]
    top_left = c - d // 2 + d
    limit = np.array(windows.shape[:2]) - 1
    far = np.any((top_left < 0) | (top_left > limit), axis=1)
    top_left = np.clip(top_left, 0, limit)
    out = windows[top_left[:, 0], top_left[:, 1]]
    if far.any():
        out[far] = 0
    return out


def lrf_patch(img: LrfImage, center_px: tuple[int, int], d: int) -> LrfImage:
    """LRF_p(psi): the d x d crop of LRF_img centred on pixel psi = (row, col), zero-padded."""
    return patch_stack(img, [center_px], d)[0]
