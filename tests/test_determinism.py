"""Identical inputs and config give identical outputs (DESIGN 11), and a tracker's results do not
depend on which other trackers ran beside it (DESIGN 6: one fresh process per tracker)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from synth import SynthSpec, Walker, write_recording
from typer.testing import CliRunner

from replay.cli import app
from replay.config import ReplayConfig
from replay.runner import run_replay
from replay.summary import without_created

SPEC = SynthSpec(duration_s=3.0,
                 others=(Walker((3.0, -0.8), (0.3, 0.0), shirt_bgr=(40, 200, 40)),))


@pytest.fixture(scope="module")
def rec(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_recording(tmp_path_factory.mktemp("rec") / "walk.mcap", SPEC).path


@pytest.fixture(scope="module")
def runs(rec: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Two runs of alg1 + mil through the library, and mil alone through ``replay run``."""
    cfg = ReplayConfig()
    out = {k: run_replay(rec, ["alg1", "mil"], cfg, out_dir=tmp_path_factory.mktemp(k))
           for k in ("first", "second")}
    mil_root = tmp_path_factory.mktemp("mil")
    result = CliRunner().invoke(app, ["run", str(rec), "-t", "mil", "--out", str(mil_root),
                                      "--log-level", "off"])
    assert result.exit_code == 0, result.output
    out["mil_alone"] = mil_root / "walk.mcap"
    return out


def test_two_runs_give_identical_files(runs: dict[str, Any]) -> None:
    first, second = runs["first"], runs["second"]
    for name in ("alg1", "mil"):
        assert first.tables[name].read_bytes() == second.tables[name].read_bytes()
    assert without_created(first.summary) == without_created(second.summary)
    assert first.summary["manifest"]["created"]


def test_mil_alone_equals_mil_beside_alg1(runs: dict[str, Any]) -> None:
    beside = runs["first"].tables["mil"]
    alone = runs["mil_alone"] / "mil.parquet"
    assert alone.read_bytes() == beside.read_bytes()
    df = pd.read_parquet(alone)
    # MIL really ran: it tracked and its estimate moved with the person
    assert (df["state"] == "tracking").sum() > len(df) // 2
    assert df["target_x_m"].std() > 0 or df["target_y_m"].std() > 0


def test_alg1_ran_its_camera_tracker(runs: dict[str, Any]) -> None:
    df = pd.read_parquet(runs["first"].tables["alg1"])
    assert df["camera_used"].any()
    assert df["min_rho"].notna().any()
