"""fusion: alg1's rho inside a constant-velocity motion gate, among tracked people (issue 10).

What it adds to Algorithm 1, which it reuses for LRF_img, the patch features, rho, the camera
histograms and the camera TrackerMIL:

- **Ego-motion.** The target and every person live in the odom frame; each scan is moved there
  through the frame's pose and the rig. Without odometry the laser frame is the world.
- **Motion model.** A constant-velocity Kalman filter on the target (``replay.trackers.kalman``).
  A candidate whose Mahalanobis distance to the prediction exceeds the 2-dof chi-square gate
  (``gate_p``) is never accepted, whatever its rho. The gate grows while the target is unseen.
- **Legs.** The scan is clustered as the ``legs`` tracker does, and its random forest gives
  each person-sized cluster P(leg). A target whose first detection is a leg is followed by its
  legs: only leg detections measure it, are associated or start tracks (walls, chairs, table
  legs and pillars are not legs). Its legs are paired by its prediction (the single cluster or
  pair whose mean best fits the gate), not by distance alone, so a look-alike's leg is not
  averaged in. While tracked, rho is not asked of its own associated leg detection; a target
  standing still is held by any unowned detection near its prediction. Only detections
  measure the target, never a bare point on a wall.
- **The other people.** Every person-like cluster is tracked by its own filter, with gated
  Hungarian association (``replay.trackers.people``). A candidate on a cluster that another
  track owns is that person's, not a better target. No track starts on the target's other
  leg, and one that comes onto the target is dropped.
- **Occlusion.** With no acceptable candidate the filter coasts (state ``occluded``: no output,
  no jump) for up to ``max_coast_s``, then the target is ``lost``. Re-acquisition happens only
  inside the grown gate, with the laser features close to P and, in view, the camera histogram
  close to S.
- **Camera.** C_p is the thighs' rectangle sized from range through the rig and capped
  at ``cp_max_share`` of the image. When TrackerMIL refuses it at init it is shrunk towards the
  torso. S is refreshed, and the camera tracker restarted, only while the target is isolated
  and confident. lambda_6 and lambda_7 are large, so the camera can veto a candidate; a
  candidate whose C_p is out of view has no camera terms (the gate and the laser decide there).

Each step reports every candidate's reason (``candidates_why``), the gate, the person tracks
and the terms of rho at the chosen point.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from replay.errors import ConfigError
from replay.fusion_config import FusionConfig
from replay.lrf_image import LrfImage, laser_to_px, lrf_image, patch_stack, px_to_laser, round_px
from replay.rig import Rig
from replay.trackers.alg1 import image_bgr, lrf_box
from replay.trackers.base import (
    Box,
    Event,
    Features,
    Gate,
    PersonTrack,
    Rejection,
    RhoTerms,
    State,
    TrackStep,
    register,
)
from replay.trackers.camera import (
    MIN_AREA_PX,
    CpBoxes,
    Hist,
    HsImage,
    SafeMil,
    camera_terms,
    clip_box,
    corr_rows,
    crop,
    project_person,
)
from replay.trackers.clusters import nearest_object
from replay.trackers.features import PatchFeatures, patch_features, rho_terms, sunflower_offsets
from replay.trackers.kalman import CvState, chi2_2dof
from replay.trackers.leg_forest import LegForest
from replay.trackers.people import (
    Detections,
    Prior,
    Track,
    across,
    assign,
    leg_clusters,
    nearest,
    pair_clusters,
)
from replay.types import FloatArray, Frame, ImageArray, Pose2D, Scan

IntArray = npt.NDArray[np.int64]
TARGET_ID = 0


def sized_boxes(px: npt.ArrayLike, rig: Rig, cfg: FusionConfig) -> CpBoxes:
    """C_p for fusion: the person's thighs rectangle at its range, clipped to the image
    and then capped at ``cp_max_share`` of the image's width and height around its centre, so a
    near person never makes it the whole image. Empty behind the camera or when under 100 px^2.
    """
    lo, hi, front = project_person(px, rig, cfg.lrf, person_width_m=cfg.person_width_m,
                                   person_height_m=cfg.person_top_m,
                                   person_bottom_m=cfg.person_bottom_m)
    size = np.array([rig.camera.width, rig.camera.height], dtype=np.float64)
    clo, chi = np.clip(lo, 0.0, size), np.clip(hi, 0.0, size)
    centre = 0.5 * (clo + chi)
    wh = np.minimum(chi - clo, cfg.cp_max_share * size)
    x0y0 = np.floor(centre - 0.5 * wh).astype(np.int64)
    x1y1 = np.ceil(centre + 0.5 * wh).astype(np.int64)
    valid = front & (np.prod(wh, axis=1) >= MIN_AREA_PX)
    xywh = np.concatenate([x0y0, x1y1 - x0y0], axis=1)
    xywh[~valid] = 0
    return CpBoxes(xywh, valid)


def shrunk(box: Box, factor: float) -> Box:
    """``box`` scaled by ``factor`` about its centre (at least 2 x 2 px)."""
    w, h = max(2, round(box.w * factor)), max(2, round(box.h * factor))
    return Box(box.x + (box.w - w) // 2, box.y + (box.h - h) // 2, w, h)


@dataclass(frozen=True, eq=False)
class Scored:
    """rho, its terms and the camera's view at M candidate pixels."""

    px: IntArray
    terms: FloatArray  # (M, 8)
    feats: PatchFeatures
    camera: FloatArray  # (M, 2) unweighted n6, n7
    boxes: CpBoxes

    @property
    def rho(self) -> FloatArray:
        return self.terms.sum(axis=1)

    @property
    def laser_rho(self) -> FloatArray:
        return self.terms[:, :6].sum(axis=1)

    def features(self, i: int) -> Features:
        n1, n2, n3, n4, n5 = (float(v) for v in self.feats.n[i])
        return Features(n1, n2, n3, n4, n5, float(self.camera[i, 0]), float(self.camera[i, 1]))

    def rho_terms(self, i: int) -> RhoTerms:
        t = tuple(float(v) for v in self.terms[i])
        return RhoTerms(float(sum(t)), (t[0], t[1], t[2], t[3], t[4], t[5], t[6], t[7]))


