"""fusion: the motion gate, coasting through occlusion, crossings, the Kalman filter, probing and
determinism (issue 10), on synthetic frames."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from fusion_frames import Crowd, crowd_frames, distance, in_laser, legs
from synth import SynthSpec, Walker, write_recording

from replay.config import ReplayConfig
from replay.fusion_config import FusionConfig
from replay.lrf_image import px_to_laser
from replay.rig import Rig, load_profile
from replay.runner import run_replay
from replay.trackers import Event, Probing, Rejection, State, TrackStep, create
from replay.trackers.kalman import CvState, chi2_2dof
from replay.types import Frame


@pytest.fixture(scope="module")
def rig() -> Rig:
    return load_profile("tiago-webcam")


def run(name: str, frames: list[Frame], rig: Rig) -> list[TrackStep]:
    t = create(name)
    t.reset(rig, ReplayConfig().tracker(name))
    return [t.step(f) for f in frames]


def errors(steps: list[TrackStep], frames: list[Frame], rig: Rig) -> list[float | None]:
    """Per frame, the laser-frame distance of the estimate to the target (None: no estimate)."""
    out: list[float | None] = []
    for s, f in zip(steps, frames, strict=True):
        assert f.truth is not None
        assert f.truth.target_xy_m is not None
        truth = in_laser(f, rig, f.truth.target_xy_m)
        out.append(None if s.target_xy_m is None else distance(s.target_xy_m, truth))
    return out


def test_chi2_and_constant_velocity_prediction_by_hand() -> None:
    assert chi2_2dof(0.99) == pytest.approx(-2 * math.log(0.01))  # 9.2103
    s = CvState(np.array([1.0, 2.0, 0.5, -0.2]), np.diag([0.1, 0.1, 0.2, 0.2]))
    p = s.predict(0.5, 2.0)  # dt = 0.5 s, q = 2^2 = 4
    assert p.x == pytest.approx([1.0 + 0.5 * 0.5, 2.0 - 0.5 * 0.2, 0.5, -0.2])
    # P' = F P F^T + Q: position 0.1 + dt^2 0.2 + q dt^3/3, cross dt 0.2 + q dt^2/2, velocity
    # 0.2 + q dt
    assert p.P[0, 0] == pytest.approx(0.1 + 0.25 * 0.2 + 4 * 0.125 / 3)
    assert p.P[1, 1] == pytest.approx(0.1 + 0.25 * 0.2 + 4 * 0.125 / 3)
    assert p.P[0, 2] == pytest.approx(0.5 * 0.2 + 4 * 0.25 / 2)
    assert p.P[2, 2] == pytest.approx(0.2 + 4 * 0.5)
    assert p.P[0, 1] == 0.0
    assert p.P[0, 3] == 0.0
    # the innovation covariance adds R = 0.1^2 I; a point 1 m along x is 1 / (P00 + 0.01) away
    assert s.mahalanobis2([[2.0, 2.0]], 0.1)[0] == pytest.approx(1.0 / 0.11)
    # an update with a measurement at the prediction leaves the mean and shrinks P
    u = p.update(p.position, 0.1)
    assert u.x == pytest.approx(p.x)
    assert u.P[0, 0] < p.P[0, 0]


def test_gate_refuses_a_teleport(rig: Rig) -> None:
    crowd = Crowd(teleport_s=2.0, teleport_m=0.6, n_frames=26)
    frames = crowd_frames(crowd, rig)
    tracker = create("fusion")
    tracker.reset(rig, ReplayConfig().tracker("fusion"))
    steps, probed = [], []
    for f in frames:
        steps.append(tracker.step(f))
        if f.index == 20:  # rho over a 0.1 m grid around the teleported person
            assert isinstance(tracker, Probing)
            new = in_laser(f, rig, crowd.target_xy(2.0))
            grid = [(new[0] + dx, new[1] + dy) for dx in np.arange(-0.1, 0.11, 0.02)
                    for dy in np.arange(-0.1, 0.11, 0.02)]
            probed = [(xy, tracker.probe(f, xy)) for xy in grid]
    err = errors(steps, frames, rig)
    assert all(e is not None and e < 0.35 for e in err[:20])  # tracking before the jump
    at = steps[20]
    assert at.state is State.OCCLUDED
    assert at.target_xy_m is None
    assert at.gate is not None
    # the teleported person is outside the gate: (p - c)^T S^-1 (p - c) > chi2
    new = in_laser(frames[20], rig, crowd.target_xy(2.0))
    d = np.asarray(new) - np.asarray(at.gate.center_xy_m)
    assert d @ np.linalg.inv(np.asarray(at.gate.cov)) @ d > at.gate.chi2
    # ... although it is a leg detection, which a tracked target takes whatever its rho: no
    # candidate is even laid on it (candidates go around the detections inside the gate)
    assert probed
    assert all(r is not None for _, r in probed)
    cand = px_to_laser(np.asarray(at.candidates_px), FusionConfig().lrf)
    assert min(distance(xy, new) for xy in cand) > 0.15
    assert Rejection.ACCEPTED not in at.candidates_why
    # it is taken again only once the coasting gate has grown over one of its legs
    back = next(i for i in range(21, len(steps)) if steps[i].target_xy_m is not None)
    gate = steps[back].gate
    assert gate is not None
    assert steps[back].state is State.TRACKING
    assert Event.REACQUIRED in steps[back].events
    t_s = back * 0.1
    feet = [in_laser(frames[back], rig, tuple(p))
            for p in legs(crowd.target, crowd.target_xy(t_s), t_s)]
    s_inv = np.linalg.inv(np.asarray(gate.cov))
    d2 = [(p - gate.center_xy_m) @ s_inv @ (p - gate.center_xy_m) for p in feet]
    assert min(d2) <= gate.chi2
    d2_before = [(p - at.gate.center_xy_m) @ np.linalg.inv(np.asarray(at.gate.cov))
                 @ (p - at.gate.center_xy_m) for p in feet]
    assert min(d2_before) > at.gate.chi2


def test_coasting_through_a_1_5_s_occlusion_keeps_the_identity(rig: Rig) -> None:
    crowd = Crowd(hidden_s=(1.5, 3.0), n_frames=45)
    frames = crowd_frames(crowd, rig)
    steps = run("fusion", frames, rig)
    hidden = [s for s, f in zip(steps, frames, strict=True)
              if crowd.hidden((f.stamp_ns - frames[0].stamp_ns) / 1e9)]
    assert len(hidden) == 15
    assert all(s.state is State.OCCLUDED and s.target_xy_m is None for s in hidden)
    # the gate coasts with the person and grows while unseen
    areas = [np.linalg.det(np.asarray(s.gate.cov)) for s in hidden if s.gate is not None]
    assert areas == sorted(areas)
    assert areas[-1] > 4 * areas[0]
    err = errors(steps, frames, rig)
    after = err[31:]
    assert steps[-1].state is State.TRACKING
    assert all(e is not None and e < 0.35 for e in after[3:])
    targets = [t for s in steps for t in s.tracks if t.is_target]
    assert {t.track_id for t in targets} == {0}


def test_a_crossing_person_does_not_take_the_target(rig: Rig) -> None:
    # The crosser goes from left (+y) to right 0.6 m behind the target, level with it at 1.5 s.
    target = Walker((1.3, 0.0), (0.5, 0.0))
    crosser = Walker((1.3 + 0.6, 1.5), (0.5, -1.0), shirt_bgr=(40, 200, 40))
    crowd = Crowd(target=target, others=(crosser,), n_frames=35)
    frames = crowd_frames(crowd, rig)
    steps = run("fusion", frames, rig)
    err = errors(steps, frames, rig)
    assert all(e is None or e < 0.35 for e in err)
    assert sum(e is not None for e in err) >= 30
    assert steps[-1].state is State.TRACKING
    # the crosser is its own identity, never the target
    seen = 0
    for s, f in zip(steps, frames, strict=True):
        assert f.truth is not None
        crosser_l = in_laser(f, rig, tuple(f.truth.others_xy_m[0]))
        near = [t for t in s.tracks if distance(t.xy_m, crosser_l) < 0.3]
        assert not any(t.is_target for t in near)
        seen += bool(near)
    assert seen >= 0.8 * len(steps)
    assert {t.track_id for s in steps for t in s.tracks if t.is_target} == {0}


def test_without_odometry_it_tracks_in_the_laser_frame(rig: Rig) -> None:
    frames = crowd_frames(Crowd(odometry=False, n_frames=20), rig)
    steps = run("fusion", frames, rig)
    assert all(s.state is State.TRACKING for s in steps)


def test_probe_gives_rho_at_a_point_and_nothing_before_init(rig: Rig) -> None:
    frames = crowd_frames(Crowd(n_frames=5), rig)
    for name in ("fusion", "alg1"):
        t = create(name)
        assert isinstance(t, Probing)
        t.reset(rig, ReplayConfig().tracker(name))
        assert t.probe(frames[0], (1.0, 0.0)) is None
        first = t.step(frames[0])
        assert first.target_xy_m is not None
        at_p = t.probe(frames[0], first.target_xy_m)
        assert at_p is not None
        assert at_p.rho == pytest.approx(0.0, abs=1e-9)
        step = t.step(frames[1])
        far = t.probe(frames[1], (0.0, 2.3))  # an empty patch: its n0 alone is d = 75 or more
        assert far is not None
        assert far.rho == pytest.approx(sum(far.terms))
        assert far.rho >= 34
        if step.chosen_terms is not None:
            assert step.chosen_terms.rho == pytest.approx(step.min_rho)


def test_alg1_steps_do_not_change_when_probed(rig: Rig) -> None:
    frames = crowd_frames(Crowd(n_frames=12), rig)
    plain = run("alg1", frames, rig)
    t = create("alg1")
    t.reset(rig, ReplayConfig().tracker("alg1"))
    probed = []
    for f in frames:
        probed.append(t.step(f))
        assert isinstance(t, Probing)
        t.probe(f, (1.0, 0.1))
    assert [s.target_px for s in probed] == [s.target_px for s in plain]
    assert [s.min_rho for s in probed] == [s.min_rho for s in plain]


def test_bad_config_is_one_error() -> None:
    from replay.config import load_config
    from replay.errors import ConfigError

    with pytest.raises(ConfigError, match="gate_p"):
        load_config(None, ["fusion.gate_p=1.5"])
    assert FusionConfig().lambda_7 >= FusionConfig().theta or FusionConfig().lambda_6 > 1


def test_fresh_processes_give_identical_fusion_tables(tmp_path: Path) -> None:
    spec = SynthSpec(duration_s=3.0, others=(Walker((3.0, -0.8), (0.3, 0.0),
                                                    shirt_bgr=(40, 200, 40)),))
    rec = write_recording(tmp_path / "walk.mcap", spec).path
    a = run_replay(rec, ["fusion"], ReplayConfig(), out_dir=tmp_path / "a")
    b = run_replay(rec, ["fusion", "mil"], ReplayConfig(), out_dir=tmp_path / "b")
    assert a.tables["fusion"].read_bytes() == b.tables["fusion"].read_bytes()
    import pandas as pd

    df = pd.read_parquet(a.tables["fusion"])
    assert (df["state"] == "tracking").sum() > len(df) // 2
