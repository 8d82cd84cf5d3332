"""run_replay: tables, summary, per-frame classes, sinks, worker errors (DESIGN 2, 6, 7, 11).

The scripted tracker below is a third tracker in one module: it reads the frame's truth and puts
its estimate at a known offset, so every frame's class and error can be checked by hand.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import types
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from synth import SynthSpec, Walker, write_recording

from replay.config import ReplayConfig
from replay.errors import DecodeError
from replay.rig import Rig
from replay.runner import run_replay
from replay.sinks import RunMeta, ScoredStep
from replay.table import COLUMNS
from replay.trackers import base
from replay.trackers.base import State, TrackStep, register
from replay.types import Frame

#: Laser-frame offsets of the estimate from the target, by frame index mod 5 (see Scripted).
R = 0.75  # the default fp_radius_m


class Scripted:
    """Puts its estimate relative to the truth target, cycling through five cases.

    0: 0.7 m ahead of the target (correct: 0.7 <= R)
    1: 0.8 m to its left (false positive: 0.8 > R)
    2: no estimate (lost)
    3: on the other person (false positive)
    4: 0.6 m from the target towards the other person, 0.3 m from them (false positive: nearer
       the other person although within R)
    Without truth it says (1.0, 0.0).
    """

    name = "scripted"

    def reset(self, rig: Rig, config: Any) -> None:
        self.rig, self.cfg = rig, config

    def _laser(self, frame: Frame, xy_odom: Any) -> np.ndarray:
        pts = np.asarray(xy_odom, dtype=float).reshape(-1, 2)
        base_xy = frame.pose.from_odom(pts) if frame.pose is not None else pts
        return self.rig.base_to_laser(np.column_stack([base_xy, np.zeros(len(base_xy))]))

    def step(self, frame: Frame) -> TrackStep:
        if frame.index == self.cfg.get("crash_at"):
            if self.cfg["how"] == "decode":
                raise DecodeError("undecodable image", path="fake.jpg")
            if self.cfg["how"] == "exit":
                os._exit(3)
            raise ValueError("a bug in the tracker")
        est: tuple[float, float] | None = (1.0, 0.0)
        truth = frame.truth
        if truth is not None and truth.target_xy_m is not None:
            t = self._laser(frame, truth.target_xy_m)[0]
            o = self._laser(frame, truth.others_xy_m)[0] if len(truth.others_xy_m) else t
            case = frame.index % 5
            if case == 0:
                e = t + np.array([0.7, 0.0])
            elif case == 1:
                e = t + np.array([0.0, 0.8])
            elif case == 3:
                e = o
            elif case == 4:
                e = t + 0.6 * (o - t) / np.linalg.norm(o - t)
            est = None if case == 2 else (float(e[0]), float(e[1]))
        state = State.TRACKING if est is not None else State.SEARCHING
        return TrackStep(frame.index, frame.stamp_ns, state, target_xy_m=est)


if multiprocessing.parent_process() is not None:  # a worker importing this module
    register("scripted")(Scripted)


@pytest.fixture(scope="module")
def scripted() -> Any:
    """Register the scripted tracker in this process for this module's tests only."""
    register("scripted")(Scripted)
    yield
    base._REGISTRY.pop("scripted", None)


def config(**scripted: Any) -> ReplayConfig:
    """Defaults plus the scripted tracker's config: a plain dict, so that unpickling it in a
    worker does not import this module before the worker knows it is one."""
    trackers = dict(ReplayConfig().trackers)
    trackers["scripted"] = dict(scripted)
    return ReplayConfig(trackers=types.MappingProxyType(trackers))


#: The other person walks beside the target, 0.9 m to its right, with the same sway.
BESIDE = SynthSpec(duration_s=5.0, others=(Walker((1.0, -0.9), sway_m=0.25,
                                                   shirt_bgr=(40, 200, 40)),))