@register("fusion")
class FusionTracker:
    """Alg1's rho, gated by a constant-velocity filter, with every other person tracked."""

    name = "fusion"

    def __init__(self) -> None:
        self._cfg = FusionConfig()

    def reset(self, rig: Rig, config: Any, *, seed: int = 0) -> None:
        """Forget everything; the next step initialises on the nearest object."""
        if not isinstance(config, FusionConfig):
            raise ConfigError(f"fusion needs a FusionConfig, got {type(config).__name__}")
        cv2.setRNGSeed(seed)
        self._cfg = config
        self._rho_cfg = config.rho_config()
        self._rig = rig
        self._gate_chi2 = chi2_2dof(config.gate_p)
        self._track_chi2 = chi2_2dof(config.track_gate_p)
        self._offsets = sunflower_offsets(config.K, config.candidate_radius_px)
        self._cluster_offsets = sunflower_offsets(max(config.K_cluster, 1), config.lrf.d / 4.0)
        self._state = State.INIT
        self._ref: PatchFeatures | None = None
        self._s_hist: Hist | None = None
        self._mil = SafeMil(config.mil)
        self._target = CvState.start((0.0, 0.0), 1.0, 1.0)
        self._last_seen_ns = 0
        self._stamp_ns = 0
        self._first_ns: int | None = None  # the first frame's stamp, for init_wait_s
        self._others: list[Track] = []
        self._next_id = TARGET_ID + 1
        self._odom = False
        self._pose: Pose2D | None = None
        self._img: LrfImage | None = None
        self._hs: HsImage | None = None
        self._tau_hist: Hist | None = None
        #: The leg classifier, and whether the target is followed by its legs (module doc).
        self._forest: LegForest | None = None
        if config.use_leg_classifier:
            from replay.legs_model import load_model

            self._forest = load_model("").forest
        self._legs = False
        self._stride: FloatArray | None = None  # world frame, see _stride_axis
        self._stride_ns = 0
        self._walked_ns: int | None = None  # when the target last walked (walking_speed_mps)
        #: (stamp, (world-frame centroids, leg flags)) of the person-sized clusters of the
        #: recent scans, and of this one
        self._recent: deque[tuple[int, tuple[FloatArray, npt.NDArray[np.bool_]]]] = deque()
        self._cents: tuple[FloatArray, npt.NDArray[np.bool_]] = (
            np.zeros((0, 2)), np.zeros(0, dtype=bool))
        #: (stamp, world-frame detections, which may be the target's feet: ``_targets_feet``)
        #: of the last scan, for ``_crossing``
        self._prev: tuple[int, FloatArray, npt.NDArray[np.bool_]] | None = None

    # ------------------------------------------------------------------ frames

    def _world(self, xy_laser: npt.ArrayLike) -> FloatArray:
        """(N, 2) laser-frame points in the world frame (odom, or the laser frame itself)."""
        xy = np.asarray(xy_laser, dtype=np.float64).reshape(-1, 2)
        if self._pose is None:
            return xy.copy()
        return self._pose.to_odom(self._rig.laser_to_base(xy)[:, :2])

    def _laser(self, xy_world: npt.ArrayLike) -> FloatArray:
        xy = np.asarray(xy_world, dtype=np.float64).reshape(-1, 2)
        if self._pose is None:
            return xy.copy()
        base = self._pose.from_odom(xy)
        return self._rig.base_to_laser(np.column_stack([base, np.zeros(len(base))]))

    def _rotation(self) -> FloatArray:
        """The 2D rotation taking laser-frame vectors into the world frame."""
        if self._pose is None:
            return np.eye(2)
        a = self._pose.yaw_rad + self._rig.laser_in_base.yaw_rad
        c, s = math.cos(a), math.sin(a)
        return np.array([[c, -s], [s, c]])

    # ------------------------------------------------------------------ evaluation

    def _score(self, px: IntArray, img: LrfImage, hs: HsImage | None,
               tau_hist: Hist | None) -> Scored:
        assert self._ref is not None
        cfg = self._rho_cfg
        feats = patch_features(patch_stack(img, px, cfg.lrf.d), cfg)
        boxes = sized_boxes(px, self._rig, self._cfg)
        cam = camera_terms(hs, boxes, self._s_hist, tau_hist, cfg.sigma_2)
        cam[~boxes.valid] = 0.0  # out of view: the gate and the laser decide
        return Scored(px, rho_terms(self._ref, feats, cam, cfg), feats, cam, boxes)

    def probe(self, frame: Frame, xy_m: tuple[float, float]) -> RhoTerms | None:
        """rho and its terms at a laser-frame point of ``frame`` (Probing; after init only)."""
        return self.probe_many(frame, [xy_m])[0]

    def probe_many(self, frame: Frame, xy_m: npt.ArrayLike) -> list[RhoTerms | None]:
        """:meth:`probe` at (M, 2) points in one vectorised :meth:`_score` (the inspection asks
        for about 35 points a frame: one by one they cost more than the step itself)."""
        pts = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
        if self._ref is None:
            return [None] * len(pts)
        px = round_px(laser_to_px(pts, self._cfg.lrf))
        if frame.stamp_ns == self._stamp_ns and self._img is not None:
            scored = self._score(px, self._img, self._hs, self._tau_hist)
        else:
            bgr = image_bgr(frame)
            hs = HsImage(bgr, self._cfg.hist_stride_px) if bgr is not None else None
            scored = self._score(px, lrf_image(frame.scan, self._cfg.lrf), hs, None)
        return [scored.rho_terms(i) for i in range(len(pts))]

    # ------------------------------------------------------------------ step

    def _detect(self, scan: Scan, prior: bool) -> Detections:
        """Person detections of ``scan`` (laser frame); with ``prior`` the target's legs are
        paired by its prediction first."""
        cfg = self._cfg
        cents, sizes, leg = leg_clusters(
            scan, join_m=cfg.cluster_join_m, window_beams=cfg.cluster_window_beams,
            min_points=cfg.init.cluster_min_returns, max_width_m=cfg.person_max_width_m,
            forest=self._forest, p_leg_min=cfg.p_leg_min)
        self._cents = (self._world(cents), np.asarray(leg, dtype=bool))
        pr, heading = None, None
        lateral: float | FloatArray = cfg.leg_lateral_m
        others: list[Prior] = []
        if prior:
            xy, cov, chi2, heading = self._prior(self._target, self._gate_chi2)
            pr = (xy, cov, chi2)
            stride = self._stride_axis()
            if stride is not None:  # the legs' own line: a tighter rule than the heading's
                axes = [stride] if heading is None else [heading.reshape(-1, 2), stride]
                lateral = np.array([cfg.leg_lateral_m] * (len(axes) - 1) +
                                   [cfg.stride_lateral_m])
                heading = np.vstack(axes)
            if cfg.pair_by_tracks:
                others = [self._prior(t.state, self._track_chi2) for t in self._others]
        return pair_clusters(cents, sizes, leg, cfg.leg_merge_m, pr, legs_only=self._legs,
                             heading=heading, lateral_m=lateral,
                             radial_lateral_m=cfg.radial_lateral_m, others=others,
                             single_var_m2=cfg.single_leg_std_m**2 if prior and self._legs
                             and self._isolated() else 0.0)

    def _heading(self, state: CvState) -> FloatArray | None:
        """The direction a person track walks in (laser frame, unit), or None below
        ``walking_speed_mps``."""
        v = self._rotation().T @ state.velocity
        speed = float(np.hypot(*v))
        return v / speed if speed >= self._cfg.walking_speed_mps else None

    def _recent_stride(self) -> FloatArray | None:
        """The line along which the target's legs last parted (world frame, unit; its sign
        means nothing), if seen in the last ``stride_memory_s``: it turns with the body at a
        corner, before the filter's velocity does, so the legs stay a pair through the turn."""
        if self._stride is None or \
                self._stamp_ns - self._stride_ns > round(self._cfg.stride_memory_s * 1e9):
            return None
        return self._stride

    def _stride_axis(self) -> FloatArray | None:
        """``_recent_stride`` in the laser frame."""
        stride = self._recent_stride()
        return None if stride is None else np.asarray(self._rotation().T @ stride,
                                                      dtype=np.float64)

    def _remember_stride(self, found: Detections, j: int) -> None:
        """Keep the stride of the pair that measured the target, when its legs are at least
        ``stride_min_m`` apart (closer, they pass each other and their line is across)."""
        if found.sep is None or found.single(j):
            return
        sep = found.sep[j]
        length = float(np.hypot(*sep))
        if length >= self._cfg.stride_min_m:
            self._stride = self._rotation() @ (sep / length)
            self._stride_ns = self._stamp_ns

    def _in_laser(self, state: CvState) -> tuple[FloatArray, FloatArray]:
        """A person track's predicted position and innovation covariance, in the laser frame."""
        rot = self._rotation()
        cov = rot.T @ state.innovation_cov(self._cfg.meas_std_m) @ rot
        return np.asarray(self._laser(state.position)[0], dtype=np.float64), cov

    def _prior(self, state: CvState, chi2: float) -> Prior:
        """A person track's prediction for pairing its legs (laser frame), gated at ``chi2``."""
        xy, cov = self._in_laser(state)
        return xy, cov, chi2, self._heading(state)

    def step(self, frame: Frame) -> TrackStep:
        cfg = self._cfg
        self._img = lrf_image(frame.scan, cfg.lrf)
        bgr = image_bgr(frame)
        self._hs = HsImage(bgr, cfg.hist_stride_px) if bgr is not None else None
        if frame.pose is not None or not self._odom:
            self._pose = frame.pose  # a frame without a pose keeps the last one (odom runs)
        if self._state == State.INIT:
            return self._initialise(frame, bgr, self._detect(frame.scan, prior=False))
        dt = (frame.stamp_ns - self._stamp_ns) / 1e9
        self._stamp_ns = frame.stamp_ns
        c_tau = self._update_camera(bgr)
        self._predict(dt)
        found = self._detect(frame.scan, prior=True)
        dets_l = found.xy
        dets = self._world(dets_l)
        # Only eligible detections (legs, for a target with legs) are people to associate.
        eligible = found.leg if self._legs else np.ones(len(found), dtype=bool)
        idx = np.flatnonzero(eligible)
        states = [self._target] + [t.state for t in self._others]
        gates = [self._gate_chi2] + [self._track_chi2] * len(self._others)
        crossing = self._crossing(dets, frame.stamp_ns)
        allowed = self._leashed(dets[idx])
        allowed[0] &= ~crossing[idx]
        pairs = {ti: int(idx[dj]) for ti, dj in
                 assign(states, dets[idx], cfg.meas_std_m, gates, allowed).items()}
        owner = np.full(len(dets), -1, dtype=np.int64)
        for ti, dj in pairs.items():
            owner[dj] = ti

        # Candidates: around the prediction, and around each cluster inside the gate.
        pred_px = round_px(laser_to_px(self._laser(self._target.position), cfg.lrf))[0]
        in_gate = self._target.mahalanobis2(dets, cfg.meas_std_m) <= self._gate_chi2
        centres = round_px(laser_to_px(dets_l[in_gate], cfg.lrf)) if len(dets) else \
            np.zeros((0, 2), dtype=np.int64)
        pts = [pred_px + self._offsets]
        if cfg.K_cluster > 0:
            pts += [c + self._cluster_offsets for c in centres]
        cand = np.vstack(pts).astype(np.int64)
        scored = self._score(cand, self._img, self._hs, self._tau_hist)
        cand_w = self._world(px_to_laser(cand, cfg.lrf))
        was = self._state
        near = nearest(cand_w, dets, cfg.own_radius_m)
        why, mine = self._reasons(scored, cand_w, dets, near, eligible, owner, crossing,
                                  pairs.get(0, -1), was)
        rho = scored.rho
        ok = np.flatnonzero(why == 0)
        pick = ok[mine[ok]] if mine[ok].any() else ok  # the target's own detection first
        best = int(pick[np.argmin(rho[pick])]) if len(ok) else int(np.argmin(rho))
        common: dict[str, Any] = dict(
            min_rho=float(rho[best]), candidates_px=cand, candidates_rho=rho,
            candidates_why=tuple(REASONS[int(w)] for w in why),
            reference=self._reference(), chosen=scored.features(best),
            chosen_terms=scored.rho_terms(best), c_p=scored.boxes.box(best), c_tau=c_tau,
            camera_used=self._hs is not None and self._s_hist is not None,
            lrf_box=lrf_box((int(cand[best, 0]), int(cand[best, 1])), cfg.lrf.d),
        )
        gate = self._gate()
        if len(ok) == 0:
            self._update_others(frame.stamp_ns, dets, eligible, owner, pairs, ())
            unseen_s = (frame.stamp_ns - self._last_seen_ns) / 1e9
            state = State.LOST if unseen_s > cfg.max_coast_s else State.OCCLUDED
            events: tuple[Event, ...] = ()
            if state == State.LOST and was != State.LOST:
                self._target = self._target.stopped(cfg.init_vel_std_mps)
                events = (Event.LOST,)
            self._state = state
            return TrackStep(frame.index, frame.stamp_ns, state, events=events,
                             tracks=self._tracks(), gate=gate, **common)

        # Accepted: the measurement is the detection under the chosen point; one leg measures
        # the person's centre less well than a pair.
        j = int(near[best])
        one = self._legs and found.single(j)
        self._target = self._target.update(
            dets[j], math.hypot(cfg.meas_std_m, cfg.single_leg_std_m) if one else cfg.meas_std_m)
        self._remember_stride(found, j)
        self._last_seen_ns = frame.stamp_ns
        if float(np.hypot(*self._target.velocity)) >= cfg.walking_speed_mps:
            self._walked_ns = frame.stamp_ns
        used = {pairs[0]} if 0 in pairs else set()
        used.add(j)
        self._update_others(frame.stamp_ns, dets, eligible, owner, pairs, used,
                            step=dets[j] if one else None)
        events_l = [Event.REACQUIRED] if was != State.TRACKING else []
        reinit = False
        c_p = scored.boxes.box(best)
        if float(rho[best]) < cfg.sigma_tau and self._isolated():
            reinit = self._refresh_camera(bgr, c_p)
            if reinit:
                events_l.append(Event.REINIT)
        self._state = State.TRACKING
        xy = self._laser(self._target.position)[0]
        px = round_px(laser_to_px(xy, cfg.lrf))[0]
        return TrackStep(
            frame.index, frame.stamp_ns, State.TRACKING,
            target_xy_m=(float(xy[0]), float(xy[1])), target_px=(int(px[0]), int(px[1])),
            reinit=reinit, events=tuple(events_l), tracks=self._tracks(), gate=gate, **common,
        )

    def _reasons(self, scored: Scored, cand_w: FloatArray, dets: FloatArray, near: IntArray,
                 eligible: npt.NDArray[np.bool_], owner: IntArray,
                 crossing: npt.NDArray[np.bool_], assigned: int,
                 was: State) -> tuple[IntArray, npt.NDArray[np.bool_]]:
        """Per candidate, the index in REASONS of the first test it fails (0: accepted), and
        whether it lies on the target's own detection (the one associated with it).

        A candidate must lie on a detection (``near``), not another person's (``owner``) nor one
        that moved across the target's way (``crossing``, ``_crossing``). While tracking, rho is
        not asked of a candidate on the target's associated leg detection (the gate, the
        association and the leg classifier have spoken), nor, while the target stands still, of
        one on any unowned detection within ``hold_radius_m`` of the prediction; while occluded
        the laser is not asked either, but the camera must match, unless no one is near and
        ``reacquire_own_leg`` (a person turning through a door close to the robot may not look
        like S for seconds) and the detection is within ``own_leg_radius_m`` of the prediction.
        Lost, both are asked.
        """
        cfg = self._cfg
        why = np.zeros(len(cand_w), dtype=np.int64)
        laser, rho = scored.laser_rho, scored.rho
        owners = np.append(owner, -1)  # near = -1 (no cluster) reads the appended -1
        other = (owners[near] > 0) | np.append(crossing, False)[near]
        ok_det = np.append(eligible, False)[near]
        mine = (near >= 0) & (near == assigned)
        # how far each candidate's detection is from the prediction (inf: on no detection)
        from_pred = np.append(np.hypot(*(dets - self._target.position).T), np.inf)[near]
        still = float(np.hypot(*self._target.velocity)) < cfg.still_speed_mps
        if still and was == State.TRACKING:
            hold = (from_pred <= cfg.hold_radius_m) & ~other
            ok_det |= hold
        else:
            hold = np.zeros(len(cand_w), dtype=bool)
        no_person = ~ok_det
        if was != State.TRACKING and not cfg.reacquire_on_fixed:
            no_person |= self._stood_at(dets)[near]
        if was != State.TRACKING and not cfg.reacquire_other_leg:
            other |= self._other_leg(dets, owner)[near]
        outside = self._target.mahalanobis2(cand_w, cfg.meas_std_m) > self._gate_chi2
        if len(dets):  # the detection that would measure the target must be inside too
            far = self._target.mahalanobis2(dets, cfg.meas_std_m) > self._gate_chi2
            outside |= np.append(far, False)[near]
        waive = ((mine & self._legs) | hold) & (was != State.LOST)
        isolated = self._isolated()
        # Trusted without rho: the target's own leg while tracking, and, with
        # ``reacquire_own_leg``, while occluded with no one near and within
        # ``own_leg_radius_m`` of the prediction.
        trusted = waive & (was == State.TRACKING)
        if cfg.reacquire_own_leg and was == State.OCCLUDED and isolated:
            trusted |= waive & (from_pred <= cfg.own_leg_radius_m)
        appearance = (rho >= cfg.theta) & ~trusted
        # The camera may still veto a waived candidate while someone else is near: there it
        # tells the target from the other person. Alone, the target's own leg detection in
        # the gate is the target, and the camera, which sees only part of a near or turning
        # person, would only lose it.
        veto = (scored.terms[:, 6] + scored.terms[:, 7]) >= cfg.camera_veto
        appearance |= veto & waive & (not isolated)
        laser_bad = (laser >= cfg.theta) & ~waive
        if was != State.TRACKING:
            laser_bad |= (laser >= cfg.reacquire_theta) & ~waive
            look = ~(outside | other | laser_bad | no_person | trusted) & scored.boxes.valid
            if self._hs is not None and self._s_hist is not None and look.any():
                rows = self._hs.hists(scored.boxes.xywh[look])
                appearance[np.flatnonzero(look)] |= corr_rows(rows, self._s_hist) < \
                    cfg.reacquire_corr
        for code, mask in ((4, appearance), (3, laser_bad), (5, no_person), (2, other),
                           (1, outside)):
            why[mask] = code  # the last written, i.e. the first test in REASONS order, wins
        return why, mine | hold

    # ------------------------------------------------------------------ tracks

    def _predict(self, dt: float) -> None:
        cfg = self._cfg
        self._target = self._target.predict(dt, cfg.accel_std_mps2,
                                            max_pos_std_m=cfg.max_pos_std_m,
                                            max_speed_mps=cfg.max_speed_mps)
        self._others = [
            replace(t, state=t.state.predict(dt, cfg.accel_std_mps2,
                                             max_pos_std_m=cfg.max_pos_std_m,
                                             max_speed_mps=cfg.max_speed_mps))
            for t in self._others
        ]

    def _update_others(self, stamp_ns: int, dets: FloatArray, eligible: npt.NDArray[np.bool_],
                       owner: IntArray, pairs: dict[int, int], used: Any,
                       step: FloatArray | None = None) -> None:
        """Update matched tracks, start tracks on free eligible clusters, drop the long unseen
        and the tentative (fewer than ``confirm_hits`` measurements) that missed this scan.

        No track starts on the target's other leg (``_near_target``), and a track that comes
        nearer than ``absorb_m`` to a measured target, moving with it (relative speed under
        ``absorb_rel_mps``), was on its legs: it is dropped.
        """
        cfg = self._cfg
        here = self._target.position
        v_here = self._target.velocity
        feet = self._targets_feet(owner, used)
        out = []
        for i, t in enumerate(self._others, start=1):
            j = pairs.get(i)
            if j is not None and j not in used:
                t = t.measured(t.state.update(dets[j], cfg.meas_std_m), stamp_ns)
            elif (stamp_ns - t.last_seen_ns) / 1e9 > cfg.track_max_coast_s or \
                    t.hits < cfg.confirm_hits:  # unseen too long, or tentative and missed
                continue
            if used and float(np.hypot(*(t.state.position - here))) < cfg.absorb_m and \
                    float(np.hypot(*(t.state.velocity - v_here))) < cfg.absorb_rel_mps:
                continue
            out.append(t)
        mine = self._near_target(dets, step)
        free = [j for j in range(len(dets))
                if owner[j] < 0 and eligible[j] and j not in used and not mine[j]]  # not its leg
        for j in self._catch_up(out, dets, free, stamp_ns):
            out.append(self._new_track(dets[j], stamp_ns))
        self._others = out
        self._prev = (stamp_ns, dets.copy(), feet)
        self._remember(stamp_ns)

    def _targets_feet(self, owner: IntArray, used: Any) -> npt.NDArray[np.bool_]:
        """Per detection, whether it may be one of the target's feet (for ``_crossing`` at the
        next scan): the target measured it or was associated with it, or a track born on the
        target's legs (``_born_on_target``) has it."""
        # indexed by owner + 1: no one (-1), the target (0), then each other track
        mine = np.array([False, True] + [self._born_on_target(t) for t in self._others])
        out = mine[owner + 1]
        out[list(used)] = True
        return out

    def _born_on_target(self, t: Track) -> bool:
        """Whether track ``t`` started nearer the target than ``leg_merge_m``: it may be on
        its own leg (a turn's step a little longer than ``spawn_step_m``)."""
        return t.born_from_target_m <= self._cfg.leg_merge_m

    def _remember(self, stamp_ns: int) -> None:
        """Keep this scan's clusters (``_cents``) and those of the ``static_memory_s`` before
        it, for ``_fixed`` to ask at the next scans."""
        keep = stamp_ns - round(self._cfg.static_memory_s * 1e9)
        while self._recent and self._recent[0][0] < keep:
            self._recent.popleft()
        self._recent.append((stamp_ns, self._cents))

    def _fixed(self, xy: FloatArray) -> bool:
        """Whether something that is no leg stood at ``xy``: in the last ``static_memory_s``
        a cluster was within ``static_radius_m`` of it in at least ``static_scans`` scans, and
        the leg classifier called the nearest one no leg in at least ``static_share`` of
        them. A door frame or a chair leg is there all along and looks like a leg now and
        then; a walking person's foot stands for half a stride and is a leg throughout. Only
        for a target followed by its legs (only legs start tracks then)."""
        return bool(self._fixed_at(xy, self._cfg.static_scans)[0])

    def _fixed_at(self, xy: npt.ArrayLike, need: int) -> npt.NDArray[np.bool_]:
        """``_fixed``'s test at each of the points ``xy``, with ``need`` scans."""
        cfg = self._cfg
        pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if not self._legs or len(self._recent) < need or len(pts) == 0:
            return np.zeros(len(pts), dtype=bool)
        seen = np.zeros(len(pts), dtype=np.int64)
        no_leg = np.zeros(len(pts), dtype=np.int64)
        rows = np.arange(len(pts))
        for _, (c, leg) in self._recent:
            if len(c):
                d = np.hypot(*(np.asarray(c)[None, :, :] - pts[:, None, :]).transpose(2, 0, 1))
                k = np.argmin(d, axis=1)
                hit = d[rows, k] <= cfg.static_radius_m
                seen += hit
                no_leg += hit & ~np.asarray(leg, dtype=bool)[k]
        return np.asarray((seen >= need) & (no_leg >= cfg.static_share * seen))

    def _stood_at(self, dets: FloatArray) -> npt.NDArray[np.bool_]:
        """Per detection, whether something that is no leg stood there (``_fixed``'s test over
        ``reacquire_static_scans``), with a False appended for candidates on no detection
        (``near`` = -1)."""
        return np.append(self._fixed_at(dets, self._cfg.reacquire_static_scans), False)

    def _other_leg(self, dets: FloatArray, owner: IntArray) -> npt.NDArray[np.bool_]:
        """Per detection (and a False appended for ``near`` = -1), whether it is another
        person's other leg: within ``leg_merge_m`` of a track measured this scan (one that
        owns a detection, ``owner``), and nearer that track than the target's prediction.
        Only a track born while the target was still seen and farther than ``leg_merge_m``
        from it: one born since may be the target itself come back (its legs start a track
        before the gate reaches them), one born nearer may be on its own leg (a turn's step a
        little longer than ``spawn_step_m``). Not one that has stood (``_stood``): a door
        frame has no other leg."""
        cfg = self._cfg
        out = np.zeros(len(dets) + 1, dtype=bool)
        people = [self._others[i - 1] for i in np.unique(owner[owner > 0])]
        people = [t for t in people if t.born_ns < self._last_seen_ns and not self._stood(t)
                  and not self._born_on_target(t)]
        if len(dets) == 0 or not people:
            return out
        tracks = np.array([t.state.position for t in people])
        d = np.hypot(*(dets[:, None, :] - tracks[None, :, :]).transpose(2, 0, 1))
        to_pred = np.hypot(*(dets - self._target.position).T)
        out[:-1] = ((d <= cfg.leg_merge_m) & (d < to_pred[:, None])).any(axis=1)
        return out

    def _crossing(self, dets: FloatArray, stamp_ns: int) -> npt.NDArray[np.bool_]:
        """Per detection, whether it moved across the target's way faster than
        ``cross_leg_mps``, and ``cross_leg_ratio`` times more across than along it, since its
        nearest detection of the last scan (within ``leg_merge_m`` / 2); only while someone is
        near (``_isolated``) and the way is known (``_way``). A crosser's swinging foot passes
        behind or before the target 2-3 m/s across its way, where the target's own feet move
        along it (beside someone, the filter's heading may be 30 deg off, and a 0.25 m step
        along the way then moves as much across it). With ``cross_own_leg``, none while the
        target was unseen at the last scan, and none from a detection that may have been its
        foot there (``_targets_feet``): at a corner its turning foot moves across the old way."""
        cfg = self._cfg
        out = np.zeros(len(dets), dtype=bool)
        if not math.isfinite(cfg.cross_leg_mps) or self._prev is None or len(dets) == 0:
            return out
        t0, prev, feet = self._prev
        dt = (stamp_ns - t0) / 1e9
        h = self._way()
        if dt <= 0 or len(prev) == 0 or h is None or self._isolated() or \
                (cfg.cross_own_leg and self._last_seen_ns != t0):
            return out
        k = nearest(dets, prev, cfg.leg_merge_m / 2)
        move = dets - prev[k]  # k = -1 (none near) is masked below
        lat, along = across(move, h), np.abs(move @ h)
        theirs = (k >= 0) & ~(feet[k] & cfg.cross_own_leg)
        return np.asarray(theirs & (lat > cfg.cross_leg_mps * dt) &
                          (lat > cfg.cross_leg_ratio * along))

    def _way(self) -> FloatArray | None:
        """The line the target walks along (world frame, unit): its heading while it walks
        (``walking_speed_mps``), else its recent stride (``_recent_stride``), else None. Not
        the stride while it walks: a crosser's foot paired with the target's back leg gives
        a stride across the way."""
        v = self._target.velocity
        speed = float(np.hypot(*v))
        return v / speed if speed >= self._cfg.walking_speed_mps else self._recent_stride()

    def _leashed(self, dets: FloatArray) -> npt.NDArray[np.bool_]:
        """Which (target + other tracks) x ``dets`` pairs the association may make: a track
        started on something that had stood there (``Track.fixed``: a door frame, a chair leg)
        and that has not walked ``isolation_walked_m`` takes no detection within
        ``leg_merge_m`` of the target's prediction that is farther than ``stood_leash_m``
        from where it started. Its gate, grown from an unknown velocity, would otherwise take
        the target's other leg as it passes."""
        cfg = self._cfg
        ok = np.ones((1 + len(self._others), len(dets)), dtype=bool)
        if cfg.stood_leash_m <= 0 or self._state == State.LOST or len(dets) == 0:
            return ok
        by_target = np.hypot(*(dets - self._target.position).T) <= cfg.leg_merge_m
        for i, t in enumerate(self._others, start=1):
            if t.fixed and t.walked_m < cfg.isolation_walked_m:
                away = np.hypot(*(dets - np.asarray(t.origin)).T) > cfg.stood_leash_m
                ok[i] = ~(by_target & away)
        return ok

    def _near_target(self, xy: FloatArray,
                     step: FloatArray | None = None) -> npt.NDArray[np.bool_]:
        """Where the target's other leg may be: while it walks, within ``spawn_clear_m`` along
        its heading or its last stride (``_recent_stride``) and ``leg_lateral_m`` across it (legs
        part along the way one faces), else within ``spawn_still_m`` (and, with
        ``still_stride_cut``, ``leg_lateral_m`` across a recent stride if it walked in the
        last ``stride_memory_s``); and, when one leg at
        ``step`` measured it, within ``spawn_step_m`` of that leg (the turn's first step)."""
        cfg = self._cfg
        pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        rel = pts - self._target.position
        v = self._target.velocity
        speed = float(np.hypot(*v))
        if speed < cfg.walking_speed_mps:
            out = np.asarray(np.hypot(*rel.T) <= cfg.spawn_still_m)
            stride = self._recent_stride() if cfg.still_stride_cut and self._walked_lately() \
                else None
            if stride is not None:  # slowed in the filter, its legs still part along its way
                out &= across(rel, stride) <= cfg.leg_lateral_m
        else:
            axes = [(v / speed, cfg.leg_lateral_m)]
            stride = self._recent_stride()
            if stride is not None:
                axes.append((stride, cfg.stride_lateral_m))
            out = np.zeros(len(rel), dtype=bool)
            for h, lateral in axes:
                along = np.abs(rel @ h)
                out |= (along <= cfg.spawn_clear_m) & (across(rel, h) <= lateral)
        if step is not None and cfg.spawn_step_m > 0:
            out |= np.hypot(*(pts - step).T) <= cfg.spawn_step_m
        return out

    def _walked_lately(self) -> bool:
        """Whether the target walked (``walking_speed_mps``) in the last ``stride_memory_s``."""
        return self._walked_ns is not None and \
            self._stamp_ns - self._walked_ns <= round(self._cfg.stride_memory_s * 1e9)

    def _catch_up(self, tracks: list[Track], dets: FloatArray, free: list[int],
                  stamp_ns: int) -> list[int]:
        """Let the tracks that missed this scan take free legs near their prediction
        (``track_catch_up``), nearest pairs first, each at most one; ``tracks`` is updated in
        place. The free detections left, where new tracks start."""
        cfg = self._cfg
        if not cfg.track_catch_up or cfg.spawn_step_m <= 0 or not free:
            return free
        late = [k for k, t in enumerate(tracks) if t.last_seen_ns < stamp_ns
                and t.hits >= max(cfg.confirm_hits, 1) and not self._stood(t)]
        if not late:
            return free
        pred = np.array([tracks[k].state.position for k in late])
        d = np.hypot(*(pred[:, None, :] - dets[free][None, :, :]).transpose(2, 0, 1))
        left = list(free)
        for flat in np.argsort(d, axis=None, kind="stable"):
            a, b = divmod(int(flat), len(free))
            if d[a, b] > cfg.spawn_step_m:
                break
            k, j = late[a], free[b]
            if j in left and tracks[k].last_seen_ns < stamp_ns:
                t = tracks[k]
                tracks[k] = t.measured(t.state.update(dets[j], cfg.meas_std_m), stamp_ns)
                left.remove(j)
        return left

    def _new_track(self, xy: FloatArray, stamp_ns: int) -> Track:
        """A person track started on a detection at ``xy`` (world frame), with the next id."""
        cfg = self._cfg
        t = Track(self._next_id, CvState.start(xy, cfg.meas_std_m, cfg.init_vel_std_mps),
                  stamp_ns, origin=(float(xy[0]), float(xy[1])), born_ns=stamp_ns,
                  fixed=self._fixed(xy),
                  born_from_target_m=float(np.hypot(*(np.asarray(xy) - self._target.position))))
        self._next_id += 1
        return t

    def _isolated(self) -> bool:
        """No other person track seen in the last ``track_max_coast_s`` within
        ``isolation_m``, unless it has stood (``_stood``): a door frame or a chair leg near
        the target is no one to tell it from."""
        cfg = self._cfg
        here = self._target.position
        recent = self._stamp_ns - round(cfg.track_max_coast_s * 1e9)
        return all(float(np.hypot(*(t.state.position - here))) >= cfg.isolation_m
                   for t in self._others if t.last_seen_ns >= recent and not self._stood(t))

    def _stood(self, t: Track) -> bool:
        """Whether track ``t`` is older than ``stood_s``, or started on something that had
        stood there (``Track.fixed``), and has not walked ``isolation_walked_m`` from where it
        started: a walking person's leg stands still for about half a stride, never for a
        second."""
        cfg = self._cfg
        return (t.fixed or self._stamp_ns - t.born_ns >= round(cfg.stood_s * 1e9)) and \
            t.walked_m < cfg.isolation_walked_m

    def _tracks(self) -> tuple[PersonTrack, ...]:
        rot_t = self._rotation().T
        out = []
        for tid, s, conf in [(TARGET_ID, self._target, 1.0)] + [
                (t.track_id, t.state, min(1.0, t.hits / 5.0)) for t in self._others]:
            xy = self._laser(s.position)[0]
            v = rot_t @ s.velocity
            out.append(PersonTrack(tid, (float(xy[0]), float(xy[1])), (float(v[0]), float(v[1])),
                                   is_target=tid == TARGET_ID, confidence=conf))
        return tuple(out)

    def _gate(self) -> Gate:
        c, cov = self._in_laser(self._target)
        return Gate((float(c[0]), float(c[1])),
                    ((float(cov[0, 0]), float(cov[0, 1])), (float(cov[1, 0]), float(cov[1, 1]))),
                    self._gate_chi2)

    # ------------------------------------------------------------------ camera

    def _update_camera(self, bgr: ImageArray | None) -> Box | None:
        """The camera TrackerMIL's box C_tau (clipped), and its histogram; None without one."""
        self._tau_hist = None
        if bgr is None or self._hs is None:
            return None
        rect = self._mil.update(bgr)
        box = None if rect is None else clip_box(rect, bgr.shape[1], bgr.shape[0])
        if box is not None:
            self._tau_hist = self._hs.hist(box)
        return box

    def _start_camera(self, bgr: ImageArray, box: Box) -> Box | None:
        """Start TrackerMIL on ``box``, shrinking it towards the torso while OpenCV refuses it."""
        for _ in range(self._cfg.init_shrink_tries + 1):
            if self._mil.start(bgr, box):
                return box
            box = shrunk(box, self._cfg.init_shrink)
        return None

    def _refresh_camera(self, bgr: ImageArray | None, c_p: Box | None) -> bool:
        """While isolated and confident: blend S towards C_p and restart the camera tracker."""
        if bgr is None or self._hs is None or c_p is None:
            return False
        if self._s_hist is not None:
            r = self._cfg.s_refresh_rate
            self._s_hist = (1.0 - r) * self._s_hist + r * self._hs.hist(c_p)
        return self._start_camera(bgr, c_p) is not None

    # ------------------------------------------------------------------ init

    def _initialise(self, frame: Frame, bgr: ImageArray | None, found: Detections) -> TrackStep:
        """Start on the nearest person detection in alg1's initial sector and range (a leg
        detection first), else, once ``init_wait_s`` has passed, on alg1's nearest object;
        every other eligible detection starts a track. The target is followed by its legs when
        its detection is a leg."""
        cfg = self._cfg
        self._stamp_ns = frame.stamp_ns
        if self._first_ns is None:
            self._first_ns = frame.stamp_ns
        dets_l = found.xy
        rng = np.hypot(dets_l[:, 0], dets_l[:, 1]) if len(found) else np.zeros(0)
        bearing = np.abs(np.arctan2(dets_l[:, 1], dets_l[:, 0])) if len(found) else np.zeros(0)
        sector = (bearing <= math.radians(cfg.init.init_sector_deg)) & \
            (rng <= cfg.init.init_max_range_m)
        person = -1
        for want in (sector & found.leg, sector):
            if want.any():
                person = int(np.flatnonzero(want)[np.argmin(rng[want])])
                break
        if person >= 0:
            centroid = dets_l[person]
        else:
            waited = frame.stamp_ns - self._first_ns >= round(cfg.init_wait_s * 1e9)
            found_c = nearest_object(frame.scan, cfg.init) if waited else None
            if found_c is None:
                return TrackStep(frame.index, frame.stamp_ns, State.INIT,
                                 camera_used=self._hs is not None)
            centroid = found_c
        self._legs = person >= 0 and bool(found.leg[person])
        dets = self._world(dets_l)
        assert self._img is not None
        self._odom = frame.pose is not None
        goal_a = round_px(laser_to_px(centroid, cfg.lrf))[0]
        goal = (int(goal_a[0]), int(goal_a[1]))
        self._ref = patch_features(patch_stack(self._img, [goal], cfg.lrf.d), self._rho_cfg)
        here = self._world(centroid.reshape(1, 2))[0]
        self._target = CvState.start(here, cfg.meas_std_m, cfg.init_vel_std_mps)
        self._last_seen_ns = frame.stamp_ns
        c_p = sized_boxes(np.asarray([goal]), self._rig, cfg).box(0)
        sample, c_tau = None, None
        self._s_hist = None
        if bgr is not None and self._hs is not None and c_p is not None:
            c_tau = self._start_camera(bgr, c_p)
            s_box = c_tau if c_tau is not None else c_p
            sample = crop(bgr, s_box).copy()
            self._s_hist = self._hs.hist(s_box)
        free = nearest(dets, here.reshape(1, 2), cfg.leg_merge_m) < 0
        if self._legs:
            free &= found.leg
        self._others = []
        self._next_id = TARGET_ID + 1
        for xy in dets[free]:
            self._others.append(self._new_track(xy, frame.stamp_ns))
        self._state = State.TRACKING
        n1, n2, n3, n4, n5 = (float(v) for v in self._ref.n[0])
        return TrackStep(
            frame.index, frame.stamp_ns, State.TRACKING,
            target_xy_m=(float(centroid[0]), float(centroid[1])), target_px=goal, min_rho=0.0,
            reference=self._reference(), chosen=Features(n1, n2, n3, n4, n5, 0.0, 0.0),
            c_p=c_p, c_tau=c_tau, camera_used=self._s_hist is not None, events=(Event.INIT,),
            sample=sample, lrf_box=lrf_box(goal, cfg.lrf.d), tracks=self._tracks(),
            gate=self._gate(),
        )

    def _reference(self) -> Features:
        assert self._ref is not None
        n1, n2, n3, n4, n5 = (float(v) for v in self._ref.n[0])
        return Features(n1, n2, n3, n4, n5)


#: Reason codes of ``FusionTracker._reasons``; the tests are applied in the order GATE,
#: OTHER_TRACK, NO_PERSON, RHO, APPEARANCE.
REASONS = (Rejection.ACCEPTED, Rejection.GATE, Rejection.OTHER_TRACK, Rejection.RHO,
           Rejection.APPEARANCE, Rejection.NO_PERSON)
