"""``replay run`` through typer's CliRunner (DESIGN 9, 10)."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
from synth import T0_NS, SynthSpec, write_recording
from typer.testing import CliRunner

from replay.cli import app
from replay.samples import sample_recordings

NS = 1_000_000_000


@pytest.fixture(scope="module")
def rec(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_recording(tmp_path_factory.mktemp("rec") / "corridor",
                           SynthSpec(duration_s=5.0)).path


def invoke(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(app, ["run", *args])
    return result.exit_code, result.output


def test_run_writes_the_run_folder(rec: Path, tmp_path: Path) -> None:
    code, out = invoke(str(rec), "--out", str(tmp_path), "--log-level", "off", "-t", "alg1",
                       "--set", "alg1.theta=30")
    assert code == 0, out
    run = tmp_path / "corridor"
    assert sorted(p.name for p in run.iterdir()) == ["alg1.parquet", "summary.json"]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["trackers"]["alg1"]["config"]["theta"] == 30.0
    assert summary["manifest"]["config"]["alg1"]["theta"] == 30.0
    assert "50 frames replayed" in out
    assert "alg1: tracking" in out
    assert "paper: mu " in out
    assert "longest lock" in out
    assert "(ended by " in out
    assert "rerun " not in out  # no Rerun output asked for


def test_start_and_end_cut_the_frames(rec: Path, tmp_path: Path) -> None:
    code, out = invoke(str(rec), "--out", str(tmp_path), "--log-level", "off", "-t", "mil",
                       "--start", "1", "--end", "3")
    assert code == 0, out
    df = pd.read_parquet(tmp_path / "corridor" / "mil.parquet")
    t_s = (df["stamp_ns"] - T0_NS) / NS
    assert 15 <= len(df) <= 21
    assert t_s.min() >= 1.0 - 1e-9
    assert t_s.max() <= 3.0 + 1e-9
    summary = json.loads((tmp_path / "corridor" / "summary.json").read_text())
    assert summary["recording"]["frames"] == len(df)
    assert summary["manifest"]["window_s"] == {"start": 1.0, "end": 3.0}


def test_default_rerun_file_and_the_command_that_opens_it(rec: Path, tmp_path: Path) -> None:
    code, out = invoke(str(rec), "--out", str(tmp_path), "--log-level", "light", "-t", "mil",
                       "--end", "1")
    assert code == 0, out
    rrd = tmp_path / "corridor" / "replay.rrd"
    assert rrd.is_file()
    assert rrd.stat().st_size > 0
    assert f"rerun {rrd}" in out  # the venv's rerun, by its full path


@pytest.mark.parametrize("args", [
    ["{missing}"],
    ["{rec}", "-t", "nope"],
    ["{rec}", "--set", "alg1.theta"],
    ["{rec}", "--set", "alg1.nope=1"],
    ["{rec}", "--set", "alg1.theta=high"],
    ["{rec}", "--config", "{bad_config}"],
    ["{rec}", "--spawn", "--serve-web"],
    ["{rec}", "--start", "3", "--end", "1"],
])
def test_bad_input_is_one_line_and_exit_2(rec: Path, tmp_path: Path, args: list[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[alg1]\ntheta = [")
    values = {"missing": str(tmp_path / "missing.mcap"), "rec": str(rec), "bad_config": str(bad)}
    code, out = invoke(*(a.format(**values) for a in args), "--out", str(tmp_path),
                       "--log-level", "off")
    assert code == 2, out
    lines = out.strip().splitlines()
    assert len(lines) == 1, out
    assert lines[0].startswith("error: ")
    assert not (tmp_path / "corridor").exists()


def test_no_path_replays_the_first_sample(tmp_path: Path) -> None:
    samples = sample_recordings()
    if not samples:
        pytest.skip("no sample recording in recordings/ yet")
    code, out = invoke("--out", str(tmp_path), "--log-level", "off", "--end", "3")
    assert code == 0, out
    name = samples[0].stem if samples[0].is_file() else samples[0].name
    summary = json.loads((tmp_path / name / "summary.json").read_text())
    assert set(summary["trackers"]) == {"alg1", "fusion", "mil"}
    assert summary["recording"]["frames"] > 0


def test_no_sample_is_a_clear_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import replay.samples

    monkeypatch.setattr(replay.samples, "recordings_dirs", lambda: [tmp_path / "recordings"])
    code, out = invoke("--out", str(tmp_path), "--log-level", "off")
    assert code == 2
    assert "no sample recording found" in out


def test_summary_line_counts_states_only_some_trackers_have() -> None:
    from replay.cli.run import summary_lines

    summary = {"recording": {"path": "r", "frames": 8, "format": "mcap", "duration_s": 1.0},
               "trackers": {"fusion": {"states": {"tracking": 5, "occluded": 3},
                                       "scored": False, "note": "no truth and no annotations"}}}
    line = next(ln for ln in summary_lines(summary) if ln.startswith("fusion:"))
    assert line == "fusion: tracking 5, searching 0, lost 0, init 0, occluded 3"
