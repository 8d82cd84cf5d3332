"""alg1 on synthetic frames with a known person (DESIGN 5.4): init, follow, search, determinism."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from person_frames import Scene, make_frames, truth_in_laser

from replay.config import Alg1Config, N0Columns
from replay.lrf_image import laser_to_px, lrf_image, lrf_patch
from replay.rig import load_profile
from replay.trackers import Event, State, TrackStep, create
from replay.trackers.features import patch_features
from replay.types import Frame, Scan

RIG = load_profile("tiago-webcam")
#: The variant that follows a walking person (DESIGN 5.2: the literal n0 is brittle; see
#: test_literal_n0_loses_a_walking_person and the figures in the report).
COMMON = Alg1Config(n0_columns=N0Columns.COMMON)


def run(frames: list[Frame], cfg: Alg1Config = COMMON) -> list[TrackStep]:
    t = create("alg1")
    t.reset(RIG, cfg)
    return [t.step(f) for f in frames]


@pytest.fixture(scope="module")
def walking() -> list[Frame]:
    return make_frames(Scene(n_frames=30))


@pytest.fixture(scope="module")
def walking_steps(walking: list[Frame]) -> list[TrackStep]:
    return run(walking)


def nearest_cluster_centroid(scan: Scan) -> np.ndarray:
    """The test's own reading of DESIGN 5.4 steps 1-3, beam by beam."""
    pts = scan.points_xy
    ok = [i for i in range(len(pts)) if np.isfinite(pts[i, 0])]
    near = min((i for i in ok if abs(scan.angles[i]) <= math.radians(60)
                and scan.ranges_m[i] <= 2.0), key=lambda i: scan.ranges_m[i])
    pos = ok.index(near)
    lo = hi = pos
    while lo > 0 and np.hypot(*(pts[ok[lo]] - pts[ok[lo - 1]])) < 0.10:
        lo -= 1
    while hi < len(ok) - 1 and np.hypot(*(pts[ok[hi + 1]] - pts[ok[hi]])) < 0.10:
        hi += 1
    return pts[ok[lo : hi + 1]].mean(axis=0)


def test_initialises_on_the_nearest_object(walking: list[Frame],
                                           walking_steps: list[TrackStep]) -> None:
    first = walking_steps[0]
    assert first.state == State.TRACKING
    assert first.events == (Event.INIT,)
    psi = np.floor(laser_to_px(nearest_cluster_centroid(walking[0].scan), COMMON.lrf) + 0.5)
    assert first.target_px == tuple(int(v) for v in psi[0])
    # The nearest object is a leg: its centroid is within a leg radius (+ 5 cm) of a leg centre.
    assert walking[0].pose is not None
    assert first.target_xy_m is not None
    legs = Scene(n_frames=30).legs_xy(0.0) - np.array([walking[0].pose.x_m + 0.202, 0.0])
    assert np.hypot(*(legs - np.array(first.target_xy_m)).T).min() < 0.06 + 0.05
    # P's features are those of LRF_p(psi~); S is the C_p crop.
    patch = lrf_patch(lrf_image(walking[0].scan, COMMON.lrf), first.target_px, 75)
    ref = patch_features(patch[None], COMMON).n[0].tolist()
    assert first.reference is not None
    assert list(first.reference.as_tuple()[:5]) == ref
    assert first.c_p is not None
    assert first.sample is not None
    assert first.sample.shape == (first.c_p.h, first.c_p.w, 3)
    assert first.c_tau == first.c_p  # the camera MIL started on C_p's box
    assert first.camera_used
    assert first.min_rho == 0.0
    assert first.lrf_box is not None
    assert first.lrf_box.as_xywh() == (first.target_px[1] - 37, first.target_px[0] - 37, 75, 75)


def test_follows_the_legs(walking: list[Frame], walking_steps: list[TrackStep]) -> None:
    errors = []
    for frame, step in zip(walking, walking_steps, strict=True):
        assert step.state == State.TRACKING
        assert step.target_xy_m is not None
        errors.append(float(np.hypot(*(np.array(step.target_xy_m) - truth_in_laser(frame, RIG)))))
    # Locked on the person (a leg is up to ~0.5 m from the pelvis point; FP radius 0.75 m).
    assert max(errors) < 0.6
    for step in walking_steps[1:]:
        assert step.candidates_px.shape == (100, 2)
        assert step.candidates_rho.shape == (100,)
        assert step.min_rho < COMMON.theta
        assert step.min_rho <= step.candidates_rho.min()  # P0 is evaluated too
        assert step.chosen is not None
        assert step.camera_used
        assert step.lrf_box is not None
        assert step.target_px is not None
        assert (step.lrf_box.x, step.lrf_box.y) == (step.target_px[1] - 37, step.target_px[0] - 37)
    # Candidates are psi_prev + the fixed pattern: all within epsilon of the previous target.
    for prev, step in itertools.pairwise(walking_steps):
        assert prev.target_px is not None
        assert np.hypot(*(step.candidates_px - prev.target_px).T).max() <= 75


