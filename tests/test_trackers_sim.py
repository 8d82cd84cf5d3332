"""alg1 and mil on short simulator recordings, through the real pipeline (run_replay).

Each tracker runs in its own fresh process (DESIGN 6), so the figures do not depend on test order.

The alg1 variant is the one that follows the simulated person. DESIGN 5.2 asks to measure it; the
defaults stay the paper's. It takes n0 over the columns common to both patches, and narrows the
initial sector to the camera's half field of view (30 deg). With the literal defaults alg1 drops a
walking person within seconds (the n0 term alone exceeds theta at the true point), and the
60 deg sector picks a corridor wall when the person starts more than ~1.3 m ahead.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pandas as pd
import pytest

from replay.config import apply_overrides, load_config
from replay.runner import run_replay

pytest.importorskip("pybullet")

VARIANT = ["alg1.n0_columns=common", "alg1.init.init_sector_deg=30", "mil.init.init_sector_deg=30"]
SIM_S = 10.0


def shares(path: Path, tracker: str, out: Path, overrides: list[str]) -> dict[str, float]:
    """Share of frames per class (correct, false_positive, lost) of one tracker on a recording."""
    cfg = apply_overrides(load_config(None), overrides)
    result = run_replay(path, [tracker], cfg, out_dir=out, sinks=())
    classes = pd.read_parquet(result.tables[tracker])["frame_class"]
    return {k: float((classes == k).mean()) for k in ("correct", "false_positive", "lost")}


def simulate(out: Path, scenario: object, duration_s: float) -> Path:
    from replay.sim.record import simulate as run_sim

    return run_sim(scenario, out, duration_s=duration_s).path  # type: ignore[arg-type]


@pytest.mark.parametrize("clothing", ["trousers", "skirt"])
@pytest.mark.parametrize("speed", ["0.5", "0.9"])
def test_alg1_follows_paper_runs(tmp_path: Path, clothing: str, speed: str) -> None:
    from replay.sim.suites import suite

    name = f"paper_{clothing}_v{speed}_s001"
    sc = next(s for s in suite("paper", runs=2) if s.name == name)
    path = simulate(tmp_path, sc, SIM_S)
    got = shares(path, "alg1", tmp_path / "runs", VARIANT)
    assert got["correct"] >= 0.95, got
    assert got["false_positive"] == 0.0, got


def test_mil_fails_more_than_alg1_near_walls(tmp_path: Path) -> None:
    from replay.sim.scenario import builtin_scenario

    sc = dataclasses.replace(builtin_scenario("hard_near_walls"), name="near_walls")
    path = simulate(tmp_path, sc, 15.0)
    alg1 = shares(path, "alg1", tmp_path / "runs", VARIANT)
    mil = shares(path, "mil", tmp_path / "runs", VARIANT)
    assert mil["false_positive"] + mil["lost"] > alg1["false_positive"] + alg1["lost"], (alg1, mil)
