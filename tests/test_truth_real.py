"""Truth on the real leg_tracker recording (../shared/recordings/real, skipped when absent).

The recording has people walking but no person topic: ``replay info`` says it found no truth.
Truth imported from a CSV in ROS seconds then lines up with its scans to the nanosecond: the
example tracker's own estimates, imported as truth, score it correct on every frame it had one.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
from typer.testing import CliRunner
from user_tracker_env import examples_importable  # noqa: F401  (autouse: examples on sys.path)

from replay.cli import app
from replay.info import recording_info

DEMO = Path("leg_tracker") / "demo_stationary_simple_environment.bag"




def test_real_recording_without_person_topics(real_dir: Path) -> None:
    info = recording_info(real_dir / DEMO)
    assert info.roles["truth_target"] is None
    assert info.truth is None
    assert any(p.startswith("no truth (no topic named ground_truth") for p in info.problems)


def test_imported_truth_lines_up_with_real_scans(real_dir: Path, tmp_path: Path) -> None:
    bag = tmp_path / "demo.bag"
    shutil.copyfile(real_dir / DEMO, bag)
    args = ["run", str(bag), "-t", "nearest_tracker:NearestObject", "--log-level", "off",
            "--end", "60", "--out", str(tmp_path / "runs")]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "unscored" in result.output
    first = pd.read_parquet(tmp_path / "runs" / "demo.bag" / "nearest.parquet")
    est = first[np.isfinite(first["target_x_m"])]
    assert len(est) > 20
    lines = ["stamp,x,y,frame"] + [
        f"{s // 1_000_000_000}.{s % 1_000_000_000:09d},{x!r},{y!r},laser"
        for s, x, y in zip(est["stamp_ns"], est["target_x_m"], est["target_y_m"], strict=True)]
    (tmp_path / "truth.csv").write_text("\n".join(lines) + "\n")
    result = CliRunner().invoke(app, ["annotate", "import", str(bag), str(tmp_path / "truth.csv")])
    assert result.exit_code == 0, result.output
    assert "ROS time in seconds" in result.output
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "mu_basis time" in result.output
    again = pd.read_parquet(tmp_path / "runs" / "demo.bag" / "nearest.parquet")
    again = again.set_index("stamp_ns")
    scored = again.loc[est["stamp_ns"]]
    assert (scored["frame_class"] == "correct").all()
    assert float(scored["error_m"].max()) < 1e-9
    summary = json.loads((tmp_path / "runs" / "demo.bag" / "summary.json").read_text())
    assert summary["trackers"]["nearest"]["clear_mot"]["objects"] >= len(est)