def test_literal_n0_holds_a_still_person() -> None:
    frames = make_frames(Scene(n_frames=5, speed_mps=0.0, stride_m=0.0, sway_m=0.0, noise_m=0.0))
    steps = run(frames, Alg1Config())
    assert [s.state for s in steps] == [State.TRACKING] * 5
    assert steps[0].target_px is not None
    for s in steps[1:]:
        assert s.min_rho == 0.0  # an unchanged scan and image: rho(P, P0) = 0 ...
        assert s.target_px == steps[0].target_px  # ... and P0 wins the tie
        assert s.reinit  # min_rho < sigma_tau: the camera MIL restarts on C_p
        assert s.events == (Event.REINIT,)


def test_literal_n0_loses_a_walking_person(walking: list[Frame]) -> None:
    # DESIGN 5.2: one column empty in one patch and not in the other costs about the contour's
    # row (~37 > theta = 34), so the literal reading drops a walking person.
    steps = run(walking, Alg1Config())
    assert Event.LOST in {e for s in steps for e in s.events}
    lost = next(s for s in steps if Event.LOST in s.events)
    assert lost.state == State.SEARCHING
    assert lost.target_xy_m is None
    assert lost.min_rho >= 34


def test_search_reacquires_the_person() -> None:
    frames = make_frames(Scene(n_frames=14))
    # The person vanishes for frames 4..7 (only the wall, beyond the LRF square, is seen).
    gone = make_frames(Scene(n_frames=14, start_x_m=-50.0, follow_m=-51.4))
    frames = [gone[i] if 4 <= i <= 7 else f for i, f in enumerate(frames)]
    frames = [dataclasses.replace(f, index=i) for i, f in enumerate(frames)]
    steps = run(frames)
    states = [s.state for s in steps]
    assert states[:4] == [State.TRACKING] * 4
    assert states[4:8] == [State.SEARCHING] * 4
    assert steps[4].events == (Event.LOST,)
    assert State.TRACKING in states[8:]
    back = next(s for s in steps[8:] if s.state == State.TRACKING)
    assert Event.REACQUIRED in back.events
    assert back.target_xy_m is not None
    assert np.hypot(*(np.array(back.target_xy_m) - truth_in_laser(frames[back.frame], RIG))) < 0.6


def test_no_image_means_no_camera_terms() -> None:
    steps = run(make_frames(Scene(n_frames=6, images=False)))
    assert [s.state for s in steps] == [State.TRACKING] * 6
    for s in steps:
        assert not s.camera_used
        assert s.c_tau is None
        assert s.sample is None
        assert s.chosen is not None
        assert (s.chosen.n6, s.chosen.n7) == (0.0, 0.0)
        assert not s.reinit


def test_no_object_stays_in_init() -> None:
    frames = make_frames(Scene(n_frames=3))
    empty = dataclasses.replace(frames[0].scan, ranges_m=np.full(683, np.nan))
    steps = run([dataclasses.replace(frames[0], scan=empty), frames[1], frames[2]])
    assert steps[0].state == State.INIT
    assert steps[0].target_xy_m is None
    assert steps[1].events == (Event.INIT,)


def test_ego_motion_moves_psi_prev_by_odometry() -> None:
    # A still person at odom x = 2.2 m; the robot drives forward 0.05 m per frame, so the
    # person comes 5 px closer in LRF_img each frame (rows decrease).
    scene = Scene(n_frames=4, start_x_m=2.2, speed_mps=0.0, stride_m=0.0, sway_m=0.0,
                  noise_m=0.0, robot_speed_mps=0.5, images=False)
    ego = run(make_frames(scene), dataclasses.replace(COMMON, ego_motion=True))
    px = [s.target_px for s in ego if s.target_px is not None]
    assert [r - px[0][0] for r, _ in px] == [0, -5, -10, -15]
    assert [c for _, c in px] == [px[0][1]] * 4  # P0, moved onto the person, keeps winning
    # The arc widens a little as the robot nears (more columns), so rho is small, not 0.
    assert all(s.min_rho < COMMON.sigma_tau for s in ego)


_DIGEST = """
import hashlib, json, sys
sys.path.insert(0, {tests!r})
from person_frames import Scene, make_frames
from replay.config import Alg1Config, N0Columns
from replay.rig import load_profile
from replay.trackers import create
t = create("alg1")
t.reset(load_profile("tiago-webcam"), Alg1Config(n0_columns=N0Columns.COMMON))
h = hashlib.sha256()
for f in make_frames(Scene(n_frames=20)):
    s = t.step(f)
    h.update(repr((s.state, s.target_xy_m, s.target_px, s.min_rho, s.reference, s.chosen,
                   s.c_p, s.c_tau, s.reinit, s.camera_used, s.events, s.lrf_box)).encode())
    h.update(s.candidates_px.tobytes() + s.candidates_rho.tobytes())
print(json.dumps(h.hexdigest()))
"""


def test_two_runs_give_identical_steps() -> None:
    # Each run in its own fresh process: OpenCV's MIL draws from a process-wide RNG (DESIGN 6).
    code = _DIGEST.format(tests=str(Path(__file__).parent))
    digests = [
        json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                  check=True).stdout)
        for _ in range(2)
    ]
    assert digests[0] == digests[1]
