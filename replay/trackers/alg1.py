"""Algorithm 1: the paper's LRF + camera fusion tracker (DESIGN 5.4; paper 2.1, Algorithm 1).

Choices the paper leaves open, as fixed by DESIGN 5 and written down here:

- The init step returns state ``tracking`` at psi~ with min_rho = 0 (rho(P, P) = 0) and sample S.
- ``candidates_px``/``candidates_rho`` hold exactly the K candidates while tracking; P0 = psi_prev
  is evaluated too and wins ties (it is first in the argmin) but is not among them. While
  searching they hold every evaluated point (objects x K, object by object).
- ``min_rho``, ``chosen``, ``c_p`` and ``lrf_box`` describe the argmin point even when it is
  rejected (state ``searching``), so a viewer can show why; ``target_*`` is set only on acceptance.
- A frame that fails tracking has state ``searching`` and no output; the search starts on the
  next frame. It skips objects outside LRF_img (every patch around them would be empty).
- Without an image, or without a sample S (no image or an empty C_p at init), the camera terms are 0
  and ``camera_used`` is false. An undecodable image counts as no image.
- A camera re-initialisation that OpenCV refuses keeps the previous camera tracker; ``reinit`` and
  the REINIT event are recorded only when a fresh tracker took.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from replay.config import Alg1Config
from replay.errors import ConfigError, ReplayError
from replay.lrf_image import LrfImage, laser_to_px, lrf_image, patch_stack, px_to_laser, round_px
from replay.rig import Rig
from replay.trackers.base import Box, Event, Features, RhoTerms, State, TrackStep, register
from replay.trackers.camera import (
    CpBoxes,
    Hist,
    HsImage,
    SafeMil,
    c_p_boxes,
    camera_terms,
    clip_box,
    crop,
)
from replay.trackers.clusters import nearest_object, object_centroids
from replay.trackers.features import PatchFeatures, patch_features, rho_terms, sunflower_offsets
from replay.types import Frame, ImageArray, Pose2D

IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True, eq=False)
class Evaluation:
    """rho and everything behind it at M points of one frame."""

    px: IntArray  # (M, 2) row, col
    terms: npt.NDArray[np.float64]  # (M, 8) weighted terms n0..n7
    camera: npt.NDArray[np.float64]  # (M, 2) unweighted n6, n7
    feats: PatchFeatures
    boxes: CpBoxes

    @property
    def rho(self) -> npt.NDArray[np.float64]:
        return self.terms.sum(axis=1)

    def features(self, i: int) -> Features:
        n1, n2, n3, n4, n5 = (float(v) for v in self.feats.n[i])
        n6, n7 = (float(v) for v in self.camera[i])
        return Features(n1, n2, n3, n4, n5, n6, n7)


def image_bgr(frame: Frame) -> ImageArray | None:
    """The frame's camera image, or None when there is none or it cannot be decoded."""
    if frame.image is None:
        return None
    try:
        return frame.image.bgr
    except ReplayError:
        return None


