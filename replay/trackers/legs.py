"""``legs``: the laser-only leg detector and tracker after Leigh et al. (ICRA 2015).

Written from the paper's description (Leigh, Pineau, Olmedo, Zhang, "Person Tracking and
Following with 2D Laser Scanners"); every parameter is a field of ``[legs]``
(:class:`replay.legs_config.LegsConfig`).

Per scan:

1. **Clusters** (:func:`replay.trackers.leg_features.cluster_legs`): valid returns within
   ``cluster_join_m`` of a cluster's point join it; at least ``min_points``, within
   ``max_detect_range_m``.
2. **P(leg)** of each cluster from its 17 features, by the random forest (shipped, or ``model``).
3. **Leg tracks**: one constant-velocity Kalman filter each, state (x, y, vx, vy) in the odom
   frame (the laser's own frame moved by the robot's pose; without a pose, base_footprint: the
   robot is taken as still). Prediction with white-acceleration noise ``accel_std_mps2``.
4. **Global nearest neighbour**: clusters with P(leg) >= ``match_min_p`` are assigned to
   predicted tracks by ``scipy.optimize.linear_sum_assignment`` on the squared Mahalanobis
   distance d^2 = r^T S^-1 r (r the centroid's residual, S = H P H^T + R), gated at
   ``gate_chi2`` and ``gate_max_m``.
5. **Confidence and deletion**: c <- (1 - g) c + g p with p the matched cluster's P(leg), or 0
   when the track went unmatched; a track is deleted when c < ``min_confidence`` or its
   position standard deviation exceeds ``max_std_m``. Unmatched clusters with
   P(leg) >= ``new_track_min_p`` start tracks, except in static cells of the grid (7).
6. **People**: two unpaired leg tracks closer than ``max_pair_dist_m`` whose midpoint then
   moves ``pair_travel_m`` (net displacement, so a still object never gets there through
   noise) become a person, unless either stands in a static cell. Each free leg belongs to the
   candidate pair with the smallest mean gap since the two came together, so a leg waits for
   its best partner. A person keeps its id while
   one of its legs lives; a person left with one leg takes the nearest unpaired leg within
   ``max_pair_dist_m`` at once; legs that drift farther apart than that split, the one
   farther from the person leaving. Its position is the mean of its legs.
7. **Local occupancy grid** of non-person points: every return not in a cluster of a person's
   leg adds ``grid_hit_logodds`` to its cell, every cell a beam crosses before its return adds
   ``grid_free_logodds`` (clamped at +-``grid_clamp_logodds``); the crossed cells are the
   filled scan polygon. Cells at or above
   ``static_occupied_p`` are static: a table leg or pillar seen for about a second never
   starts a track or a person there. The grid is updated after the decisions of the scan, so
   it holds the evidence of earlier scans only; it is re-centred on the robot as it drives.
8. **Target**: while there is none, the person track nearest to the laser with
   |bearing| <= ``init.init_sector_deg`` and range <= ``init.init_max_range_m`` (alg1's init
   rule; for the first target also one whose legs were first seen together there, since a
   person is declared only after walking) becomes the target: state ``tracking``, event
   ``init`` the first time and
   ``reacquired`` after a loss. Its identity is then followed; when its person track is
   deleted the step says ``lost`` (event ``lost``), and the init rule is tried again from the
   next scan on (state ``lost`` until it finds one).

TrackStep (a :class:`LegsStep`):

- ``target_xy_m``/``target_px``: the target person's position (laser frame / LRF_img pixel).
- ``candidates_px``/``candidates_rho``: every person track; their "rho" is the **association
  cost** of the scan: the mean d^2 (4.) of the person's legs that were matched, NaN when none was
  (the person coasted). ``min_rho`` is the target's. Lower is a closer fit; it shares no scale
  with alg1's rho.
- ``tracks``: a PersonTrack per person, the target flagged, confidence = mean of its legs'.
- The LegsStep extras (clusters, P(leg), leg tracks, the grid) are for the viewer.

Where the published description is unclear, and what was chosen here:

- Clustering: "within 0.13 m of a cluster" is read as within 0.13 m of any of its points among
  the next ``cluster_window_beams`` valid beams (a neighbourhood search, not all pairs).
- Confidence: the paper keeps a per-track confidence from the detections and deletes below a
  threshold without a formula; the running average above is ours.
- The occupancy grid blocks the start of tracks and people in long-occupied cells; how the
  paper thresholds "free space" for a new track (unknown cells) is not given: unknown cells do
  not block here, so a person standing in front at the first scan can be found.
- A still person (not walking ``pair_travel_m``) is not a person track: the method finds people
  by legs that move together. The robot following a person who waits is unaffected, since the
  target's identity is kept once found.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
from scipy.optimize import linear_sum_assignment

from replay.errors import ConfigError
from replay.legs_config import LegsConfig
from replay.lrf_image import laser_to_px, round_px
from replay.rig import Rig
from replay.trackers.base import Event, PersonTrack, State, TrackStep, register
from replay.trackers.leg_features import LegClusters, cluster_legs, scan_features
from replay.types import FloatArray, Frame, Scan

IntArray = npt.NDArray[np.int64]
_BIG = 1e9


@dataclass(frozen=True)
class LegTrackView:
    """One leg track as the viewer sees it (laser frame)."""

    track_id: int
    xy_m: tuple[float, float]
    velocity_mps: tuple[float, float]
    confidence: float
    #: The person it belongs to, or -1.
    person_id: int
    #: The cluster it was matched to at this scan, or -1.
    cluster: int


def _empty_f() -> FloatArray:
    return np.zeros(0, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class LegsStep(TrackStep):
    """A TrackStep with what the leg tracker saw, for the viewer and training."""

    clusters: LegClusters | None = None
    #: P(leg) of each cluster.
    p_leg: FloatArray = field(default_factory=_empty_f)
    legs: tuple[LegTrackView, ...] = ()
    #: Clusters matched to the target's legs at this scan.
    target_clusters: tuple[int, ...] = ()
    #: The occupancy grid as P(occupied) * 255, rows along odom x, columns along odom y; only
    #: every ``grid_snapshot_every`` scans (None otherwise).
    grid: npt.NDArray[np.uint8] | None = None
    #: Odom position of the grid's cell (0, 0) corner, and the cell size.
    grid_origin_xy_m: tuple[float, float] = (0.0, 0.0)
    grid_res_m: float = 0.05


@dataclass
class _Person:
    pid: int
    legs: list[int]
    #: Odom position: the mean of its legs'.
    xy: tuple[float, float]
    #: Laser-frame midpoint of its legs when they were first seen together (the init rule's
    #: second chance: a person declared only after walking may have walked out of its range).
    first_laser: tuple[float, float] = (math.nan, math.nan)


class _Grid:
    """A square log-odds grid in the odom frame, re-centred on the robot by whole cells."""

    def __init__(self, cfg: LegsConfig, centre: FloatArray) -> None:
        self.cfg = cfg
        self.res = cfg.grid_res_m
        self.n = round(cfg.grid_side_m / self.res)
        self.logodds = np.zeros((self.n, self.n), dtype=np.float32)
        self.origin = np.floor(centre / self.res) * self.res - self.n * self.res / 2.0
        self.static_logodds = math.log(cfg.static_occupied_p / (1.0 - cfg.static_occupied_p))
        # P(occupied) * 255 of log-odds quantised to 1/32: the grid image by table look-up
        self._q = 32.0
        k = np.arange(-int(cfg.grid_clamp_logodds * self._q) - 1,
                      int(cfg.grid_clamp_logodds * self._q) + 2)
        self._lut = np.round(255.0 / (1.0 + np.exp(-k / self._q))).astype(np.uint8)
        self._lut_off = -int(k[0])
        #: the log-odds steps of a free and of a hit cell, in the grid's own dtype
        self._free_step = np.float32(cfg.grid_free_logodds)
        self._hit_step = np.float32(cfg.grid_hit_logodds)

    def recentre(self, centre: FloatArray) -> None:
        (cx, cy), (ox, oy) = centre.tolist(), self.origin.tolist()
        half = self.n * self.res / 2.0
        # round() halves to even, as np.round does
        di, dj = round((cx - (ox + half)) / self.res), round((cy - (oy + half)) / self.res)
        if max(abs(di), abs(dj)) * self.res < self.cfg.grid_side_m / 4.0:
            return
        shift = np.array([di, dj], dtype=np.float64)
        out = np.zeros_like(self.logodds)
        n = self.n
        src = self.logodds[max(0, di):n + min(0, di), max(0, dj):n + min(0, dj)]
        out[max(0, -di):max(0, -di) + src.shape[0], max(0, -dj):max(0, -dj) + src.shape[1]] = src
        self.logodds = out
        self.origin = self.origin + shift * self.res

    def cells(self, xy: FloatArray) -> tuple[IntArray, npt.NDArray[np.bool_]]:
        """Flat cell index of (N, 2) odom points and whether each is inside."""
        ij = np.floor((np.asarray(xy).reshape(-1, 2) - self.origin) / self.res).astype(np.int64)
        inside = np.all((ij >= 0) & (ij < self.n), axis=1)
        return ij[:, 0] * self.n + ij[:, 1], inside

    def static(self, xy: FloatArray) -> npt.NDArray[np.bool_]:
        flat, inside = self.cells(xy)
        out = np.zeros(len(flat), dtype=bool)
        out[inside] = self.logodds.reshape(-1)[flat[inside]] >= self.static_logodds
        return out

    def update(self, origin: FloatArray, points: FloatArray, beams: IntArray,
               hits: npt.NDArray[np.bool_]) -> None:
        """One scan from ``origin``: the returns at ``hits`` are hits, the area the beams crossed
        is free.

        The free area is the scan polygon (the origin, then the returns in beam order, back to
        the origin across every run of invalid beams) filled with OpenCV, less the cells of the
        returns (no evidence: the polygon's edge runs there): one raster fill instead of a walk
        along every beam. Free cells only fall and hit cells only rise, so each side needs only
        its own end of the clamp.
        """
        n_pts = len(points)
        if n_pts == 0:
            return
        # the polygon: part k (a run of consecutive valid beams) goes between two origins
        part = np.zeros(n_pts, dtype=np.int64)
        np.cumsum(np.diff(beams) > 1, out=part[1:])
        n_parts = int(part[-1]) + 1
        poly = np.empty((n_pts + 2 * n_parts, 2))
        poly[:] = (origin - self.origin) / self.res
        scaled = (points - self.origin) / self.res
        poly[np.arange(n_pts) + 2 * part + 1] = scaled
        fixed = np.round(poly[:, ::-1] * 16.0).astype(np.int32)  # (x=col, y=row), 4 bits
        vertices = fixed.reshape(-1, 1, 2)
        mask = np.zeros((self.n, self.n), dtype=np.uint8)
        cv2.fillPoly(mask, [vertices], 1, lineType=cv2.LINE_8, shift=4)
        # cells of the returns, as cells() computes them
        ij = np.floor(scaled).astype(np.int64)
        inside = (ij.view(np.uint64) < self.n).all(axis=1)  # a negative index wraps: outside
        flat = ij[:, 0] * self.n + ij[:, 1]
        mask.reshape(-1)[flat[inside]] = 0
        clamp = self.cfg.grid_clamp_logodds
        # the fill lies within its vertices' bounding box (in 1/16 cells; a cell of margin)
        x, y, w, h = cv2.boundingRect(vertices)
        r0, r1 = max(0, (y >> 4) - 1), min(self.n, ((y + h) >> 4) + 2)
        c0, c1 = max(0, (x >> 4) - 1), min(self.n, ((x + w) >> 4) + 2)
        free = mask[r0:r1, c0:c1].view(bool)
        box = self.logodds[r0:r1, c0:c1]
        box[free] = np.maximum(box[free] + self._free_step, -clamp)
        # a cell hit twice gets one step: its new value is computed once from the old one
        hit = flat[inside & hits]
        lo = self.logodds.reshape(-1)
        lo[hit] = np.minimum(lo[hit] + self._hit_step, clamp)

    def image(self) -> npt.NDArray[np.uint8]:
        q = np.rint(self.logodds * self._q).astype(np.int64) + self._lut_off
        return self._lut[q]


def _inv2(s: FloatArray) -> FloatArray:
    """Inverses of a stack of 2 x 2 matrices (T, 2, 2), by the adjugate."""
    a, b, c, d = s[:, 0, 0], s[:, 0, 1], s[:, 1, 0], s[:, 1, 1]
    out = np.empty_like(s)
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1] = d, -b, -c, a
    out /= (a * d - b * c)[:, None, None]
    return out


@register("legs")
class LegsTracker:
    """Leg detection (random forest), Kalman leg tracks, people from leg pairs (module doc)."""

    name = "legs"

    def __init__(self) -> None:
        self._cfg = LegsConfig()

    def reset(self, rig: Rig, config: Any, *, seed: int = 0) -> None:
        """Forget everything and load the classifier; ``seed`` is unused (no randomness)."""
        from replay.legs_model import load_model

        if not isinstance(config, LegsConfig):
            raise ConfigError(f"legs needs a LegsConfig, got {type(config).__name__}")
        self._cfg = config
        self._rig = rig
        self._forest = load_model(config.model).forest
        self._ids = np.zeros(0, dtype=np.int64)
        self._x = np.zeros((0, 4))
        self._p = np.zeros((0, 4, 4))
        self._conf = np.zeros(0)
        self._next_leg = 0
        self._next_person = 0
        self._people: dict[int, _Person] = {}
        self._leg_person: dict[int, int] = {}
        #: Candidate pairs of free legs: midpoint when they came together (odom, and laser
        #: frame then), sum of gaps, scans.
        self._pair_start: dict[tuple[int, int], tuple[tuple[float, float], tuple[float, float],
                                                      float, int]] = {}
        self._grid: _Grid | None = None
        self._last_ns: int | None = None
        self._target: int | None = None
        self._ever = False
        r = config.meas_std_m**2
        self._r = np.diag([r, r])
        self._laser_affine: tuple[FloatArray, FloatArray] | None = None
        self._a = self._a_inv = np.eye(2)
        self._b = np.zeros(2)
        self._rot_t = np.eye(2)
        self._kalman_dt: float | None = None
        self._trig: tuple[tuple[float, float, int], FloatArray] | None = None

    # ------------------------------------------------------------------ frames

    def _frame_maps(self, frame: Frame) -> None:
        """The laser-plane -> odom map of this frame as ``xy @ a.T + b`` (and its inverse), the
        rig's laser pose composed with the robot's pose once, instead of both per call."""
        if self._laser_affine is None:
            # Rig.laser_to_base of laser-plane points (z = 0), keeping x and y
            t = self._rig.laser_in_base
            self._laser_affine = (t.rotation[:2, :2].copy(), t.translation[:2].copy())
        a, b = self._laser_affine
        pose = frame.pose
        if pose is not None:
            c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
            (a00, a01), (a10, a11) = a.tolist()
            b0, b1 = b.tolist()
            a = np.array([[c * a00 - s * a10, c * a01 - s * a11],
                          [s * a00 + c * a10, s * a01 + c * a11]])
            b = np.array([c * b0 - s * b1 + pose.x_m, s * b0 + c * b1 + pose.y_m])
        self._a, self._b = a, b
        (a00, a01), (a10, a11) = a.tolist()
        det = a00 * a11 - a01 * a10
        self._a_inv = np.array([[a11 / det, -a01 / det], [-a10 / det, a00 / det]])
        yaw = self._rig.laser_in_base.yaw_rad + (pose.yaw_rad if pose else 0.0)
        c, s = math.cos(yaw), math.sin(yaw)
        #: odom -> laser rotation of row vectors: v @ _rot_t = (c vx + s vy, -s vx + c vy)
        self._rot_t = np.array([[c, -s], [s, c]])
        #: a Kalman state row (x, y, vx, vy) in odom -> position and velocity in the laser frame
        self._m4 = np.zeros((4, 4))
        self._m4[:2, :2] = self._a_inv.T
        self._m4[2:, 2:] = self._rot_t
        self._off4 = np.zeros(4)
        self._off4[:2] = -(self._b @ self._a_inv.T)

    def _to_odom(self, xy_laser: FloatArray) -> FloatArray:
        return np.asarray(xy_laser @ self._a.T + self._b, dtype=np.float64)

    # ------------------------------------------------------------------ Kalman

    def _predict(self, dt: float) -> None:
        if dt != self._kalman_dt:  # recordings mostly keep one scan period: made once
            f = np.eye(4)
            f[0, 2] = f[1, 3] = dt
            q = self._cfg.accel_std_mps2**2
            g = np.array([[dt * dt / 2, 0], [0, dt * dt / 2], [dt, 0], [0, dt]])
            self._kalman_dt, self._f, self._q = dt, f, q * (g @ g.T)
        f = self._f
        self._x = self._x @ f.T
        self._p = f @ self._p @ f.T + self._q

    def _costs(self, cents: FloatArray) -> FloatArray:
        """(T, M) squared Mahalanobis distances, gated entries at _BIG."""
        if len(self._ids) == 0 or len(cents) == 0:
            return np.full((len(self._ids), len(cents)), _BIG)
        s_inv = _inv2(self._p[:, :2, :2] + self._r)
        res = cents[None, :, :] - self._x[:, None, :2]
        rx, ry = res[..., 0], res[..., 1]
        d2 = (s_inv[:, 0, 0, None] * rx * rx + (s_inv[:, 0, 1] + s_inv[:, 1, 0])[:, None] * rx * ry
              + s_inv[:, 1, 1, None] * ry * ry)
        far = np.hypot(rx, ry) > self._cfg.gate_max_m
        return np.where((d2 > self._cfg.gate_chi2) | far, _BIG, d2)

    def _update(self, rows: IntArray, z: FloatArray) -> None:
        if len(rows) == 0:
            return
        p = self._p[rows]
        k = p[:, :, :2] @ _inv2(p[:, :2, :2] + self._r)
        x = self._x[rows]
        self._x[rows] = x + (k @ (z - x[:, :2])[:, :, None])[:, :, 0]
        self._p[rows] = p - k @ p[:, :2, :]  # (I - K H) P with H = [I 0]

    # ------------------------------------------------------------------ step

    def _valid_points(self, scan: Scan) -> tuple[IntArray, FloatArray]:
        """The valid beams and their laser-frame points (``scan.points_xy[valid]``), with the
        beams' cos and sin kept while the beam layout stays the same."""
        valid = np.flatnonzero(scan.valid)
        if "points_xy" in scan.__dict__:  # already made for another tracker
            return valid, scan.points_xy[valid]
        key = (scan.angle_min, scan.angle_increment, scan.ranges_m.size)
        if self._trig is None or self._trig[0] != key:
            angles = scan.angles
            self._trig = (key, np.stack([np.cos(angles), np.sin(angles)], axis=1))
        return valid, scan.ranges_m[valid, None] * self._trig[1][valid]

    def step(self, frame: Frame) -> LegsStep:
        cfg = self._cfg
        scan = frame.scan
        dt = 0.1 if self._last_ns is None else min(1.0, max(1e-3, (
            frame.stamp_ns - self._last_ns) / 1e9))
        self._last_ns = frame.stamp_ns
        self._frame_maps(frame)
        valid, valid_xy = self._valid_points(scan)
        clusters = cluster_legs(scan, join_m=cfg.cluster_join_m,
                                window_beams=cfg.cluster_window_beams,
                                min_points=cfg.min_points, max_range_m=cfg.max_detect_range_m,
                                points_xy=valid_xy, valid_beams=valid)
        p_leg = self._forest.predict(scan_features(scan, clusters))
        cents = self._to_odom(clusters.centroids_xy_m)
        origin = self._b
        if self._grid is None:
            self._grid = _Grid(cfg, origin)
        self._grid.recentre(origin)

        # predict, associate, update
        self._predict(dt)
        cost = self._costs(cents)
        cost[:, p_leg < cfg.match_min_p] = _BIG
        matched_cluster = np.full(len(self._ids), -1, dtype=np.int64)
        leg_cost = np.full(len(self._ids), np.nan)
        if cost.size:
            rows, cols = linear_sum_assignment(cost)
            ok = cost[rows, cols] < _BIG
            rows, cols = rows[ok], cols[ok]
            matched_cluster[rows] = cols
            leg_cost[rows] = cost[rows, cols]
            self._update(rows.astype(np.int64), cents[cols])
        g = cfg.confidence_gain
        p_match = np.append(p_leg, 0.0)[matched_cluster]  # unmatched (-1): the appended 0
        self._conf = (1.0 - g) * self._conf + g * p_match

        # delete
        std = np.sqrt(np.maximum(self._p[:, 0, 0], self._p[:, 1, 1]))
        alive = (self._conf >= cfg.min_confidence) & (std <= cfg.max_std_m)
        dead = set(self._ids[~alive].tolist())
        if dead:
            self._keep(alive)
            matched_cluster, leg_cost = matched_cluster[alive], leg_cost[alive]

        # new tracks
        used = set(matched_cluster[matched_cluster >= 0].tolist())
        fresh = [m for m, p in enumerate(p_leg.tolist())
                 if m not in used and p >= cfg.new_track_min_p]
        if fresh:
            fresh_a = np.asarray(fresh, dtype=np.int64)
            fresh_a = fresh_a[~self._grid.static(cents[fresh_a])]
            self._spawn(cents[fresh_a], p_leg[fresh_a])
            matched_cluster = np.concatenate([matched_cluster, fresh_a])
            leg_cost = np.concatenate([leg_cost, np.full(len(fresh_a), np.nan)])

        self._update_people(dead)

        # the grid: every return not in a cluster of a person's leg is a hit
        person_clusters = [c for tid, c in zip(self._ids.tolist(), matched_cluster.tolist(),
                                               strict=True)
                           if c >= 0 and tid in self._leg_person]
        if len(valid):
            pts = self._to_odom(valid_xy)
            if person_clusters:
                in_person = np.zeros(len(clusters) + 1, dtype=bool)
                in_person[np.asarray(person_clusters) + 1] = True
                hits = ~in_person[clusters.labels[valid] + 1]
            else:
                hits = np.ones(len(valid), dtype=bool)
            self._grid.update(origin, pts, valid, hits)

        return self._output(frame, clusters, p_leg, matched_cluster, leg_cost)

    def _keep(self, alive: npt.NDArray[np.bool_]) -> None:
        self._ids, self._x = self._ids[alive], self._x[alive]
        self._p, self._conf = self._p[alive], self._conf[alive]

    def _spawn(self, xy: FloatArray, p: FloatArray) -> None:
        n = len(xy)
        if n == 0:
            return
        cfg = self._cfg
        ids = np.arange(self._next_leg, self._next_leg + n, dtype=np.int64)
        self._next_leg += n
        x = np.column_stack([xy, np.zeros((n, 2))])
        cov = np.diag([cfg.meas_std_m**2] * 2 + [cfg.init_vel_std_mps**2] * 2)
        self._ids = np.concatenate([self._ids, ids])
        self._x = np.vstack([self._x, x])
        self._p = np.concatenate([self._p, np.broadcast_to(cov, (n, 4, 4))])
        self._conf = np.concatenate([self._conf, p])

    # ------------------------------------------------------------------ people

    def _update_people(self, dead: set[int]) -> None:
        cfg = self._cfg
        assert self._grid is not None
        # plain floats: a handful of legs, so numpy per pair would cost more than the arithmetic
        pos = dict(zip(self._ids.tolist(), map(tuple, self._x[:, :2].tolist()), strict=True))

        def dist(p: tuple[float, float], q: tuple[float, float]) -> float:
            return math.hypot(p[0] - q[0], p[1] - q[1])

        for pid in sorted(self._people):
            person = self._people[pid]
            person.legs = [leg for leg in person.legs if leg not in dead]
            if len(person.legs) == 2:
                a, b = person.legs
                if dist(pos[a], pos[b]) > cfg.max_pair_dist_m:
                    far = max(person.legs, key=lambda leg: dist(pos[leg], person.xy))
                    person.legs.remove(far)
            if not person.legs:
                del self._people[pid]
        self._leg_person = {leg: pid for pid, p in self._people.items() for leg in p.legs}
        unpaired = [t for t in sorted(pos) if t not in self._leg_person]
        # a person left with one leg takes the nearest free leg at once
        for pid in sorted(self._people):
            person = self._people[pid]
            if len(person.legs) != 1:
                continue
            own = pos[person.legs[0]]
            best = min(unpaired, key=lambda t: dist(pos[t], own), default=None)
            if best is not None and dist(pos[best], own) <= cfg.max_pair_dist_m:
                person.legs.append(best)
                unpaired.remove(best)
                self._leg_person[best] = pid
        # candidate pairs of free legs: a person once their midpoint has moved far enough
        alive_pairs: dict[tuple[int, int], tuple[tuple[float, float], tuple[float, float],
                                                 float, int]] = {}
        m, off = self._m4[:2, :2], self._off4[:2]
        ranked = []
        for i, a in enumerate(unpaired):
            pa = pos[a]
            for b in unpaired[i + 1:]:
                pb = pos[b]
                gap = dist(pa, pb)
                if gap > cfg.max_pair_dist_m:
                    continue
                mid = ((pa[0] + pb[0]) / 2.0, (pa[1] + pb[1]) / 2.0)
                first = self._pair_start.get((a, b))
                if first is None:
                    seen = (mid[0] * m[0, 0] + mid[1] * m[1, 0] + off[0],
                            mid[0] * m[0, 1] + mid[1] * m[1, 1] + off[1])
                    first = (mid, seen, 0.0, 0)
                start, seen, gap_sum, n = first
                alive_pairs[(a, b)] = (start, seen, gap_sum + gap, n + 1)
                moved = dist(mid, start) >= cfg.pair_travel_m
                ranked.append(((gap_sum + gap) / (n + 1), a, b, moved))
        self._pair_start = alive_pairs
        # Each free leg goes to the candidate pair that stayed closest on average (two people
        # side by side come within max_pair_dist_m too, a person's own legs stay closer); a
        # pair becomes a person once it has moved far enough, so a leg waits for its best
        # partner rather than taking the first pair that moved.
        taken: set[int] = set()
        for _, a, b, moved in sorted(ranked):
            if a in taken or b in taken:
                continue
            taken.update((a, b))
            if not moved or self._grid.static(np.array([pos[a], pos[b]])).any():
                continue
            pid = self._next_person
            self._next_person += 1
            self._people[pid] = _Person(pid, [a, b], (0.0, 0.0), alive_pairs[(a, b)][1])
            self._leg_person[a] = self._leg_person[b] = pid
            self._pair_start.pop((a, b), None)
        for person in self._people.values():
            legs = [pos[leg] for leg in person.legs]
            person.xy = (sum(p[0] for p in legs) / len(legs), sum(p[1] for p in legs) / len(legs))

    # ------------------------------------------------------------------ output

    def _output(self, frame: Frame, clusters: LegClusters, p_leg: FloatArray,
                matched: IntArray, leg_cost: FloatArray) -> LegsStep:
        cfg = self._cfg
        row = {t: i for i, t in enumerate(self._ids.tolist())}
        pids = sorted(self._people)
        # every leg track's position and velocity in the laser frame, by one product; a person
        # is the mean of its one or two legs (plain floats: (a + b) / 2 as numpy's mean)
        legs_l = (self._x @ self._m4 + self._off4).tolist()
        idx_p = [[row[leg] for leg in self._people[pid].legs] for pid in pids]
        mean_p = [[sum(legs_l[i][j] for i in idx) / len(idx) for j in range(4)] for idx in idx_p]
        xy_p = np.array([q[:2] for q in mean_p]) if pids else np.zeros((0, 2))
        events: list[Event] = []
        state = State.TRACKING
        if self._target is not None and self._target not in self._people:
            self._target = None
            events.append(Event.LOST)
            state = State.LOST
        elif self._target is None:
            self._target = self._choose(pids, xy_p)
            if self._target is None:
                state = State.LOST if self._ever else State.INIT
            else:
                events.append(Event.REACQUIRED if self._ever else Event.INIT)
                self._ever = True
        conf = self._conf.tolist()
        costs_all = leg_cost.tolist()
        matched_l = matched.tolist()
        cand_px = (round_px(laser_to_px(xy_p, cfg.lrf)) if pids
                   else np.zeros((0, 2), dtype=np.int64))
        tracks, cand_cost = [], []
        target_xy = target_px = None
        target_cost = float("nan")
        target_clusters: tuple[int, ...] = ()
        for k, (pid, idx, q) in enumerate(zip(pids, idx_p, mean_p, strict=True)):
            finite = [c for c in (costs_all[i] for i in idx) if c == c]
            cost = sum(finite) / len(finite) if finite else float("nan")
            is_target = pid == self._target
            xy = (q[0], q[1])
            tracks.append(PersonTrack(pid, xy, (q[2], q[3]), is_target,
                                      sum(conf[i] for i in idx) / len(idx)))
            cand_cost.append(cost)
            if is_target:
                target_xy, target_cost = xy, cost
                target_px = (int(cand_px[k, 0]), int(cand_px[k, 1]))
                target_clusters = tuple(sorted(matched_l[i] for i in idx if matched_l[i] >= 0))
        legs = [LegTrackView(tid, (q[0], q[1]), (q[2], q[3]), c, self._leg_person.get(tid, -1), mc)
                for tid, q, c, mc in zip(row, legs_l, conf, matched_l, strict=True)]
        assert self._grid is not None
        every = cfg.grid_snapshot_every
        grid = self._grid.image() if every and frame.index % every == 0 else None
        return LegsStep(
            frame.index, frame.stamp_ns, state,
            target_xy_m=target_xy, target_px=target_px, min_rho=target_cost,
            candidates_px=cand_px, candidates_rho=np.asarray(cand_cost, dtype=np.float64),
            events=tuple(events), tracks=tuple(tracks), clusters=clusters, p_leg=p_leg,
            legs=tuple(legs), target_clusters=target_clusters, grid=grid,
            grid_origin_xy_m=(float(self._grid.origin[0]), float(self._grid.origin[1])),
            grid_res_m=self._grid.res,
        )

    def _choose(self, pids: list[int], xy_laser: FloatArray) -> int | None:
        """alg1's init rule over person tracks (laser-frame ``xy_laser``): the nearest in the
        sector and range; before the first init also one whose legs were first seen together
        there (a person is declared only after walking ``pair_travel_m``, maybe out of the
        range: one who stood 1.9 m away and walked off is past 2 m by then). After a loss only
        where the person is now counts."""
        init = self._cfg.init
        sector, reach = math.radians(init.init_sector_deg), init.init_max_range_m

        def inside(x: float, y: float) -> bool:
            return abs(math.atan2(y, x)) <= sector and math.hypot(x, y) <= reach

        best, best_r = None, math.inf
        for pid, (x, y) in zip(pids, xy_laser.tolist(), strict=True):
            r = math.hypot(x, y)
            first = not self._ever and inside(*self._people[pid].first_laser)
            if (inside(x, y) or first) and r < best_r:
                best, best_r = pid, r
        return best
