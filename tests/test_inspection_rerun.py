"""The Rerun side of inspection: the time timeline, episode events, rho at the truth, decisions;
and simulated stamps that do not read 1970."""

from __future__ import annotations

import dataclasses
import datetime as dt
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from test_rerun_log import DT_NS, T0_NS, Rrd, _frames, _meta

from replay.attribution import episodes
from replay.rerun_log import TIMELINE_SECONDS, RerunSink, decision_markdown
from replay.sinks import FrameClass, ScoredStep
from replay.trackers.base import RhoTerms, State

#: alg1 flickers: lost, back for one frame, lost again, then back for good.
FLICKER = ["correct", "lost", "correct", "lost", "lost", "correct"]
CHOSEN = RhoTerms(12.0, (9.0, 1.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0))
TRUTH = RhoTerms(21.5, (18.0, 1.0, 0.0, 2.0, 0.0, 0.0, 0.5, 0.0))


def _flickering() -> list[tuple[object, dict[str, ScoredStep]]]:
    out = []
    for (frame, steps), cls in zip(_frames(), FLICKER, strict=True):
        s = steps["alg1"]
        step = dataclasses.replace(
            s.step, state=State.TRACKING if cls == "correct" else State.SEARCHING,
            target_xy_m=s.step.target_xy_m if cls == "correct" else None,
            chosen_terms=CHOSEN, truth_terms=TRUTH,
            runner_up_terms=(RhoTerms(14.0, (10.0, 2.0, 0, 2.0, 0, 0, 0, 0)),))
        err = s.error_m if cls == "correct" else float("nan")
        out.append((frame, {**steps, "alg1": ScoredStep(step, s.odom_xy_m, err, cls)}))
    return out


def _table(frames: list[tuple[object, dict[str, ScoredStep]]]) -> pd.DataFrame:
    rows = []
    for frame, steps in frames:
        s = steps["alg1"]
        rows.append({"frame": frame.index, "stamp_ns": frame.stamp_ns,  # type: ignore[attr-defined]
                     "state": str(s.step.state), "frame_class": s.frame_class,
                     "target_x_m": np.nan if s.step.target_xy_m is None else 1.0,
                     "min_rho": 40.0, "chosen_rho": 40.0, "truth_rho": 38.0,
                     **{f"truth_n{i}": v for i, v in enumerate([37.0, 1] + [0] * 6)},
                     **{f"chosen_n{i}": v for i, v in enumerate([37.0, 3] + [0] * 6)}})
    return pd.DataFrame(rows)


@pytest.fixture(scope="module")
def flicker_rrd(tmp_path_factory: pytest.TempPathFactory) -> Rrd:
    frames = _flickering()
    eps = episodes(_table(frames), merge_gap_s=0.5, theta=34.0)
    path = tmp_path_factory.mktemp("flicker") / "replay.rrd"
    sink = RerunSink(rrd_path=path)
    sink.open(_meta())
    for frame, steps in frames:
        sink.frame(frame, steps)  # type: ignore[arg-type]
    sink.close({"trackers": {"alg1": {"episodes": [e.to_dict() for e in eps]}}})
    return Rrd(path)


def test_time_timeline_starts_at_zero(flicker_rrd: Rrd) -> None:
    tab = flicker_rrd.table("/lrf/image")
    secs = sorted(v for v in tab.column(TIMELINE_SECONDS).to_pylist() if v is not None)
    # A duration timeline: nanoseconds since the first scan, one frame every DT_NS.
    as_ns = [int(v.total_seconds() * 1e9) if hasattr(v, "total_seconds") else int(v)
             for v in secs]
    assert as_ns == [i * DT_NS for i in range(len(FLICKER))]
    scalars = flicker_rrd.table("/metrics/alg1/rho")
    assert min(v for v in scalars.column(TIMELINE_SECONDS).to_pylist() if v is not None) in (
        0, dt.timedelta(0))


def test_flicker_is_one_episode_event(flicker_rrd: Rrd) -> None:
    tab = flicker_rrd.table("/events/alg1")
    texts = [t[0] if t else None for t in tab.column(next(
        n for n in tab.column_names if n.endswith(":text"))).to_pylist()]
    levels = [lv[0] if lv else None for lv in tab.column(next(
        n for n in tab.column_names if n.endswith(":level"))).to_pylist()]
    pairs = [(lv, t) for lv, t in zip(levels, texts, strict=True) if t]
    lost = [p for p in pairs if " lost for " in p[1]]
    # Lost at frames 1 and 3-4 with one correct frame (0.2 s) between: one episode of 0.4 s.
    assert lost == [("WARN", "alg1 lost for 0.4 s (3 frames, 2 flickers merged): cause scoring "
                             "(n0 37.0, n1 1.0)")]
    back = [p for p in pairs if "reacquired" in p[1]]
    assert back == [("INFO", "alg1 reacquired the target after a loss of 0.4 s")]
    assert not [p for p in pairs if p[1].endswith("lost")]  # no per-frame lost lines


def test_truth_rho_is_logged_beside_min_rho(flicker_rrd: Rrd) -> None:
    truth = [v[0] for v in flicker_rrd.column("/metrics/alg1/truth_rho", ":scalars")]
    assert truth == [TRUTH.rho] * len(FLICKER)
    labels = flicker_rrd.values("/lrf/alg1/truth_rho", ":labels")
    assert any("rho at truth 21.5" in lab[0] for lab in labels if lab)
    bars = flicker_rrd.column("/decision/alg1/truth_minus_chosen", ":values")
    assert len(bars) == len(FLICKER)


def test_decision_table_names_the_deciding_term() -> None:
    _frame, steps = _flickering()[0]
    text = decision_markdown("alg1", steps["alg1"])
    assert "decided by **n0** (+9.0)" in text
    assert "| **n0** | 9.0 | 18.0 | 10.0 | +9.0 |" in text
    assert "| **rho** | 12.0 | 21.5 | 14.0 | +9.5 |" in text
    assert FrameClass.CORRECT in text.splitlines()[0]


def test_simulated_stamps_are_not_1970(tmp_path: Path) -> None:
    pytest.importorskip("pybullet")
    from replay.config import FramesConfig
    from replay.frames import open_frames
    from replay.sim.record import simulate
    from replay.sim.scenario import builtin_scenario, start_utc_ns

    sc = dataclasses.replace(builtin_scenario("paper"), name="stamps")
    path = simulate(sc, tmp_path, duration_s=0.3).path
    with open_frames(path, FramesConfig()) as fs:
        stamps = [f.stamp_ns for f in fs]
    assert stamps
    first = dt.datetime.fromtimestamp(stamps[0] / 1e9, tz=dt.UTC)
    assert first.year >= 2020
    assert stamps[0] == start_utc_ns(sc.start_utc)
    assert start_utc_ns("2024-05-14T10:00:00Z") == 1_715_680_800 * 1_000_000_000
    assert T0_NS > 0