@pytest.fixture(scope="module")
def rec(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_recording(tmp_path_factory.mktemp("rec") / "beside", BESIDE).path


@pytest.fixture(scope="module")
def both(rec: Path, tmp_path_factory: pytest.TempPathFactory) -> Any:
    """alg1 and mil over the recording, once for the module."""
    return run_replay(rec, ["alg1", "mil"], ReplayConfig(),
                      out_dir=tmp_path_factory.mktemp("runs"))


def test_tables_have_the_columns_and_dtypes(both: Any) -> None:
    assert set(both.tables) == {"alg1", "mil"}
    assert both.out_dir.name == "beside"
    frames = both.summary["recording"]["frames"]
    assert frames == 50
    for name, path in both.tables.items():
        assert path == both.out_dir / f"{name}.parquet"
        schema = pq.read_schema(path)
        assert [f.name for f in schema] == list(COLUMNS)
        assert {f.name: f.type for f in schema} == COLUMNS
        df = pd.read_parquet(path)
        assert len(df) == frames
        assert df["frame"].tolist() == list(range(frames))
        assert df["frame"].dtype == np.int64
        assert df["stamp_ns"].dtype == np.int64
        assert df["reinit"].dtype == bool
        assert df["camera_used"].dtype == bool
        for col in ("target_x_m", "odom_x_m", "min_rho", "truth_x_m", "error_m", "n1"):
            assert df[col].dtype == np.float64
        assert set(df["state"]) <= {"init", "tracking", "searching", "lost"}
        assert set(df["frame_class"]) <= {"correct", "false_positive", "lost", "unscored"}
        assert df["truth_x_m"].notna().all()
        # an estimate has an odom position exactly when it has a laser position (pose known)
        assert (df["target_x_m"].notna() == df["odom_x_m"].notna()).all()
        assert ((df["frame_class"] == "lost") == df["target_x_m"].isna()).all()
        assert df["others_x_m"].map(len).eq(1).all()
    mil = pd.read_parquet(both.tables["mil"])
    assert mil["min_rho"].isna().all()


def test_summary_has_the_keys_of_design_11(both: Any) -> None:
    s = json.loads(both.summary_path.read_text())
    assert s == both.summary
    assert set(s) == {"recording", "trackers", "manifest"}
    assert set(s["recording"]) == {"path", "sha256", "format", "duration_s", "frames"}
    assert len(s["recording"]["sha256"]) == 64
    assert set(s["trackers"]) == {"alg1", "mil"}
    for entry in s["trackers"].values():
        assert {"paper", "continuous", "config"} <= set(entry)
        assert set(entry["paper"]) == {"ended_by", "end_stamp_ns", "l_m", "L_m", "robot_m", "fp",
                                       "mu_basis", "l_s", "L_s"}
        assert entry["paper"]["ended_by"] in ("false_positive", "lost", "end")
        assert "share_correct" in entry["continuous"]
        assert sum(entry["states"].values()) == s["recording"]["frames"]
    assert s["trackers"]["alg1"]["config"]["theta"] == 34.0
    assert {"replay_version", "dependencies", "seed", "created"} <= set(s["manifest"])
    assert both.rrd_path is None


def test_frame_classes_by_hand(rec: Path, tmp_path: Path, scripted: Any) -> None:
    res = run_replay(rec, ["scripted"], config(), out_dir=tmp_path)
    df = pd.read_parquet(res.tables["scripted"])
    case = df["frame"] % 5
    expected = {0: "correct", 1: "false_positive", 2: "lost", 3: "false_positive",
                4: "false_positive"}
    assert (df["frame_class"] == case.map(expected)).all()
    gap = np.hypot(df["truth_x_m"] - df["others_x_m"].str[0],
                   df["truth_y_m"] - df["others_y_m"].str[0])
    np.testing.assert_allclose(df["error_m"][case == 0], 0.7, atol=1e-9)
    np.testing.assert_allclose(df["error_m"][case == 1], 0.8, atol=1e-9)
    assert df["error_m"][case == 2].isna().all()
    np.testing.assert_allclose(df["error_m"][case == 3], gap[case == 3], atol=1e-9)
    np.testing.assert_allclose(df["error_m"][case == 4], 0.6, atol=1e-9)
    # the other person walks 0.9 m beside the target (interpolated truth: nearly exact)
    np.testing.assert_allclose(gap, 0.9, atol=0.02)
    # the estimate in odom is the target's truth plus the offset
    c0 = df[case == 0]
    np.testing.assert_allclose(np.hypot(c0["odom_x_m"] - c0["truth_x_m"],
                                        c0["odom_y_m"] - c0["truth_y_m"]), 0.7, atol=1e-9)
    paper = res.summary["trackers"]["scripted"]["paper"]
    assert paper["ended_by"] == "false_positive"
    assert paper["fp"] == 1
    assert paper["end_stamp_ns"] == int(df["stamp_ns"][1])
    assert res.summary["trackers"]["scripted"]["states"]["searching"] == int((case == 2).sum())
    # stepped in this process instead, the table is the same
    local = run_replay(rec, ["scripted"], config(), out_dir=tmp_path / "local", isolate=False)
    assert local.tables["scripted"].read_bytes() == res.tables["scripted"].read_bytes()


def test_without_truth_frames_are_unscored(tmp_path: Path, scripted: Any) -> None:
    rec = write_recording(tmp_path / "notruth", SynthSpec(duration_s=2.0, truth=False)).path
    res = run_replay(rec, ["scripted"], config(), out_dir=tmp_path / "runs")
    df = pd.read_parquet(res.tables["scripted"])
    assert (df["frame_class"] == "unscored").all()
    assert df["error_m"].isna().all()
    assert df["truth_x_m"].isna().all()
    assert (df["target_x_m"] == 1.0).all()
    entry = res.summary["trackers"]["scripted"]
    assert entry["scored"] is False
    assert entry["paper"]["ended_by"] is None


def test_without_pose_truth_moves_into_the_laser_frame(tmp_path: Path, scripted: Any) -> None:
    spec = SynthSpec(duration_s=2.0, odom=False, others=BESIDE.others)
    rec = write_recording(tmp_path / "nopose", spec).path
    res = run_replay(rec, ["scripted"], config(), out_dir=tmp_path / "runs")
    df = pd.read_parquet(res.tables["scripted"])
    assert df["robot_x_m"].isna().all()
    assert df["odom_x_m"].isna().all()
    case = df["frame"] % 5
    np.testing.assert_allclose(df["error_m"][case == 0], 0.7, atol=1e-9)
    assert (df["frame_class"][case == 0] == "correct").all()
    assert (df["frame_class"][case == 1] == "false_positive").all()
    assert (df["frame_class"][case == 2] == "lost").all()


class Recorder:
    """A sink that remembers what it was given."""

    def __init__(self) -> None:
        self.meta: RunMeta | None = None
        self.frames: list[tuple[int, dict[str, ScoredStep]]] = []
        self.closed: list[Mapping[str, Any] | None] = []

    def open(self, meta: RunMeta) -> None:
        self.meta = meta

    def frame(self, frame: Frame, steps: Mapping[str, ScoredStep]) -> None:
        self.frames.append((frame.index, dict(steps)))

    def close(self, summary: Mapping[str, Any] | None) -> None:
        self.closed.append(summary)


def test_sinks_see_every_frame_with_every_tracker(rec: Path, tmp_path: Path,
                                                  scripted: Any) -> None:
    sink = Recorder()
    seen: list[tuple[int, int | None]] = []
    res = run_replay(rec, ["scripted"], config(), out_dir=tmp_path, sinks=[sink],
                     progress=lambda done, total: seen.append((done, total)), start_s=1.0,
                     end_s=2.0)
    assert sink.meta is not None
    assert sink.meta.trackers == ("scripted",)
    assert sink.meta.recording_sha256 == res.summary["recording"]["sha256"]
    n = res.summary["recording"]["frames"]
    assert 0 < n < 50
    assert [i for i, _ in sink.frames] == pd.read_parquet(res.tables["scripted"])["frame"].tolist()
    assert all(set(steps) == {"scripted"} for _, steps in sink.frames)
    assert sink.closed == [res.summary]
    assert [d for d, _ in seen] == list(range(1, n + 1))


@pytest.mark.parametrize(("how", "error"), [("decode", DecodeError), ("bug", RuntimeError),
                                            ("exit", RuntimeError)])
def test_worker_failures_reach_the_caller(rec: Path, tmp_path: Path, scripted: Any, how: str,
                                          error: type[Exception]) -> None:
    sink = Recorder()
    with pytest.raises(error) as info:
        run_replay(rec, ["scripted"], config(crash_at=20, how=how), out_dir=tmp_path,
                   sinks=[sink])
    if how == "decode":
        assert str(info.value) == "fake.jpg: undecodable image"
    elif how == "bug":
        assert "a bug in the tracker" in str(info.value)
    else:
        assert "exited (code 3)" in str(info.value)
    assert sink.closed == [None]
    assert not any(tmp_path.rglob("*.parquet"))
    assert not any(tmp_path.rglob("summary.json"))
    assert multiprocessing.active_children() == []


def test_unknown_tracker_is_a_config_error(rec: Path, tmp_path: Path) -> None:
    from replay.errors import ConfigError

    with pytest.raises(ConfigError, match="unknown tracker 'nope'"):
        run_replay(rec, ["nope"], ReplayConfig(), out_dir=tmp_path)


def test_truncated_recording_gives_the_frames_read(tmp_path: Path, scripted: Any,
                                                   caplog: pytest.LogCaptureFixture) -> None:
    rec = write_recording(tmp_path / "cut.mcap", SynthSpec(duration_s=3.0)).path
    with open(rec, "r+b") as fh:
        fh.truncate(int(rec.stat().st_size * 0.6))
    with caplog.at_level("WARNING", logger="replay"):
        res = run_replay(rec, ["scripted"], config(), out_dir=tmp_path / "runs")
    n = res.summary["recording"]["frames"]
    assert 0 < n < 30
    assert len(pd.read_parquet(res.tables["scripted"])) == n
    assert sum("truncated" in r.getMessage() for r in caplog.records) == 1


def test_a_tracker_defined_in_main_needs_isolate_false(rec: Path, tmp_path: Path) -> None:
    from replay.errors import ConfigError

    class InMain(Scripted):
        pass

    InMain.__module__ = "__main__"  # as if defined in a notebook cell
    register("in-main")(InMain)
    try:
        cfg = config()
        cfg = ReplayConfig(trackers=types.MappingProxyType({**cfg.trackers, "in-main": {}}))
        with pytest.raises(ConfigError, match="script or notebook"):
            run_replay(rec, ["in-main"], cfg, out_dir=tmp_path)
        res = run_replay(rec, ["in-main"], cfg, out_dir=tmp_path, end_s=1.0, isolate=False)
        assert res.summary["recording"]["frames"] > 0
    finally:
        base._REGISTRY.pop("in-main", None)
