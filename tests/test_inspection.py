"""rho at the truth, the chosen point and the runners-up (replay.inspection, alg1.probe)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from person_frames import Scene, make_frames, truth_in_laser

from replay import inspection
from replay.config import Alg1Config, N0Columns, ReplayConfig, apply_overrides
from replay.lrf_image import laser_to_px, px_to_laser, round_px
from replay.rig import load_profile
from replay.runner import run_replay
from replay.stepping import LocalSteps
from replay.trackers import Probing, create
from replay.trackers.base import State, TrackStep

COMMON = Alg1Config(n0_columns=N0Columns.COMMON)


def _stepped(n: int = 6) -> tuple[object, list, list[TrackStep]]:
    rig = load_profile("tiago-webcam")
    frames = make_frames(Scene(n_frames=n))
    tracker = create("alg1")
    tracker.reset(rig, COMMON)
    steps = [tracker.step(f) for f in frames]
    return tracker, frames, steps


def test_alg1_probes_and_mil_does_not() -> None:
    assert isinstance(create("alg1"), Probing)
    assert not isinstance(create("mil"), Probing)


def test_rho_at_a_point_equals_evaluate_there() -> None:
    tracker, frames, _ = _stepped()
    rig = load_profile("tiago-webcam")
    xy = truth_in_laser(frames[-1], rig)
    got = tracker.probe(frames[-1], (float(xy[0]), float(xy[1])))
    assert got is not None
    px = round_px(laser_to_px(np.array([xy]), COMMON.lrf))
    ev = tracker.evaluate(px)
    assert got.rho == ev.rho[0]
    assert got.terms == tuple(ev.terms[0])
    # Terms are the weighted n0..n7 and sum to rho.
    assert sum(got.terms) == pytest.approx(got.rho)


def test_probe_refuses_another_frame() -> None:
    tracker, frames, _ = _stepped()
    assert tracker.probe(frames[0], (1.0, 0.0)) is None  # the last step was frames[-1]


def test_probe_does_not_change_the_steps() -> None:
    # Without images: the camera MIL draws from a process-wide random state (DESIGN 6), so two
    # trackers with a camera in one process differ anyway.
    rig = load_profile("tiago-webcam")
    frames = make_frames(Scene(n_frames=8, images=False))
    tracker = create("alg1")
    tracker.reset(rig, COMMON)
    plain = [tracker.step(f) for f in frames]
    src = LocalSteps("alg1", "replay.trackers.alg1", rig, COMMON)
    probed = [src.step_for(f) for f in frames]
    for a, b in zip(plain, probed, strict=True):
        assert (a.state, a.target_px, a.min_rho) == (b.state, b.target_px, b.min_rho)
        assert np.array_equal(a.candidates_rho, b.candidates_rho)
    assert all(b.truth_terms is not None for b in probed)


def test_truth_terms_are_the_best_near_the_truth(monkeypatch: pytest.MonkeyPatch) -> None:
    rig = load_profile("tiago-webcam")
    frames = make_frames(Scene(n_frames=5))
    tracker = create("alg1")
    tracker.reset(rig, COMMON)
    for f in frames:
        step = tracker.step(f)
    xy = truth_in_laser(frames[-1], rig)
    # Radius 0: exactly rho at the truth's pixel.
    monkeypatch.setattr(inspection, "TRUTH_RADIUS_M", 0.0)
    out = inspection.inspect_step(tracker, frames[-1], step, rig, COMMON)
    ev = tracker.evaluate(round_px(laser_to_px(np.array([xy]), COMMON.lrf)))
    assert out.truth_terms is not None
    assert out.truth_terms.rho == ev.rho[0]
    # The default radius: the minimum over the truth and its sunflower, never worse.
    monkeypatch.undo()
    near = inspection.inspect_step(tracker, frames[-1], step, rig, COMMON)
    pts = inspection.near_points((float(xy[0]), float(xy[1])))
    assert len(pts) == inspection.TRUTH_POINTS + 1
    assert np.all(np.hypot(*(pts - xy).T) <= inspection.TRUTH_RADIUS_M + 1e-12)
    ev_near = tracker.evaluate(round_px(laser_to_px(pts, COMMON.lrf)))
    assert near.truth_terms is not None
    assert near.truth_terms.rho == ev_near.rho.min()
    assert near.truth_terms.rho <= out.truth_terms.rho
    # chosen_terms at the estimate equal min_rho, the tracker's own argmin.
    assert near.chosen_terms is not None
    assert near.chosen_terms.rho == pytest.approx(step.min_rho)


def test_runners_up_are_apart_from_the_chosen_point() -> None:
    tracker, frames, steps = _stepped()
    step = steps[-1]
    chosen = inspection.chosen_point(step, COMMON.lrf)
    ups = inspection.runner_up_points(step, chosen, COMMON.lrf)
    assert len(ups) == 2
    assert np.all(np.hypot(*(ups - np.asarray(chosen)).T) >= inspection.RUNNER_UP_GAP_M)
    assert np.hypot(*(ups[0] - ups[1])) >= inspection.RUNNER_UP_GAP_M
    # They are candidates, best first.
    cand_xy = px_to_laser(step.candidates_px, COMMON.lrf)
    rho_of = [float(step.candidates_rho[np.argmin(np.hypot(*(cand_xy - u).T))]) for u in ups]
    assert rho_of == sorted(rho_of)
    out = inspection.inspect_step(tracker, frames[-1], step, load_profile("tiago-webcam"), COMMON)
    assert [t.rho for t in out.runner_up_terms] == pytest.approx(rho_of)


def test_mil_steps_come_back_unchanged() -> None:
    rig = load_profile("tiago-webcam")
    frame = make_frames(Scene(n_frames=1))[0]
    step = TrackStep(frame.index, frame.stamp_ns, State.TRACKING)
    assert inspection.inspect_step(object(), frame, step, rig, None) is step


def test_table_holds_truth_and_chosen_terms(tmp_path: Path) -> None:
    from synth import SynthSpec, write_recording

    rec = write_recording(tmp_path / "walk.mcap", SynthSpec(duration_s=2.0)).path
    cfg = apply_overrides(ReplayConfig(), ["alg1.n0_columns=common"])
    res = run_replay(rec, ["alg1", "mil"], cfg, out_dir=tmp_path / "runs", isolate=False)
    alg1 = pd.read_parquet(res.tables["alg1"])
    mil = pd.read_parquet(res.tables["mil"])
    tracking = alg1[alg1["state"] == "tracking"]
    assert tracking["truth_rho"].notna().all()
    sums = tracking[[f"truth_n{i}" for i in range(8)]].sum(axis=1)
    assert np.allclose(sums, tracking["truth_rho"])
    later = tracking.iloc[1:]  # the init step's min_rho is rho(P, P) = 0
    assert np.allclose(later["chosen_rho"], later["min_rho"])
    assert mil["truth_rho"].isna().all()
    assert mil["chosen_rho"].isna().all()
    assert (alg1["truth_returns"] >= 0).all()
