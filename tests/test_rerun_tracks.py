"""The gate, person tracks and candidates' reasons in Rerun (replay.rerun_tracks), read back."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fusion_frames import Crowd, crowd_frames
from test_rerun_log import Rrd

from replay.config import ReplayConfig
from replay.rerun_log import RerunSink
from replay.rerun_tracks import ellipse
from replay.rig import load_profile
from replay.runner import score_step
from replay.sinks import RunMeta
from replay.trackers import Gate, create

TRACKERS = ("alg1", "fusion")


def test_ellipse_is_the_chi2_contour() -> None:
    gate = Gate((1.0, -0.5), ((4.0, 0.0), (0.0, 1.0)), 2.0)
    pts = ellipse(gate, 40)
    d = pts - np.array([1.0, -0.5])
    assert np.einsum("ni,ij,nj->n", d, np.linalg.inv(np.asarray(gate.cov)), d) == \
        pytest.approx(np.full(41, 2.0))
    # semi-axes sqrt(4 * 2) along x and sqrt(1 * 2) along y
    assert np.abs(d[:, 0]).max() == pytest.approx(np.sqrt(8.0), rel=1e-3)
    assert np.abs(d[:, 1]).max() == pytest.approx(np.sqrt(2.0), rel=1e-2)
    assert pts[0] == pytest.approx(pts[-1])


@pytest.fixture(scope="module")
def rrd(tmp_path_factory: pytest.TempPathFactory) -> Rrd:
    rig = load_profile("tiago-webcam")
    cfg = ReplayConfig()
    frames = crowd_frames(Crowd(teleport_s=1.0, teleport_m=0.9, n_frames=14), rig)
    trackers = {t: create(t) for t in TRACKERS}
    for name, t in trackers.items():
        t.reset(rig, cfg.tracker(name))
    path = tmp_path_factory.mktemp("rr") / "tracks.rrd"
    sink = RerunSink(rrd_path=path)
    sink.open(RunMeta(recording_path=Path("crowd.mcap"), recording_name="crowd",
                      recording_sha256="0" * 64, recording_format="mcap-ros2", rig=rig,
                      config=cfg, trackers=TRACKERS, replay_version="0.1.0"))
    for f in frames:
        sink.frame(f, {name: score_step(f, t.step(f), rig, 0.75) for name, t in trackers.items()})
    sink.close({"trackers": {}})
    return Rrd(path)


def test_fusion_logs_gate_tracks_and_reasons_under_its_name(rrd: Rrd) -> None:
    for p in ("world/fusion/gate", "world/fusion/gate/prediction", "world/fusion/tracks",
              "lrf/fusion/gate", "lrf/fusion/tracks", "lrf/fusion/why",
              "follow/odom/fusion/gate", "follow/odom/fusion/gate/prediction",
              "follow/odom/fusion/tracks"):
        assert f"/{p}" in rrd.chunks, p
    # alg1's steps carry none of it, so it gets no such entities
    assert not [p for p in rrd.chunks if p.startswith(("/world/alg1/gate", "/lrf/alg1/why",
                                                        "/world/alg1/tracks"))]


def test_gate_is_labelled_with_the_state_and_candidates_with_their_reason(rrd: Rrd) -> None:
    labels = [str(v) for v in rrd.values("/world/fusion/gate", "labels")]
    assert any("tracking" in v for v in labels)
    assert any("occluded" in v for v in labels)  # the teleport at 1 s is refused
    why = " ".join(str(v) for v in rrd.values("/lrf/fusion/why", "labels"))
    assert "accepted (rho" in why
    assert "gate (rho" in why or "other_track (rho" in why
    tracks = " ".join(str(v) for v in rrd.values("/world/fusion/tracks", "labels"))
    assert "#0 target" in tracks
    on_map = " ".join(str(v) for v in rrd.values("/follow/odom/fusion/tracks", "labels"))
    assert "#0 target" in on_map
