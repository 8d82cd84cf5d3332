"""The legs tracker on synthetic scans: people from walking leg pairs, static legs, loss, replay."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest
from person_frames import Scene, make_frames

from replay.config import ReplayConfig, load_config
from replay.errors import ConfigError
from replay.legs_config import LegsConfig
from replay.rig import load_profile
from replay.trackers import State, create, names
from replay.trackers.base import Event
from replay.trackers.legs import LegsStep, LegsTracker, _Grid
from replay.types import Frame, Pose2D, Scan, Truth

NS = 1_000_000_000
BEAMS = 683
FOV = math.radians(240.0)
RIG = load_profile("tiago-webcam")
LASER_X = float(RIG.laser_in_base.translation[0])


def cast(origin: np.ndarray, circles: list[tuple[float, float, float]], wall_x_m: float,
         rng: np.random.Generator, noise_m: float = 0.005) -> np.ndarray:
    """Ranges of the 683 beams (robot facing +x) onto circles (x, y, r) and a wall at x."""
    a = -FOV / 2 + FOV / (BEAMS - 1) * np.arange(BEAMS)
    d = np.stack([np.cos(a), np.sin(a)], axis=1)
    best = np.full(BEAMS, np.inf)
    for cx, cy, r in circles:
        oc = origin - np.array([cx, cy])
        b = d @ oc
        disc = b * b - (oc @ oc - r * r)
        with np.errstate(invalid="ignore"):
            t = -b - np.sqrt(disc)
        best = np.where((disc >= 0) & (t > 0) & (t < best), t, best)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (wall_x_m - origin[0]) / d[:, 0]
    best = np.where(np.isfinite(t) & (t > 0) & (t < best), t, best)
    best = best + rng.normal(0.0, noise_m, BEAMS)
    best[best > 5.6] = np.nan
    return best


def frames_of(circles_at: object, n: int, *, robot_x_at: object = None, seed: int = 0,
              truth_at: object = None) -> list[Frame]:
    """Frames at 10 Hz of circles_at(t) -> [(x, y, r)] in odom, the robot at robot_x_at(t)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        t = i * 0.1
        rx = robot_x_at(t) if callable(robot_x_at) else 0.0
        pose = Pose2D(rx, 0.0, 0.0)
        r = cast(np.array([rx + LASER_X, 0.0]), circles_at(t), 5.0, rng)  # type: ignore[operator]
        scan = Scan(i * NS // 10, RIG.laser_frame, -FOV / 2, FOV / (BEAMS - 1), 0.02, 5.6, r)
        truth = Truth(truth_at(t)) if callable(truth_at) else None
        out.append(Frame(i, i * NS // 10, i * NS // 10, scan, None, pose, truth))
    return out


def run(frames: list[Frame], cfg: LegsConfig | None = None) -> list[LegsStep]:
    tracker = create("legs")
    tracker.reset(RIG, cfg or LegsConfig())
    steps = [tracker.step(f) for f in frames]
    assert all(isinstance(s, LegsStep) for s in steps)
    return steps  # type: ignore[return-value]


def walking_legs(t: float, x0: float = 1.3, speed: float = 0.5, y: float = 0.0
                 ) -> list[tuple[float, float, float]]:
    stride = 0.12 * math.sin(2 * math.pi * 0.9 * t)
    x = x0 + speed * t
    return [(x + stride, y + 0.11, 0.06), (x - stride, y - 0.11, 0.06)]


TABLE = [(1.6 + dx, 0.9 + dy, 0.06) for dx in (0.0, 0.6) for dy in (0.0, 0.6)]


def test_registered_with_its_config() -> None:
    assert "legs" in names()
    assert isinstance(ReplayConfig().tracker("legs"), LegsConfig)
    cfg = load_config(None, ["legs.max_pair_dist_m=0.7"]).tracker("legs")
    assert cfg.max_pair_dist_m == 0.7
    with pytest.raises(ConfigError, match="max_pair_dist_m"):
        load_config(None, ["legs.max_pair_dist_m=-1"])
    with pytest.raises(ConfigError, match="LegsConfig"):
        LegsTracker().reset(RIG, ReplayConfig().tracker("alg1"))


def test_a_walking_leg_pair_becomes_one_person_track() -> None:
    steps = run(make_frames(Scene(n_frames=40, images=False), RIG))
    ids = {p.track_id for s in steps for p in s.tracks}
    assert len(ids) == 1, "one person, one identity"
    first = next(i for i, s in enumerate(steps) if s.tracks)
    # it takes walking pair_travel_m = 0.5 m at 0.5 m/s, about 1 s, to become a person
    assert 5 <= first <= 15
    assert all(len(s.tracks) == 1 for s in steps[first:])
    assert steps[first].events == (Event.INIT,)
    assert all(s.state == State.TRACKING for s in steps[first:])
    assert all(s.state == State.INIT for s in steps[:first])
    for s in steps[first:]:
        (person,) = s.tracks
        assert person.is_target
        assert s.target_xy_m == person.xy_m
        assert len(s.candidates_px) == 1
        assert s.min_rho == s.candidates_rho[0]
        # the laser follows 1.2 m behind the legs' centres; clusters lie on their near sides
        assert s.target_xy_m is not None
        assert math.hypot(s.target_xy_m[0] - 1.2, s.target_xy_m[1]) < 0.2


def test_a_static_table_never_becomes_a_person() -> None:
    # leg-sized table legs (as round as a leg: only motion and the grid can tell them apart)
    still = run(frames_of(lambda t: TABLE, 60))
    assert all(not s.tracks for s in still)
    assert all(s.state == State.INIT for s in still)
    # the robot drives past them (odometry): still no person
    driving = run(frames_of(lambda t: TABLE, 60, robot_x_at=lambda t: 0.3 * t))
    assert all(not s.tracks for s in driving)
    # a person walks past the table: one person, never the table
    both = run(frames_of(lambda t: TABLE + walking_legs(t, x0=0.8, y=-0.2), 60))
    people = [p for s in both for p in s.tracks]
    assert people
    assert {p.track_id for p in people} == {people[0].track_id}
    assert all(p.xy_m[1] < 0.3 for p in people), "on the person's path, not at the table"


def test_the_grid_marks_the_table_static() -> None:
    steps = run(frames_of(lambda t: TABLE, 20))
    last = next(s for s in reversed(steps) if s.grid is not None)
    gx, gy = last.grid_origin_xy_m
    # each table leg's near side (odom = base here), seen 20 times: static (3x3 cells around)
    res = last.grid_res_m
    cells = [(int((cx - r - gx) / res), int((cy - gy) / res)) for cx, cy, r in TABLE]
    assert all(int(last.grid[i - 1:i + 2, j - 1:j + 2].max()) >= 0.95 * 255 for i, j in cells)
    # the free floor between robot and table is free
    i0, j0 = int((0.8 - gx) / last.grid_res_m), int((0.0 - gy) / last.grid_res_m)
    assert last.grid[i0, j0] < 0.1 * 255


def test_lost_when_the_person_is_gone_then_reacquired() -> None:
    def scene(t: float) -> list[tuple[float, float, float]]:
        return [] if 2.5 <= t < 4.5 else walking_legs(t, x0=1.1, speed=0.3)

    steps = run(frames_of(scene, 80, robot_x_at=lambda t: 0.3 * t))  # the robot follows
    events = [(i, e) for i, s in enumerate(steps) for e in s.events]
    kinds = [e for _, e in events]
    assert kinds == [Event.INIT, Event.LOST, Event.REACQUIRED]
    lost_at = events[1][0]
    assert 25 <= lost_at <= 35, "deleted within about 1 s of vanishing at 2.5 s"
    assert steps[lost_at].state == State.LOST
    assert steps[lost_at].target_xy_m is None
    assert all(s.state == State.LOST for s in steps[lost_at:events[2][0]])
    before = {p.track_id for s in steps[:lost_at] for p in s.tracks}
    after = {p.track_id for s in steps[events[2][0]:] for p in s.tracks}
    assert before
    assert after
    assert not before & after, "a new identity after the loss"


def test_the_init_rule_picks_the_nearest_person_in_the_sector() -> None:
    # two people walk towards the robot from beyond init_max_range_m (2 m); both are person
    # tracks before either is in range. B, off to the side, comes within 2 m first (t = 2.2 s,
    # at 37 deg); A, straight ahead, at t = 2.4 s.
    def scene(t: float) -> list[tuple[float, float, float]]:
        return (walking_legs(t, x0=3.2 + LASER_X, speed=-0.5)
                + walking_legs(t, x0=2.7 + LASER_X, speed=-0.5, y=-1.2))

    def first_target(cfg: LegsConfig) -> tuple[float, float]:
        for s in run(frames_of(scene, 40), cfg):
            if s.target_xy_m is not None:
                assert s.events == (Event.INIT,)
                assert len(s.tracks) == 2
                return s.target_xy_m
        raise AssertionError("no target")

    x, y = first_target(LegsConfig())
    assert y < -1.0, "B: in range first"
    assert math.hypot(x, y) <= 2.0
    narrow = dataclasses.replace(LegsConfig(), init=dataclasses.replace(
        LegsConfig().init, init_sector_deg=20.0))
    x, y = first_target(narrow)
    assert abs(y) < 0.3, "A: B is outside a 20 deg sector"
    assert x <= 2.0


def test_a_person_who_stood_in_range_and_walked_off_is_the_first_target() -> None:
    # the closed loop's start: the robot waits for an estimate while its person, 1.9 m ahead,
    # walks off at 0.9 m/s. legs declares a person only after pair_travel_m of walking, by
    # which time they are past init_max_range_m (2 m); their legs were first seen at 1.9 m.
    def scene(t: float) -> list[tuple[float, float, float]]:
        return walking_legs(t, x0=1.9 + LASER_X, speed=0.9)

    steps = run(frames_of(scene, 30))
    first = next(s for s in steps if s.target_xy_m is not None)
    assert first.events == (Event.INIT,)
    assert math.hypot(*first.target_xy_m) > 2.0, "declared out of the init range"
    # the same walk first seen beyond the range (the robot 0.3 m farther back) is never chosen
    steps = run(frames_of(lambda t: walking_legs(t, x0=2.2 + LASER_X, speed=0.9), 30))
    assert all(s.target_xy_m is None for s in steps)


def test_deterministic() -> None:
    def scene(t: float) -> list[tuple[float, float, float]]:
        return TABLE + walking_legs(t, x0=0.8, y=-0.2) + walking_legs(t, x0=2.2, y=0.5)

    a = run(frames_of(scene, 40, seed=4))
    b = run(frames_of(scene, 40, seed=4))
    for x, y in zip(a, b, strict=True):
        assert x.state == y.state
        assert x.target_xy_m == y.target_xy_m
        assert x.tracks == y.tracks
        assert x.legs == y.legs
        assert x.events == y.events
        np.testing.assert_array_equal(x.p_leg, y.p_leg)
        assert (x.grid is None) == (y.grid is None)
        if x.grid is not None and y.grid is not None:
            np.testing.assert_array_equal(x.grid, y.grid)


def test_empty_and_invalid_scans() -> None:
    frames = frames_of(lambda t: [], 5)
    blank = [dataclasses.replace(f, scan=dataclasses.replace(
        f.scan, ranges_m=np.full(BEAMS, np.nan)), pose=None) for f in frames]
    steps = run(blank)
    assert all(s.state == State.INIT and not s.tracks and len(s.p_leg) == 0 for s in steps)


def reference_grid_update(grid: _Grid, origin: np.ndarray, points: np.ndarray,
                          beams: np.ndarray, hits: np.ndarray) -> None:
    """The grid update written plainly: fill the whole scan polygon, drop the returns' cells,
    add the steps to every free and hit cell, clamp the whole grid."""
    n = grid.n
    parts = np.split((points - grid.origin) / grid.res, np.flatnonzero(np.diff(beams) > 1) + 1)
    o = (origin - grid.origin) / grid.res
    poly = np.concatenate([np.vstack([o, part, o]) for part in parts])
    mask = np.zeros((n, n), dtype=np.uint8)
    cv2.fillPoly(mask, [np.round(poly[:, ::-1] * 16.0).astype(np.int32).reshape(-1, 1, 2)], 1,
                 lineType=cv2.LINE_8, shift=4)
    free = mask.reshape(-1).astype(bool)
    flat, inside = grid.cells(points)
    hit = np.zeros(n * n, dtype=bool)
    hit[flat[inside & hits]] = True
    free[flat[inside]] = False
    lo = grid.logodds.reshape(-1)
    lo[free] += grid.cfg.grid_free_logodds
    lo[hit] += grid.cfg.grid_hit_logodds
    clamp = grid.cfg.grid_clamp_logodds
    np.clip(lo, -clamp, clamp, out=lo)


def test_the_grid_update_equals_the_plain_full_grid_update() -> None:
    # scans from inside the grid and near its edge (the polygon leaves the grid), with runs of
    # invalid beams, repeated so cells saturate at both clamps
    rng = np.random.default_rng(5)
    cfg = LegsConfig(grid_side_m=4.0)
    grids = []
    for centre in ([0.0, 0.0], [1.7, -1.2]):
        fast, ref = _Grid(cfg, np.zeros(2)), _Grid(cfg, np.zeros(2))
        for _ in range(15):
            angles = np.linspace(-2.0, 2.0, 300)
            ranges = rng.uniform(0.3, 3.5, 300)
            ranges[:60] = 1.2  # a wall seen every scan: its cells reach the upper clamp
            keep = np.flatnonzero((rng.random(300) > 0.2) | (np.arange(300) < 60))
            origin = np.asarray(centre, dtype=np.float64)
            pts = origin + ranges[keep, None] * np.stack([np.cos(angles[keep]),
                                                          np.sin(angles[keep])], axis=1)
            hits = (rng.random(len(keep)) > 0.3) | (keep < 60)
            fast.update(origin, pts, keep, hits)
            reference_grid_update(ref, origin, pts, keep, hits)
            np.testing.assert_array_equal(fast.logodds, ref.logodds)
        grids.append(fast.logodds)
    # from the centre both clamps were reached (from near the edge the wall is off the grid)
    assert grids[0].min() == -cfg.grid_clamp_logodds
    assert grids[0].max() == cfg.grid_clamp_logodds


def test_points_from_the_cached_beam_table_equal_the_scans_own() -> None:
    tracker = LegsTracker()
    tracker.reset(RIG, LegsConfig())
    for frame in frames_of(lambda t: TABLE, 3) + frames_of(lambda t: TABLE, 2, seed=1):
        scan = dataclasses.replace(frame.scan)  # a fresh Scan: no points_xy made yet
        valid, pts = tracker._valid_points(scan)
        np.testing.assert_array_equal(valid, np.flatnonzero(scan.valid))
        np.testing.assert_array_equal(pts, scan.points_xy[valid])
