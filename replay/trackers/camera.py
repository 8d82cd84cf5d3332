"""The camera side of alg1: C_p boxes through the rig, H-S histograms and their correlations, and a
TrackerMIL wrapper that never raises (DESIGN 5.1, 5.3, 6).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from replay.config import LrfImageConfig, MilParams
from replay.lrf_image import px_to_laser
from replay.rig import Rig
from replay.trackers.base import Box
from replay.types import ImageArray

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
Hist = npt.NDArray[np.float64]

#: 2D hue-saturation histogram: 30 hue bins over [0, 180), 32 saturation bins over [0, 256).
HIST_BINS = (30, 32)
HIST_RANGES = (0.0, 180.0, 0.0, 256.0)
#: C_p is empty when its point is nearer than this in front of the camera (m).
MIN_DEPTH_M = 0.1
#: ... or when clipping keeps less than this share of the box, or fewer pixels than MIN_AREA_PX.
MIN_KEPT_SHARE = 0.25
MIN_AREA_PX = 100.0


@dataclasses.dataclass(frozen=True, eq=False)
class CpBoxes:
    """C_p boxes of K laser pixels: (K, 4) integer x, y, w, h, and which are non-empty."""

    xywh: IntArray
    valid: npt.NDArray[np.bool_]

    def box(self, i: int) -> Box | None:
        if not self.valid[i]:
            return None
        x, y, w, h = (int(v) for v in self.xywh[i])
        return Box(x, y, w, h)


def project_person(
    px: npt.ArrayLike, rig: Rig, lrf: LrfImageConfig, *, person_width_m: float,
    person_height_m: float, person_bottom_m: float = 0.0,
) -> tuple[FloatArray, FloatArray, npt.NDArray[np.bool_]]:
    """The unclipped image box of a person standing on each LRF_img pixel (DESIGN 5.3, 1-3).

    Pixel -> laser metres -> the ground point below it in base_footprint -> a vertical rectangle
    ``person_width_m`` wide, perpendicular to the horizontal camera ray, from z =
    ``person_bottom_m`` (0, the floor) to ``person_height_m`` -> its four projected corners.
    Returns the (K, 2) top-left and bottom-right (u, v) corners, and which points are far
    enough in front of the camera.
    """
    ground = rig.laser_to_base(px_to_laser(px, lrf))
    ground[:, 2] = 0.0
    k = len(ground)
    cam = rig.camera_in_base.translation
    ray = ground[:, :2] - cam[:2]
    dist = np.hypot(ray[:, 0], ray[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        perp = np.stack([-ray[:, 1], ray[:, 0]], axis=1) / dist[:, None]
    perp = np.nan_to_num(perp)
    half = 0.5 * person_width_m * perp
    corners = np.repeat(ground[:, None, :], 4, axis=1)  # (K, 4, 3): left/right x bottom/top
    corners[:, (0, 2), :2] += half[:, None, :]
    corners[:, (1, 3), :2] -= half[:, None, :]
    corners[:, :2, 2] = person_bottom_m
    corners[:, 2:, 2] = person_height_m
    opt = rig.base_to_optical(corners.reshape(-1, 3)).reshape(k, 4, 3)
    depth = rig.base_to_optical(ground)[:, 2]
    front = (depth >= MIN_DEPTH_M) & np.all(opt[:, :, 2] > 1e-6, axis=1) & (dist > 0)
    safe = opt.copy()
    safe[~front, :, 2] = 1.0  # placeholders, masked out by ``front``
    uv = rig.camera.project(safe.reshape(-1, 3)).reshape(k, 4, 2)
    return uv.min(axis=1), uv.max(axis=1), front


def c_p_boxes(
    px: npt.ArrayLike, rig: Rig, lrf: LrfImageConfig, *, person_width_m: float,
    person_height_m: float,
) -> CpBoxes:
    """Where the person standing on each LRF_img pixel appears in the camera image (DESIGN 5.3).

    The projected box of ``project_person``, clipped to the image; empty when the point is too
    near the camera or clipping keeps too little of it.
    """
    lo, hi, front = project_person(px, rig, lrf, person_width_m=person_width_m,
                                   person_height_m=person_height_m)
    area = np.prod(hi - lo, axis=1)
    size = np.array([rig.camera.width, rig.camera.height], dtype=np.float64)
    clo, chi = np.clip(lo, 0.0, size), np.clip(hi, 0.0, size)
    kept = np.prod(chi - clo, axis=1)
    valid = front & (kept >= MIN_KEPT_SHARE * area) & (kept >= MIN_AREA_PX)
    x0y0 = np.floor(clo).astype(np.int64)
    x1y1 = np.ceil(chi).astype(np.int64)
    xywh = np.concatenate([x0y0, x1y1 - x0y0], axis=1)
    xywh[~valid] = 0
    return CpBoxes(xywh, valid)


def clip_box(box: tuple[float, float, float, float], width: int, height: int) -> Box | None:
    """A float (x, y, w, h) box as whole pixels inside the image, or None when nothing is left."""
    x, y, w, h = box
    x0, y0 = max(0, int(np.floor(x))), max(0, int(np.floor(y)))
    x1, y1 = min(width, int(np.ceil(x + w))), min(height, int(np.ceil(y + h)))
    if x1 <= x0 or y1 <= y0:
        return None
    return Box(x0, y0, x1 - x0, y1 - y0)


def crop(image: ImageArray, box: Box) -> ImageArray:
    return image[box.y : box.y + box.h, box.x : box.x + box.w]


def minmax_rows(counts: npt.NDArray[Any]) -> npt.NDArray[np.float64]:
    """Min-max normalise each row of (M, bins) counts to [0, 1] (all zeros when constant)."""
    c = np.asarray(counts, dtype=np.float64)
    lo = c.min(axis=1, keepdims=True)
    span = c.max(axis=1, keepdims=True) - lo
    return np.divide(c - lo, span, out=np.zeros_like(c), where=span > 0)


def hs_hist(bgr_crop: ImageArray) -> Hist:
    """The 30 x 32 hue-saturation histogram of a BGR crop, min-max normalised to [0, 1]."""
    hsv = cv2.cvtColor(bgr_crop, cv2.COLOR_BGR2HSV)
    counts = cv2.calcHist([hsv], [0, 1], None, list(HIST_BINS), list(HIST_RANGES))
    return minmax_rows(counts.reshape(1, -1)).reshape(HIST_BINS)


def corr(a: Hist, b: Hist) -> float:
    """Histogram correlation, HISTCMP_CORREL (computed as ``corr_rows`` does, for consistency)."""
    return float(corr_rows(a.reshape(1, -1), b)[0])


#: H-S bin of every (H, S) value: calcHist's uniform bins are floor(H * 30/180), floor(S * 32/256).
_H_BIN = (np.arange(256) // 6).astype(np.uint16) * HIST_BINS[1]
_S_BIN = (np.arange(256) // 8).astype(np.uint16)


class HsImage:
    """A camera image as one H-S bin index per pixel, converted once per frame.

    The 960-bin histogram of any box is then a one-channel calcHist over the index crop, which
    is bin for bin the 30 x 32 histogram of ``hs_hist``; alg1 needs one per candidate. With
    ``stride`` s > 1 only the pixels whose row and column are multiples of s are counted (s^2
    times fewer), which keeps K histograms per frame within DESIGN 13's budget.
    """

    def __init__(self, bgr: ImageArray, stride: int = 1) -> None:
        hsv = cv2.cvtColor(bgr[::stride, ::stride], cv2.COLOR_BGR2HSV)
        self.bins = _H_BIN[hsv[:, :, 0]] + _S_BIN[hsv[:, :, 1]]
        self.stride = stride

    def hist(self, box: Box | tuple[int, int, int, int]) -> Hist:
        """The normalised H-S histogram of the crop ``box`` = (x, y, w, h), shaped (30, 32)."""
        xywh = box.as_xywh() if isinstance(box, Box) else box
        return self.hists(np.asarray([xywh], dtype=np.int64))[0].reshape(HIST_BINS)

    def hists(self, xywh: IntArray) -> npt.NDArray[np.float64]:
        """Normalised histograms of (M, 4) boxes as (M, 960) rows."""
        counts = np.empty((len(xywh), HIST_BINS[0] * HIST_BINS[1]), dtype=np.float32)
        for i, (x, y, w, h) in enumerate(xywh.tolist()):
            counts[i] = self._counts(x, y, w, h).reshape(-1)
        return minmax_rows(counts)

    def _counts(self, x: int, y: int, w: int, h: int) -> npt.NDArray[np.float32]:
        s = self.stride
        # Sampled pixels s*i inside [x, x + w): i from ceil(x / s) to ceil((x + w) / s).
        roi = self.bins[-(-y // s) : -(-(y + h) // s), -(-x // s) : -(-(x + w) // s)]
        return np.asarray(cv2.calcHist([roi], [0], None, [HIST_BINS[0] * HIST_BINS[1]],
                                       [0, HIST_BINS[0] * HIST_BINS[1]]), dtype=np.float32)


def corr_rows(rows: npt.NDArray[np.float64], ref: Hist) -> FloatArray:
    """HISTCMP_CORREL of every row of (M, 960) against one histogram, as OpenCV computes it.

    Pearson correlation over the bins in double precision; 1 when a histogram is constant
    (OpenCV's convention for a zero denominator).
    """
    b = ref.reshape(-1).astype(np.float64)
    a = rows - rows.mean(axis=1, keepdims=True)
    b = b - b.mean()
    # Row-wise sums (not BLAS): equal rows give bit-equal results, so rho(P, P) is exactly 0.
    num = (a * b).sum(axis=1)
    den = np.sqrt((a * a).sum(axis=1) * (b * b).sum())
    return np.divide(num, den, out=np.ones_like(num), where=np.abs(den) > np.finfo(float).eps)


def camera_terms(
    hs: HsImage | None, boxes: CpBoxes, s_hist: Hist | None, tau_hist: Hist | None,
    sigma_2: float,
) -> FloatArray:
    """n6, n7 of K candidates: (K, 2), with the missing-camera rules of DESIGN 5.1.

    No image (or no sample S): both 0. A candidate whose C_p is empty while there is an image:
    both 1 (this rule wins over "no C_tau", so leaving the view is never a free pass). No C_tau:
    n6 = 0. The histograms are one calcHist per candidate (OpenCV takes one crop at a time); the
    normalisation and the correlations are vectorised.
    """
    k = len(boxes.valid)
    out = np.zeros((k, 2), dtype=np.float64)
    if hs is None or s_hist is None:
        return out
    out[~boxes.valid] = 1.0
    valid = np.flatnonzero(boxes.valid)
    if len(valid) == 0:
        return out
    rows = hs.hists(boxes.xywh[valid])
    if tau_hist is not None:
        with_s = corr_rows(np.vstack([s_hist.reshape(1, -1), rows]), tau_hist)
        out[valid, 0] = np.abs(with_s[0] - with_s[1:])
    out[valid, 1] = (corr_rows(rows, s_hist) < sigma_2).astype(np.float64)
    return out


def mil_params(p: MilParams) -> Any:
    """OpenCV's TrackerMIL_Params with the paper's values (DESIGN 6)."""
    params = cv2.TrackerMIL_Params()  # type: ignore[attr-defined]
    for f in dataclasses.fields(p):
        setattr(params, f.name, getattr(p, f.name))
    return params


class SafeMil:
    """OpenCV TrackerMIL that reports failure instead of raising.

    ``TrackerMIL.init`` asserts ``!posSamples.empty()`` for a box with no room for positive
    samples (touching the border, taller than the image). That, or any other cv2.error, means
    "no tracker" rather than a crash. A failed re-initialisation keeps the previous tracker.
    """

    def __init__(self, params: MilParams) -> None:
        self._params = params
        self._tracker: cv2.TrackerMIL | None = None

    @property
    def active(self) -> bool:
        return self._tracker is not None

    def start(self, image: ImageArray, box: Box) -> bool:
        """Initialise a fresh tracker on ``box``; True when it took."""
        if box.w <= 0 or box.h <= 0:
            return False
        tracker = cv2.TrackerMIL.create(mil_params(self._params))
        try:
            tracker.init(image, box.as_xywh())
        except cv2.error:
            return False
        self._tracker = tracker
        return True

    def update(self, image: ImageArray) -> tuple[float, float, float, float] | None:
        """The tracked box (x, y, w, h), or None when there is no tracker or it failed."""
        if self._tracker is None:
            return None
        try:
            ok, rect = self._tracker.update(image)
        except cv2.error:
            return None
        if not ok:
            return None
        x, y, w, h = (float(v) for v in rect)
        return (x, y, w, h)
