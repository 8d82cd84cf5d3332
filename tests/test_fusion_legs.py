"""fusion with the leg classifier: pairing legs by the target's prediction, rho waived on the
target's own leg detection, a still target held, detections as the only measurements, and the
start on a person rather than the nearest object (issue 10), on synthetic frames."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from fusion_frames import (
    Crowd,
    SteppingWalker,
    TurningWalker,
    crowd_frames,
    distance,
    in_laser,
    legs,
)
from person_frames import Scene, make_frames
from synth import Walker

from replay.config import ReplayConfig, apply_overrides
from replay.fusion_config import FusionConfig
from replay.lrf_image import px_to_laser
from replay.rig import Rig, load_profile
from replay.trackers import Rejection, State, TrackStep, create
from replay.trackers.fusion import FusionTracker
from replay.trackers.kalman import CvState
from replay.trackers.people import Track, assign, pair_clusters
from replay.types import Frame


@pytest.fixture(scope="module")
def rig() -> Rig:
    return load_profile("tiago-webcam")


def run(frames: list[Frame], rig: Rig, *overrides: str) -> list[TrackStep]:
    t = create("fusion")
    t.reset(rig, apply_overrides(ReplayConfig(), list(overrides)).tracker("fusion"))
    return [t.step(f) for f in frames]


# The target's legs 0.55 m apart along x near (2.0, 0.0); a look-alike's leg at (2.3, 0.4).
T1, T2, L = (1.75, 0.0), (2.3, 0.0), (2.3, 0.4)
CENTS = np.array([T1, T2, L])
ONES = np.ones(3)
PRIOR = (np.array([2.0, 0.0]), 0.04 * np.eye(2), 9.21)


def test_without_a_prior_the_nearest_clusters_pair() -> None:
    # |T2 - L| = 0.4 < |T1 - T2| = 0.55: nearest first pairs T2 with the look-alike's leg
    d = pair_clusters(CENTS, ONES, np.ones(3, dtype=bool), 0.8)
    assert d.target == -1
    np.testing.assert_allclose(d.xy, [list(T1), [2.3, 0.2]], atol=1e-9)


def test_the_target_pairs_its_legs_by_its_prediction() -> None:
    # d^2 to (2, 0) with S = 0.04 I: T1 alone 0.0625 / 0.04 = 1.5625, T2 alone 2.25,
    # L alone (0.09 + 0.16) / 0.04 = 6.25, T1 + T2 at (2.025, 0) 0.015625,
    # T2 + L at (2.3, 0.2) 3.25
    d = pair_clusters(CENTS, ONES, np.ones(3, dtype=bool), 0.8, PRIOR)
    assert d.target == 0
    np.testing.assert_allclose(d.xy, [[2.025, 0.0], list(L)], atol=1e-9)
    assert d.leg.tolist() == [True, True]
    # point counts weight the mean: 3 returns on T1, 1 on T2 -> (3 * 1.75 + 2.3) / 4 = 1.8875,
    # d^2 = 0.01265625 / 0.04 = 0.316, still the best
    d = pair_clusters(CENTS, np.array([3.0, 1.0, 1.0]), np.ones(3, dtype=bool), 0.8, PRIOR)
    np.testing.assert_allclose(d.xy[0], [1.8875, 0.0], atol=1e-9)


def test_only_legs_measure_a_target_followed_by_its_legs() -> None:
    # T1 and T2 are not legs: the look-alike's leg (d^2 6.25 <= 9.21) is the only option
    leg = np.array([False, False, True])
    d = pair_clusters(CENTS, ONES, leg, 0.8, PRIOR, legs_only=True)
    assert d.target == 0
    np.testing.assert_allclose(d.xy[0], list(L), atol=1e-9)
    # ... and outside a tighter gate (chi2 6) nothing is the target's
    d = pair_clusters(CENTS, ONES, leg, 0.8, (PRIOR[0], PRIOR[1], 6.0), legs_only=True)
    assert d.target == -1


def test_legs_apart_across_the_heading_are_not_one_person() -> None:
    # walking along +y, T1 and T2 are 0.55 m apart across the heading (> 0.35): not a pair;
    # T2 + L are 0.0 m across (both x = 2.3): a pair at (2.3, 0.2), d^2 3.25 > T1's 1.5625
    d = pair_clusters(CENTS, ONES, np.ones(3, dtype=bool), 0.8, PRIOR,
                      heading=np.array([0.0, 1.0]), lateral_m=0.35)
    np.testing.assert_allclose(d.xy[0], list(T1), atol=1e-9)
    np.testing.assert_allclose(d.xy[1:], [[2.3, 0.2]], atol=1e-9)


def test_people_side_by_side_are_not_paired_leg_with_leg_across_them() -> None:
    # two people 0.55 m apart walking away from the laser, mid-stride: each one's legs are
    # 0.62-0.65 m apart along x, the two rear legs 0.53 m and the two front legs 0.52 m apart
    # across y; nearest pairs first pairs rear with rear and front with front
    cents = np.array([[0.88, -0.49], [1.49, -0.58], [1.49, -0.06], [0.85, 0.04]])
    ones, legs_ = np.ones(4), np.ones(4, dtype=bool)
    crossed = pair_clusters(cents, ones, legs_, 0.675)
    np.testing.assert_allclose(sorted(crossed.xy.tolist()), [[0.865, -0.225], [1.49, -0.32]],
                               atol=1e-9)
    # across their bearing (about x) the rear pair is 0.53 m apart (> 0.35): not one person;
    # each person's own legs are 0.09-0.10 m apart across it, so they pair
    d = pair_clusters(cents, ones, legs_, 0.675, radial_lateral_m=0.35)
    np.testing.assert_allclose(sorted(d.xy.tolist()), [[1.17, -0.01], [1.185, -0.535]],
                               atol=1e-9)


def test_a_tracked_person_pairs_its_legs_by_its_own_heading() -> None:
    # a person crossing in front at (2, 0), walking along +y: its legs are 0.6 m apart across
    # the bearing (x), so the bearing rule alone splits them into two detections ...
    cents = np.array([[2.0, 0.3], [2.0, -0.3]])
    ones, legs_ = np.ones(2), np.ones(2, dtype=bool)
    split = pair_clusters(cents, ones, legs_, 0.675, radial_lateral_m=0.35)
    np.testing.assert_allclose(split.xy, cents)
    # ... while its track, predicted at (2, 0.05) and walking along +y, pairs them: the pair's
    # mean (2, 0) is 0.05 m away, d^2 = 0.05^2 / 0.2^2 = 0.0625, against 0.25^2 / 0.04 = 1.5625
    # for the nearer single leg; across its heading the legs are 0 m apart
    track = (np.array([2.0, 0.05]), 0.04 * np.eye(2), 9.21, np.array([0.0, 1.0]))
    d = pair_clusters(cents, ones, legs_, 0.675, radial_lateral_m=0.35, others=[track])
    np.testing.assert_allclose(d.xy, [[2.0, 0.0]], atol=1e-12)
    assert d.target == -1  # no target prior: the first detection is the track's, not a target


def test_rho_is_not_asked_of_the_target_s_own_leg_detection(rig: Rig) -> None:
    # theta = 0.5: no laser patch ever passes; the gate and the leg classifier keep it
    frames = crowd_frames(Crowd(n_frames=20), rig)
    steps = run(frames, rig, "fusion.theta=0.5", "fusion.reacquire_theta=0.5")
    assert all(s.state is State.TRACKING for s in steps)
    for s, f in zip(steps, frames, strict=True):
        assert f.truth is not None
        assert s.target_xy_m is not None
        assert distance(s.target_xy_m, in_laser(f, rig, f.truth.target_xy_m)) < 0.3
    # without the classifier (and without the hold of a still target, as it starts at rest)
    # rho decides: the walking target is not taken again
    steps = run(frames, rig, "fusion.theta=0.5", "fusion.reacquire_theta=0.5",
                "fusion.use_leg_classifier=false", "fusion.hold_radius_m=0")
    assert steps[0].state is State.TRACKING  # the start needs no rho
    assert all(s.state in (State.OCCLUDED, State.LOST) for s in steps[1:])


def test_a_still_target_is_held_whatever_its_rho(rig: Rig) -> None:
    still = Crowd(target=Walker((1.3, 0.0), (0.0, 0.0)), n_frames=30)
    frames = crowd_frames(still, rig)
    steps = run(frames, rig, "fusion.theta=0.5", "fusion.reacquire_theta=0.5",
                "fusion.use_leg_classifier=false")
    assert all(s.state is State.TRACKING for s in steps)
    for s, f in zip(steps, frames, strict=True):
        assert f.truth is not None
        assert s.target_xy_m is not None
        assert distance(s.target_xy_m, in_laser(f, rig, f.truth.target_xy_m)) < 0.2
    # held only within hold_radius_m: with 0 nothing is near enough
    steps = run(frames, rig, "fusion.theta=0.5", "fusion.reacquire_theta=0.5",
                "fusion.use_leg_classifier=false", "fusion.hold_radius_m=0")
    assert all(s.state is not State.TRACKING for s in steps[1:])


def test_candidates_on_no_person_never_measure_the_target(rig: Rig) -> None:
    frames = crowd_frames(Crowd(n_frames=6), rig)
    steps = run(frames, rig)
    s = steps[-1]
    assert s.state is State.TRACKING
    assert s.target_xy_m is not None
    cfg = FusionConfig()
    cand = px_to_laser(np.asarray(s.candidates_px), cfg.lrf)
    f = frames[-1]
    assert f.truth is not None
    t_s = f.index * 0.1
    # a detection is a leg or the pair's mean, so farther than own_radius_m from all three
    # points a candidate is on no detection
    spots = [in_laser(f, rig, tuple(p)) for p in legs(Crowd().target, f.truth.target_xy_m, t_s)]
    spots.append(in_laser(f, rig, f.truth.target_xy_m))
    far = [w for xy, w in zip(cand, s.candidates_why, strict=True)
           if min(distance(xy, p) for p in spots) > cfg.own_radius_m + 0.02]
    assert len(far) > 10
    assert set(far) == {Rejection.NO_PERSON}


def test_it_starts_on_the_person_not_on_a_nearer_object(rig: Rig) -> None:
    # A 0.7 m wide object 0.9 m away at bearings 20..65 deg, nearer than the person (1.0 m
    # ahead of the laser): alg1's rule would start on it; it is no person-sized cluster.
    frames = crowd_frames(Crowd(n_frames=4), rig)
    out = []
    for f in frames:
        r = f.scan.ranges_m.copy()
        a = f.scan.angles
        r[(a >= np.radians(20)) & (a <= np.radians(65))] = 0.9
        out.append(dataclasses.replace(f, scan=dataclasses.replace(f.scan, ranges_m=r)))
    steps = run(out, rig)
    assert steps[0].target_xy_m is not None
    assert out[0].truth is not None
    assert distance(steps[0].target_xy_m, in_laser(out[0], rig, out[0].truth.target_xy_m)) < 0.2
    assert all(s.state is State.TRACKING for s in steps)


def test_where_the_target_s_other_leg_may_be_by_hand(rig: Rig) -> None:
    t = create("fusion")
    t.reset(rig, FusionConfig())
    assert isinstance(t, FusionTracker)
    pts = np.array([[0.8, 0.3], [0.8, 0.4], [0.95, 0.0], [-0.85, -0.3], [0.6, 0.3], [0.5, 0.6]])
    # walking along +x at 0.5 m/s (>= walking_speed_mps 0.3): |along| <= 0.9 and
    # |across| <= leg_lateral_m 0.35
    t._target = CvState(np.array([0.0, 0.0, 0.5, 0.0]), np.eye(4) * 0.01)
    assert t._near_target(pts).tolist() == [True, False, False, True, True, False]
    # slower than walking: within spawn_still_m 0.7 (0.6, 0.3): 0.671; (0.5, 0.6): 0.781
    t._target = CvState(np.array([0.0, 0.0, 0.1, 0.0]), np.eye(4) * 0.01)
    assert t._near_target(pts).tolist() == [False, False, False, False, True, False]
    # ... and, when it walked and its legs last parted along x within stride_memory_s, within
    # leg_lateral_m 0.35 across that line: a passer-by's foot 0.6 m beside a target its
    # filter slowed is no leg of the target's, whatever spawn_still_m says
    beside = np.array([[0.6, 0.3], [0.1, -0.6]])  # 0.671 and 0.608 from it, 0.3 and 0.6 across
    assert t._near_target(beside).tolist() == [True, True]
    t._stride, t._stride_ns = np.array([1.0, 0.0]), t._stamp_ns
    assert t._near_target(beside).tolist() == [True, True]  # at the start: it never walked
    t._walked_ns = t._stamp_ns
    assert t._near_target(beside).tolist() == [True, False]
    t._stamp_ns += 1_100_000_000  # 1.1 s later, over stride_memory_s: the whole disc again
    t._stride_ns = t._stamp_ns
    assert t._near_target(beside).tolist() == [True, True]
    t._walked_ns = t._stamp_ns
    t._cfg = dataclasses.replace(t._cfg, still_stride_cut=False)
    assert t._near_target(beside).tolist() == [True, True]


def test_a_track_that_never_walked_takes_none_of_the_target_s_legs_by_hand(rig: Rig) -> None:
    t = create("fusion")
    t.reset(rig, FusionConfig())
    assert isinstance(t, FusionTracker)
    t._state = State.TRACKING
    t._target = CvState(np.array([0.0, 0.0, 0.0, 0.5]), np.eye(4) * 0.01)
    post = Track(5, CvState.start((0.6, 0.0), 0.12, 0.8), 0, origin=(0.6, 0.0), born_ns=0, hits=4,
                 fixed=True)
    walker = dataclasses.replace(post, track_id=6, walked_m=0.8)
    foot = dataclasses.replace(post, track_id=7, fixed=False)  # a planted foot: a leg
    t._others = [post, walker, foot]
    # the target's other leg 0.2 m from it; the post itself; a leg 0.9 m from the target
    dets = np.array([[0.2, 0.05], [0.62, 0.0], [0.9, 0.3]])
    ok = t._leashed(dets)
    # the post (started where no leg stood, walked 0 < isolation_walked_m 0.5) may take its
    # own return (within stood_leash_m 0.3 of its start) and one farther than leg_merge_m 0.7
    # from the target, not the leg 0.2 m from it; the target, a track that has walked and one
    # started on a leg take any
    assert ok.tolist() == [[True, True, True], [False, True, True], [True, True, True],
                           [True, True, True]]
    t._state = State.LOST  # no prediction to protect
    assert t._leashed(dets).all()
    # with its own return gone, the post's grown gate would take the target's leg
    legs_only = dets[[0]]
    assert assign([post.state], legs_only, 0.12, [9.21]) == {0: 0}
    t._state = State.TRACKING
    assert assign([post.state], legs_only, 0.12, [9.21], t._leashed(legs_only)[[1]]) == {}


def test_a_track_starts_fixed_where_something_that_is_no_leg_stood(rig: Rig) -> None:
    t = create("fusion")
    t.reset(rig, FusionConfig())
    assert isinstance(t, FusionTracker)
    t._legs = True
    post, foot = np.array([3.0, 1.0]), np.array([2.0, 0.0])
    # 8 scans: the post (drifting 0.1 m with the view) called no leg in 6, a leg in 2; a
    # planted foot seen in 6, a leg in each
    for k in range(8):
        cents = [post + np.array([0.1 * k / 7, 0.0]), *([foot] if k >= 2 else [])]
        legs_ = [k in (3, 6), *([True] if k >= 2 else [])]
        t._cents = (np.array(cents), np.array(legs_))
        t._remember(k * 100_000_000)
    assert t._fixed(post + np.array([0.05, 0.0]))
    assert not t._fixed(foot)
    assert not t._fixed(np.array([3.0, 1.3]))  # 0.3 m off: farther than static_radius_m 0.25
    t._legs = False  # a skirt: no cluster is a leg, so none tells
    assert not t._fixed(post)


def test_a_wall_end_seen_three_scans_ends_no_occlusion_but_starts_no_fixed_track(
        rig: Rig) -> None:
    t = create("fusion")
    t.reset(rig, FusionConfig())
    assert isinstance(t, FusionTracker)
    t._legs = True
    end, leg = np.array([4.0, 2.0]), np.array([3.0, 1.0])
    for k in range(3):  # a wall end come into view three scans ago, no leg in each
        t._cents = (np.array([end, leg]), np.array([False, True]))
        t._remember(k * 100_000_000)
    # fewer than static_scans 5: a track started there is not fixed, but with
    # reacquire_static_scans 3 the spot ends no occlusion; the leg's spot does, as does a
    # detection where nothing stood
    assert not t._fixed(end)
    assert t._stood_at(np.array([end, leg, [5.0, 0.0]])).tolist() == [True, False, False, False]


def test_a_person_walking_beside_is_tracked_and_never_the_target(rig: Rig) -> None:
    # 0.9 m beside the target, farther across its heading than leg_lateral_m
    beside = Walker((1.3, 0.9), (0.5, 0.0))
    crowd = Crowd(others=(beside,), n_frames=30)
    frames = crowd_frames(crowd, rig)
    steps = run(frames, rig)
    for s, f in zip(steps, frames, strict=True):
        assert f.truth is not None
        assert s.target_xy_m is not None
        assert distance(s.target_xy_m, in_laser(f, rig, f.truth.target_xy_m)) < 0.3
        beside_l = in_laser(f, rig, tuple(f.truth.others_xy_m[0]))
        others = [t for t in s.tracks if not t.is_target]
        assert any(distance(t.xy_m, beside_l) < 0.3 for t in others)


@pytest.mark.parametrize(("beside_m", "ahead_m"), [(0.9, 0.0), (1.0, -0.3), (1.2, 0.0)])
def test_a_hidden_target_is_not_found_on_the_other_leg_of_someone_beside(
        rig: Rig, beside_m: float, ahead_m: float) -> None:
    # a look-alike (no camera: no appearance to tell them apart) walks beside the target, whose
    # legs are hidden for 1.5 s; the look-alike's legs are often two detections, its track
    # takes one, and the target's grown gate reaches the other unless reacquire_other_leg is
    # false (allowed by default: on the paper route it costs more than it saves)
    beside = Walker((1.3 + ahead_m, beside_m), (0.5, 0.0))
    crowd = Crowd(others=(beside,), hidden_s=(1.5, 3.0), n_frames=45)
    frames = crowd_frames(crowd, rig)

    def wrong(steps: list[TrackStep]) -> list[int]:
        out = []
        for s, f in zip(steps, frames, strict=True):
            assert f.truth is not None
            assert f.truth.target_xy_m is not None
            if s.target_xy_m is not None and \
                    distance(s.target_xy_m, in_laser(f, rig, f.truth.target_xy_m)) > 0.3:
                out.append(f.index)
        return out

    steps = run(frames, rig, "fusion.reacquire_other_leg=false")
    assert wrong(steps) == []
    assert all(s.state is State.OCCLUDED for s in steps[15:30])
    assert all(s.state is State.TRACKING for s in steps[31:])
    assert wrong(run(frames, rig))  # allowed (the default), it is taken


def swapped_colours(frames: list[Frame], start: int) -> list[Frame]:
    """``frames`` with the person's colours swapped (BGR -> RGB) from frame ``start`` on: C_p
    no longer looks like S."""
    out = []
    for f in frames:
        if f.index >= start:
            assert f.image is not None
            img = f.image.bgr[..., ::-1].copy()
            f = dataclasses.replace(f, image=dataclasses.replace(
                f.image, decoder=lambda im=img: im))
        out.append(f)
    return out


def beside_steps(frames: list[Frame], rig: Rig, start: int, walked_m: float,
                 *overrides: str) -> list[TrackStep]:
    """fusion's steps with, from frame ``start`` on, another track 0.9 m beside the target
    (within isolation_m 1.0) that is 2 s old and has walked ``walked_m``."""
    t = create("fusion")
    t.reset(rig, apply_overrides(ReplayConfig(), list(overrides)).tracker("fusion"))
    assert isinstance(t, FusionTracker)
    steps = []
    for f in frames:
        if f.index >= start:
            beside = t._target.position + np.array([0.0, 0.9])
            t._others = [Track(99, CvState.start(beside, 0.12, 0.1), f.stamp_ns, hits=10,
                               origin=(float(beside[0]), float(beside[1])), walked_m=walked_m,
                               born_ns=f.stamp_ns - 2_000_000_000)]
        steps.append(t.step(f))
    return steps


def test_the_camera_vetoes_the_target_s_own_leg_detection_only_beside_someone(rig: Rig) -> None:
    swapped = swapped_colours(make_frames(Scene(n_frames=24)), 12)
    # alone, its own leg detection in the gate is the target whatever the camera says
    assert all(s.state is State.TRACKING for s in run(swapped, rig))
    # beside a person who has walked there, the camera tells them apart
    steps = beside_steps(swapped, rig, 12, 1.0)
    assert all(s.state is State.TRACKING for s in steps[:12])
    assert all(s.state is not State.TRACKING for s in steps[12:])
    assert all(s.chosen_terms is None or s.chosen_terms.terms[7] > 0 for s in steps[12:])
    # with the veto out of reach the legs alone keep it
    steps = run(swapped, rig, "fusion.camera_veto=1000")
    assert all(s.state is State.TRACKING for s in steps)


def test_a_track_that_has_stood_for_a_second_is_no_one_beside_the_target(rig: Rig) -> None:
    # a door frame or a chair leg the leg classifier took for a leg: 2 s old, walked 0.2 m
    swapped = swapped_colours(make_frames(Scene(n_frames=24)), 12)
    assert all(s.state is State.TRACKING for s in beside_steps(swapped, rig, 12, 0.2))
    # counted again when the rule is off (isolation_walked_m = 0) ...
    steps = beside_steps(swapped, rig, 12, 0.2, "fusion.isolation_walked_m=0")
    assert all(s.state is not State.TRACKING for s in steps[12:])
    # ... and while it is younger than stood_s (a person may start beside the target)
    steps = beside_steps(swapped, rig, 12, 0.2, "fusion.stood_s=3")
    assert all(s.state is not State.TRACKING for s in steps[12:])


def test_a_track_walks_the_farthest_it_has_been_measured_from_its_start() -> None:
    t = Track(5, CvState.start((1.0, 2.0), 0.1, 0.1), 0, origin=(1.0, 2.0), born_ns=0)
    # 0.3, 0.4 from the start: 0.5 m
    t = t.measured(CvState.start((1.3, 2.4), 0.1, 0.1), 100)
    assert (t.walked_m, t.hits, t.last_seen_ns) == (pytest.approx(0.5), 2, 100)
    # back to 0.1 m from the start: still 0.5, the largest so far
    t = t.measured(CvState.start((1.1, 2.0), 0.1, 0.1), 200)
    assert (t.walked_m, t.hits, t.origin) == (pytest.approx(0.5), 3, (1.0, 2.0))


def test_alone_the_target_s_own_leg_ends_an_occlusion_whatever_the_camera_says(
        rig: Rig) -> None:
    # colours swapped from frame 12, and the legs gone from the scan in frames 12-14
    frames = []
    for f in swapped_colours(make_frames(Scene(n_frames=24)), 12):
        if 12 <= f.index <= 14:
            r = f.scan.ranges_m.copy()
            r[r < 3.0] = np.nan  # the legs are the only returns nearer than the far wall
            f = dataclasses.replace(f, scan=dataclasses.replace(f.scan, ranges_m=r))
        frames.append(f)
    steps = run(frames, rig)
    assert all(s.state is State.TRACKING for s in steps[:12])
    assert all(s.state is State.OCCLUDED for s in steps[12:15])
    assert all(s.state is State.TRACKING for s in steps[15:])
    for s, f in zip(steps[15:], frames[15:], strict=True):
        assert f.truth is not None
        assert f.truth.target_xy_m is not None
        assert s.target_xy_m is not None
        assert distance(s.target_xy_m, in_laser(f, rig, f.truth.target_xy_m)) < 0.3
    # without the rule the camera must match, and it does not: the occlusion never ends
    steps = run(frames, rig, "fusion.reacquire_own_leg=false")
    assert all(s.state is not State.TRACKING for s in steps[12:])
    # nor when the leg must lie nearer the prediction than it does (own_leg_radius_m): a
    # return farther off, in a gate grown while coasting, is not taken for the target's leg
    steps = run(frames, rig, "fusion.own_leg_radius_m=0")
    assert all(s.state is not State.TRACKING for s in steps[12:])


def test_a_pair_about_the_prediction_beats_the_leg_nearer_it() -> None:
    # legs at (1.9, 0) and (2.4, 0), prediction (2, 0), S = 0.04 I: alone T1 is nearer
    # (d^2 0.01 / 0.04 = 0.25) than the pair's mean (2.15, 0) (0.0225 / 0.04 = 0.5625) ...
    cents, ones, legs_ = np.array([[1.9, 0.0], [2.4, 0.0]]), np.ones(2), np.ones(2, dtype=bool)
    d = pair_clusters(cents, ones, legs_, 0.8, PRIOR)
    np.testing.assert_allclose(d.xy[d.target], [1.9, 0.0], atol=1e-12)
    assert d.single(d.target)
    # ... but one leg measures the centre with 0.2^2 more variance: T1 costs
    # 0.01 / 0.08 + ln(0.08^2) = -4.926, the pair 0.5625 + ln(0.04^2) = -5.875
    d = pair_clusters(cents, ones, legs_, 0.8, PRIOR, single_var_m2=0.04)
    np.testing.assert_allclose(d.xy[d.target], [2.15, 0.0], atol=1e-12)
    assert not d.single(d.target)
    np.testing.assert_allclose(np.abs(d.sep[d.target]), [0.5, 0.0], atol=1e-12)


def test_legs_along_the_last_stride_are_a_pair_across_the_heading() -> None:
    # 0.6 m apart along (0.6, 0.8): 0.48 m across a heading along +x (> 0.35), 0 across the
    # stride's line; either heading may hold them
    cents = np.array([[2.0, 0.0], [2.36, 0.48]])
    ones, legs_ = np.ones(2), np.ones(2, dtype=bool)
    prior = (np.array([2.18, 0.24]), 0.04 * np.eye(2), 9.21)
    split = pair_clusters(cents, ones, legs_, 0.8, prior, heading=np.array([1.0, 0.0]),
                          lateral_m=0.35)
    assert len(split) == 2
    both = pair_clusters(cents, ones, legs_, 0.8, prior,
                         heading=np.array([[1.0, 0.0], [0.6, 0.8]]), lateral_m=0.35)
    np.testing.assert_allclose(both.xy, [[2.18, 0.24]], atol=1e-12)


def assert_follows(steps: list[TrackStep], frames: list[Frame], rig: Rig, error_m: float,
                   clear_m: float, clear_from: int = 0) -> None:
    """Tracking in every frame, within ``error_m`` of the truth, and from frame ``clear_from``
    on no other person track within ``clear_m`` of it (none on the target's own legs)."""
    tracking = [s.state is State.TRACKING for s in steps]
    assert all(tracking), tracking.index(False)
    for s, f in zip(steps, frames, strict=True):
        assert f.truth is not None
        assert s.target_xy_m is not None
        truth = in_laser(f, rig, f.truth.target_xy_m)
        assert distance(s.target_xy_m, truth) < error_m
        assert s.frame < clear_from or not any(distance(t.xy_m, truth) < clear_m
                                               for t in s.tracks if not t.is_target)


def test_the_target_keeps_its_legs_through_a_corner(rig: Rig) -> None:
    # walking +x at 0.7 m/s, then +y: across the corner the legs part up to 0.6 m along the
    # body, which turns before the walking direction does; no person track of its own starts
    # on the target's other leg for long
    crowd = Crowd(target=TurningWalker((1.3, 0.0), (0.7, 0.0)), n_frames=45)
    frames = crowd_frames(crowd, rig)
    assert_follows(run(frames, rig), frames, rig, 0.35, 0.5, clear_from=25)


def test_the_first_step_of_a_turn_is_the_target_s_own(rig: Rig) -> None:
    # planted feet at 0.9 m/s; the path turns left at 2 s and the first step of the turn lands
    # across the old heading, about 0.5 m from the foot still planted on the old line (more
    # than leg_lateral_m 0.35), which then lifts: that step is the target's, not a new person
    crowd = Crowd(target=SteppingWalker((1.3, 0.0), (0.9, 0.0), corner_s=2.0), n_frames=45)
    frames = crowd_frames(crowd, rig)
    assert_follows(run(frames, rig), frames, rig, 0.6, 0.7)  # a foot is up to half a step off
    # without the rule that step starts a track of its own and the target, left on the
    # planted foot, coasts on along +x (occluded); with no leash on that track either, it is lost
    steps = run(frames, rig, "fusion.spawn_step_m=0")
    assert any(s.state is State.OCCLUDED for s in steps[20:30])
    steps = run(frames, rig, "fusion.spawn_step_m=0", "fusion.stood_leash_m=0")
    assert steps[-1].state is not State.TRACKING


def test_an_occlusion_never_ends_where_something_that_is_no_leg_stood(rig: Rig) -> None:
    # the target hidden for 1.4 s; a post 0.45 m beside its path (no leg to the classifier)
    # returns as a leg in one scan (1.6 s), 0.46 m from the coasting prediction: inside the
    # gate and own_leg_radius_m, and no one is near, so without the rule it would be taken
    crowd = Crowd(hidden_s=(1.2, 2.6), post_xy=(2.2, 0.45), post_leg_s=(1.6, 1.7), n_frames=36)
    frames = crowd_frames(crowd, rig)
    steps = run(frames, rig)
    assert all(s.state is State.OCCLUDED for s in steps[12:26])
    for s, f in zip(steps[26:], frames[26:], strict=True):  # back on the person's own legs
        assert f.truth is not None
        assert f.truth.target_xy_m is not None
        assert s.state is State.TRACKING
        assert s.target_xy_m is not None
        assert distance(s.target_xy_m, in_laser(f, rig, f.truth.target_xy_m)) < 0.2
    # allowed, the occlusion ends on the post, and the estimate stays with it
    steps = run(frames, rig, "fusion.reacquire_on_fixed=true")
    assert steps[16].state is State.TRACKING
    last, f = steps[-1], frames[-1]
    assert f.truth is not None
    assert f.truth.target_xy_m is not None
    assert last.target_xy_m is None or \
        distance(last.target_xy_m, in_laser(f, rig, f.truth.target_xy_m)) > 0.75


def test_a_track_measured_once_is_dropped_at_its_first_miss(rig: Rig) -> None:
    def others_after_a_miss(*overrides: str) -> list[int]:
        t = create("fusion")
        t.reset(rig, apply_overrides(ReplayConfig(), list(overrides)).tracker("fusion"))
        assert isinstance(t, FusionTracker)
        t._target = CvState.start((0.0, 0.0), 0.1, 0.1)  # far from both
        once = Track(7, CvState.start((3.0, 1.0), 0.12, 1.0), 0, origin=(3.0, 1.0), born_ns=0)
        twice = Track(8, CvState.start((3.0, -1.0), 0.12, 1.0), 0, origin=(3.0, -1.0),
                      born_ns=0, hits=2)
        t._others = [once, twice]
        none = np.zeros((0, 2))
        t._update_others(100_000_000, none, np.zeros(0, dtype=bool), np.zeros(0, dtype=np.int64),
                         {}, ())
        return [k.track_id for k in t._others]

    # tentative (one measurement, confirm_hits = 2): dropped, not left to coast with a gate
    # grown from its unknown velocity; confirmed: coasts
    assert others_after_a_miss() == [8]
    assert others_after_a_miss("fusion.confirm_hits=0") == [7, 8]


def test_a_track_that_missed_takes_a_leg_near_its_prediction_by_hand(rig: Rig) -> None:
    """At the laser's range edge a passer-by is seen one leg at a time: the filter fed by the
    planted leg predicts them standing while the next step lands a stride ahead. That leg
    continues the person's track rather than starting a second one (which took the person's
    identity over when the first ran out of coast: a CLEAR MOT identity switch)."""
    def tracks_after(*overrides: str, hits: int = 6, born_ns: int = 0) -> list[tuple[int, int]]:
        t = create("fusion")
        t.reset(rig, apply_overrides(ReplayConfig(), list(overrides)).tracker("fusion"))
        assert isinstance(t, FusionTracker)
        t._target = CvState.start((0.0, 0.0), 0.1, 0.1)  # far from everything here
        t._stamp_ns = 500_000_000
        stale = Track(1, CvState.start((10.3, 0.5), 0.12, 0.8), 400_000_000, origin=(10.3, 0.5),
                      born_ns=born_ns, hits=hits, walked_m=0.1)
        t._others = [stale]
        t._next_id = 2
        # its next step 0.6 m ahead (within spawn_step_m 0.7), and a leg 1.5 m away
        dets = np.array([[9.7, 0.45], [10.3, -1.0]])
        t._update_others(500_000_000, dets, np.ones(2, dtype=bool),
                         np.full(2, -1, dtype=np.int64), {}, ())
        return [(k.track_id, k.hits) for k in t._others]

    # the step measures track 1 (one hit more); only the far leg starts a track (id 2)
    assert tracks_after() == [(1, 7), (2, 1)]
    assert tracks_after("fusion.track_catch_up=false") == [(1, 6), (2, 1), (3, 1)]
    # a tentative track (fewer than confirm_hits measurements) was dropped at its miss; one
    # that has stood for stood_s without walking (a door frame) takes no one's step
    assert tracks_after(hits=1) == [(2, 1), (3, 1)]
    assert tracks_after(born_ns=-2_000_000_000) == [(1, 6), (2, 1), (3, 1)]


def test_it_waits_for_the_person_rather_than_start_on_a_wall(rig: Rig) -> None:
    # The first three scans miss the person and see only an object 1 m wide 0.9 m away at
    # bearings 10..80 deg (no person-sized cluster): alg1's nearest object is that object.
    frames = []
    for f in crowd_frames(Crowd(n_frames=8), rig):
        r = f.scan.ranges_m.copy()
        a = f.scan.angles
        if f.index < 3:
            r[:] = np.nan
            r[(a >= np.radians(10)) & (a <= np.radians(80))] = 0.9
        frames.append(dataclasses.replace(f, scan=dataclasses.replace(f.scan, ranges_m=r)))
    steps = run(frames, rig)
    assert [s.state for s in steps[:3]] == [State.INIT] * 3  # 0.3 s < init_wait_s = 1 s
    assert all(s.state is State.TRACKING for s in steps[3:])
    for s, f in zip(steps[3:], frames[3:], strict=True):
        assert s.target_xy_m is not None
        assert f.truth is not None
        assert f.truth.target_xy_m is not None
        assert distance(s.target_xy_m, in_laser(f, rig, f.truth.target_xy_m)) < 0.3
    # without the wait it starts on the object at once
    first = run(frames, rig, "fusion.init_wait_s=0")[0]
    truth = frames[0].truth
    assert first.state is State.TRACKING
    assert first.target_xy_m is not None
    assert truth is not None
    assert truth.target_xy_m is not None
    assert distance(first.target_xy_m, in_laser(frames[0], rig, truth.target_xy_m)) > 0.5


def test_a_foot_that_moved_across_the_target_s_way_is_not_its_own_by_hand(rig: Rig) -> None:
    """A look-alike crossing 0.4 m behind the target hides its legs; its swinging foot, moving
    2.8 m/s across the target's way, lands right behind it, and the target took it for its
    own leg (a false positive). While someone is near, a detection that moved across the
    target's way faster than ``cross_leg_mps`` since the scan before is another person's,
    unless it continues a detection that may have been the target's own foot (a turn's step
    moves across the heading the filter still has)."""
    def crossing(*overrides: str, near: bool = True, vel: tuple[float, float] = (0.7, 0.0),
                 stride: tuple[float, float] | None = None,
                 dets: list[list[float]] | None = None,
                 feet: tuple[bool, ...] = (False,) * 4, seen_ns: int = 0) -> list[bool]:
        t = create("fusion")
        on = ["fusion.cross_leg_mps=1.5", *overrides]
        t.reset(rig, apply_overrides(ReplayConfig(), on).tracker("fusion"))
        assert isinstance(t, FusionTracker)
        t._stamp_ns = 100_000_000
        t._target = CvState(np.array([6.2, 0.0, *vel]), np.eye(4) * 0.01)
        if stride is not None:
            t._stride, t._stride_ns = np.array(stride), t._stamp_ns
        if near:  # the crosser's track on its trailing foot, 0.54 m from the target
            t._others = [Track(1, CvState.start((5.9, -0.45), 0.12, 0.8), 100_000_000,
                               origin=(5.9, -0.5), born_ns=0, hits=5)]
        # the scan before (0.1 s): the target's own leg, the crosser's two feet, a leg beside
        t._prev = (0, np.array([[6.24, 0.04], [5.75, -0.22], [5.96, -0.53], [6.3, -0.5]]),
                   np.array(feet))
        t._last_seen_ns = seen_ns  # the target measured at the scan before
        # now: the crosser's swinging foot 0.28 m across (2.8 m/s); its planted foot; the
        # target's leg 0.21 m along; the leg beside 0.1 m across (1 m/s, under 1.5 m/s)
        now = [[5.76, 0.06], [5.96, -0.52], [6.45, 0.06], [6.3, -0.6]] if dets is None else dets
        return t._crossing(np.array(now), 100_000_000).tolist()

    assert crossing() == [True, False, False, False]  # walking along +x
    assert crossing(near=False) == [False] * 4  # alone, nothing to tell it from
    assert crossing("fusion.cross_leg_mps=inf") == [False] * 4  # no such rule
    assert FusionConfig().cross_leg_mps == 1.5
    assert FusionConfig().cross_own_leg
    assert crossing("fusion.cross_leg_mps=3.0") == [False] * 4  # 2.8 m/s is under it
    # walking along +y, the swinging foot moves along its way, and the target's leg across
    assert crossing(vel=(0.0, 0.7)) == [False, False, True, False]
    # standing, the way is the line its legs last parted along; with none, there is no way
    assert crossing(vel=(0.0, 0.0), stride=(1.0, 0.0)) == [True, False, False, False]
    assert crossing(vel=(0.0, 0.0)) == [False] * 4
    # a heading 30 deg off (the filter's, pulled by a back leg): the target's 0.34 m step is
    # 0.17 m across it, over 1.5 m/s x 0.1 s, but more along it than across
    off = (0.7 * np.cos(np.radians(30)), 0.7 * np.sin(np.radians(30)))
    assert crossing(vel=off, dets=[[6.58, 0.04]]) == [False]
    assert crossing(vel=(0.0, 0.7), dets=[[6.58, 0.04]]) == [True]
    # a turn: the target's leg of the scan before swings across its old heading; its own
    # foot, unless ``cross_own_leg`` is off
    mine = (True, False, False, False)
    assert crossing(vel=(0.0, 0.7), feet=mine) == [False] * 4
    assert crossing("fusion.cross_own_leg=false", vel=(0.0, 0.7), feet=mine) == \
        [False, False, True, False]
    assert crossing(feet=mine) == [True, False, False, False]  # the crosser's is still theirs
    # the target unseen at the scan before: its heading is the prediction's, no way to judge
    assert crossing(seen_ns=-100_000_000) == [False] * 4
    assert crossing("fusion.cross_own_leg=false", seen_ns=-100_000_000) == \
        [True, False, False, False]


def test_which_detections_may_be_the_target_s_feet_by_hand(rig: Rig) -> None:
    """For the next scan's crossing test: what the target measured or was associated with,
    and what a track born on its legs (nearer than ``leg_merge_m``, 0.70 m) has; not what a
    track born farther has, nor a free detection."""
    t = create("fusion")
    t.reset(rig, ReplayConfig().tracker("fusion"))
    assert isinstance(t, FusionTracker)
    t._others = [Track(i, CvState.start((0.0, 0.0), 0.12, 0.8), 0, origin=(0.0, 0.0),
                       born_ns=0, born_from_target_m=m) for i, m in ((1, 0.59), (2, 0.71))]
    # detections: associated with the target, track 1 (born 0.59 m away), track 2 (0.71 m),
    # free, free but the target's measurement (a pair's other leg)
    owner = np.array([0, 1, 2, -1, -1])
    assert t._targets_feet(owner, {4}).tolist() == [True, True, False, False, True]
    assert t._targets_feet(np.zeros(0, dtype=np.int64), set()).tolist() == []
