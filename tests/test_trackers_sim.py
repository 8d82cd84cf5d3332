"""alg1 and mil on short simulator recordings (slow: PyBullet writes the recordings first).

Run with ``REPLAY_SLOW=1 .venv/bin/pytest -m slow tests/test_trackers_sim.py``; skipped otherwise,
so the default suite stays fast.

The alg1 variant is the one that follows the simulated person (DESIGN 5.2 asks to measure it;
the defaults stay the paper's): n0 over the columns common to both patches, and the initial
sector narrowed to the camera's half field of view (30 deg). With the literal defaults alg1
drops a walking person within seconds (the n0 term alone exceeds theta at the true point), and
the 60 deg sector picks a corridor wall when the person starts more than ~1.3 m ahead.
"""

from __future__ import annotations

import dataclasses
import os
from collections import Counter
from pathlib import Path

import pytest

from replay.config import Alg1Config, FramesConfig, InitConfig, MilConfig, N0Columns
from replay.frames import open_frames
from replay.runner import score_step
from replay.trackers import create

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not os.environ.get("REPLAY_SLOW"), reason="set REPLAY_SLOW=1 to run"),
]

INIT_30 = InitConfig(init_sector_deg=30.0)
ALG1 = Alg1Config(n0_columns=N0Columns.COMMON, init=INIT_30)


def shares(path: Path, name: str, cfg: object) -> dict[str, float]:
    """Share of frames per class (correct, false_positive, lost) of one tracker on a recording."""
    counts: Counter[str] = Counter()
    with open_frames(path, FramesConfig()) as frames:
        rig = frames.meta.rig
        tracker = create(name)
        tracker.reset(rig, cfg)
        for frame in frames:
            counts[score_step(frame, tracker.step(frame), rig, 0.75).frame_class] += 1
    total = sum(counts.values())
    return {k: counts[k] / total for k in ("correct", "false_positive", "lost")}


def simulate(out: Path, scenario: object, duration_s: float) -> Path:
    pytest.importorskip("pybullet")
    from replay.sim.record import simulate as run_sim

    return run_sim(scenario, out, duration_s=duration_s).path  # type: ignore[arg-type]


def test_alg1_follows_a_paper_run(tmp_path: Path) -> None:
    from replay.sim.suites import suite

    sc = next(s for s in suite("paper") if s.name == "paper_skirt_v0.5_s000")
    path = simulate(tmp_path, sc, 12.0)
    got = shares(path, "alg1", ALG1)
    assert got["correct"] >= 0.95
    assert got["false_positive"] == 0.0


def test_mil_fails_more_than_alg1_near_walls(tmp_path: Path) -> None:
    from replay.sim.scenario import builtin_scenario

    sc = dataclasses.replace(builtin_scenario("hard_near_walls"), name="near_walls")
    path = simulate(tmp_path, sc, 15.0)
    alg1 = shares(path, "alg1", ALG1)
    mil = shares(path, "mil", MilConfig(init=INIT_30))
    assert mil["false_positive"] + mil["lost"] > alg1["false_positive"] + alg1["lost"]