def lrf_box(px: tuple[int, int], d: int) -> Box:
    """The LRF_p square on LRF_img around pixel (row, col)."""
    return Box(px[1] - d // 2, px[0] - d // 2, d, d)


@register("alg1")
class Alg1Tracker:
    """Tracks the target in LRF_img by rho against the initial point P (DESIGN 5.4)."""

    name = "alg1"

    def __init__(self) -> None:
        self._cfg = Alg1Config()
        self._rig: Rig | None = None

    def reset(self, rig: Rig, config: Any, *, seed: int = 0) -> None:
        """Forget everything; the next step initialises on the nearest object."""
        if not isinstance(config, Alg1Config):
            raise ConfigError(f"alg1 needs an Alg1Config, got {type(config).__name__}")
        cv2.setRNGSeed(seed)  # TrackerMIL ignores it (DESIGN 6); harmless for the rest
        self._cfg = config
        self._rig = rig
        self._offsets = sunflower_offsets(config.K, config.epsilon)
        self._search_offsets = sunflower_offsets(config.K, config.lrf.d / 4.0)
        self._state = State.INIT
        self._ref: PatchFeatures | None = None
        self._s_hist: Hist | None = None
        self._mil = SafeMil(config.mil)
        self._psi_prev = (0, 0)
        self._pose: Pose2D | None = None
        # The last frame's inputs, so rho can be probed at any point (analysis, tests).
        self._img: LrfImage | None = None
        self._hs: HsImage | None = None
        self._tau_hist: Hist | None = None
        self._frame_index: int | None = None

    # ------------------------------------------------------------------ evaluation

    def evaluate(self, px: npt.ArrayLike) -> Evaluation:
        """rho and its terms at (M, 2) pixels of the last frame (after init)."""
        if self._ref is None or self._img is None or self._rig is None:
            raise RuntimeError("alg1 is not initialised")
        cfg = self._cfg
        pts = np.asarray(px, dtype=np.int64).reshape(-1, 2)
        feats = patch_features(patch_stack(self._img, pts, cfg.lrf.d), cfg)
        boxes = self._boxes(pts)
        cam = camera_terms(self._hs, boxes, self._s_hist, self._tau_hist, cfg.sigma_2)
        return Evaluation(pts, rho_terms(self._ref, feats, cam, cfg), cam, feats, boxes)

    def probe(self, frame: Frame, xy_m: tuple[float, float]) -> RhoTerms | None:
        """rho and its terms at a laser-frame point of the frame just stepped (base.Probing)."""
        return self.probe_many(frame, [xy_m])[0]

    def probe_many(self, frame: Frame, xy_m: npt.ArrayLike) -> list[RhoTerms | None]:
        """:meth:`probe` at (M, 2) points in one vectorised :meth:`evaluate`.

        None everywhere before P exists (state ``init``) or for another frame than the last one
        stepped: the LRF_img, C_tau and image behind rho are those of that step.
        """
        pts = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
        if self._ref is None or self._img is None or frame.index != self._frame_index:
            return [None] * len(pts)
        ev = self.evaluate(round_px(laser_to_px(pts, self._cfg.lrf)))
        return [RhoTerms(float(r), tuple(float(v) for v in t))  # type: ignore[arg-type]
                for r, t in zip(ev.rho, ev.terms, strict=True)]

    def _boxes(self, px: IntArray) -> CpBoxes:
        assert self._rig is not None
        cfg = self._cfg
        return c_p_boxes(px, self._rig, cfg.lrf, person_width_m=cfg.person_width_m,
                         person_height_m=cfg.person_height_m)

    @property
    def _camera_used(self) -> bool:
        return self._hs is not None and self._s_hist is not None

    # ------------------------------------------------------------------ step

    def step(self, frame: Frame) -> TrackStep:
        cfg = self._cfg
        self._frame_index = frame.index
        self._img = lrf_image(frame.scan, cfg.lrf)
        bgr = image_bgr(frame)
        self._hs = HsImage(bgr, cfg.hist_stride_px) if bgr is not None else None
        pose, self._pose = self._pose, frame.pose
        if self._state == State.INIT:
            return self._initialise(frame, bgr)

        c_tau = self._update_camera(bgr)
        if cfg.ego_motion and pose is not None and frame.pose is not None:
            self._psi_prev = self._moved(self._psi_prev, pose, frame.pose)

        was = self._state
        if was == State.TRACKING:
            cand = np.asarray(self._psi_prev, dtype=np.int64) + self._offsets
            ev = self.evaluate(np.vstack([np.asarray([self._psi_prev]), cand]))
            cand_px, cand_rho = cand, ev.rho[1:]
        else:
            cents = self._search_centres(frame)
            if len(cents) == 0:
                return TrackStep(frame.index, frame.stamp_ns, State.SEARCHING, c_tau=c_tau,
                                 camera_used=self._camera_used)
            pts = (cents[:, None, :] + self._search_offsets[None, :, :]).reshape(-1, 2)
            ev = self.evaluate(pts)
            cand_px, cand_rho = pts, ev.rho

        rhos = ev.rho
        best = int(np.argmin(rhos))
        min_rho = float(rhos[best])
        goal = (int(ev.px[best, 0]), int(ev.px[best, 1]))
        c_p = ev.boxes.box(best)
        common: dict[str, Any] = dict(
            min_rho=min_rho, candidates_px=cand_px, candidates_rho=cand_rho,
            reference=self._reference(), chosen=ev.features(best), c_p=c_p, c_tau=c_tau,
            camera_used=self._camera_used, lrf_box=lrf_box(goal, cfg.lrf.d),
        )
        if min_rho >= cfg.theta:
            self._state = State.SEARCHING
            events = (Event.LOST,) if was == State.TRACKING else ()
            return TrackStep(frame.index, frame.stamp_ns, State.SEARCHING, events=events, **common)

        self._state = State.TRACKING
        self._psi_prev = goal
        events_l = [Event.REACQUIRED] if was == State.SEARCHING else []
        reinit = False
        if min_rho < cfg.sigma_tau and c_p is not None and bgr is not None:
            reinit = self._mil.start(bgr, c_p)
            if reinit:
                events_l.append(Event.REINIT)
        return TrackStep(
            frame.index, frame.stamp_ns, State.TRACKING, target_xy_m=self._metres(goal),
            target_px=goal, reinit=reinit, events=tuple(events_l), **common,
        )

    def _initialise(self, frame: Frame, bgr: ImageArray | None) -> TrackStep:
        cfg = self._cfg
        centroid = nearest_object(frame.scan, cfg.init)
        if centroid is None:
            return TrackStep(frame.index, frame.stamp_ns, State.INIT,
                             camera_used=self._hs is not None)
        assert self._img is not None
        psi = round_px(laser_to_px(centroid, cfg.lrf))[0]
        goal = (int(psi[0]), int(psi[1]))
        self._ref = patch_features(patch_stack(self._img, [goal], cfg.lrf.d), cfg)
        c_p = self._boxes(np.asarray([goal])).box(0)
        sample = None
        c_tau = None
        self._s_hist = None
        self._tau_hist = None
        if bgr is not None and self._hs is not None and c_p is not None:
            sample = crop(bgr, c_p).copy()
            self._s_hist = self._hs.hist(c_p)
            if self._mil.start(bgr, c_p):
                c_tau = c_p
        self._psi_prev = goal
        self._state = State.TRACKING
        n1, n2, n3, n4, n5 = (float(v) for v in self._ref.n[0])
        return TrackStep(
            frame.index, frame.stamp_ns, State.TRACKING, target_xy_m=self._metres(goal),
            target_px=goal, min_rho=0.0, reference=self._reference(),
            chosen=Features(n1, n2, n3, n4, n5, 0.0, 0.0), c_p=c_p, c_tau=c_tau,
            camera_used=self._camera_used, events=(Event.INIT,), sample=sample,
            lrf_box=lrf_box(goal, cfg.lrf.d),
        )

    def _update_camera(self, bgr: ImageArray | None) -> Box | None:
        """Step 1: update the camera MIL; C_tau is its box (clipped to the image) or none."""
        self._tau_hist = None
        if bgr is None or self._hs is None:
            return None
        rect = self._mil.update(bgr)
        if rect is None:
            return None
        box = clip_box(rect, bgr.shape[1], bgr.shape[0])
        if box is not None:
            self._tau_hist = self._hs.hist(box)
        return box

    def _search_centres(self, frame: Frame) -> IntArray:
        """Centroid pixels of the scan's objects that LRF_img shows.

        Objects so far outside the square that every patch around them is empty are skipped.
        """
        lrf = self._cfg.lrf
        cents = round_px(laser_to_px(object_centroids(frame.scan, self._cfg.init), lrf))
        margin = lrf.d // 2 + lrf.d // 4 + 1
        seen = np.all((cents >= -margin) & (cents < lrf.n + margin), axis=1)
        return cents[seen]

    def _reference(self) -> Features:
        assert self._ref is not None
        n1, n2, n3, n4, n5 = (float(v) for v in self._ref.n[0])
        return Features(n1, n2, n3, n4, n5)

    def _metres(self, px: tuple[int, int]) -> tuple[float, float]:
        x, y = px_to_laser([px], self._cfg.lrf)[0]
        return (float(x), float(y))

    def _moved(self, px: tuple[int, int], before: Pose2D, now: Pose2D) -> tuple[int, int]:
        """A static point's pixel after the robot moved from ``before`` to ``now`` (ego-motion)."""
        assert self._rig is not None
        base = self._rig.laser_to_base(px_to_laser([px], self._cfg.lrf))
        odom = before.to_odom(base[:, :2])
        back = now.from_odom(odom)
        xyz = np.column_stack([back, base[:, 2]])
        out = round_px(laser_to_px(self._rig.base_to_laser(xyz), self._cfg.lrf))[0]
        return (int(out[0]), int(out[1]))
