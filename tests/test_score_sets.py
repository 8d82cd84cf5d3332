"""score / report never pool runs of one tracker made with different configs; score RECORDING
reuses a matching run folder; batch and protocol output folders are accepted."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from runs_synth import make_table, write_run
from typer.testing import CliRunner

from replay.cli import app
from replay.corpus import score_corpus, tracker_config_hash
from replay.writers import BagFormat
from tests.bags import BagSpec, tiago_bag


def _set_config(run: Path, tracker: str, config: dict[str, object]) -> None:
    sp = run / "summary.json"
    summary = json.loads(sp.read_text())
    summary["trackers"][tracker]["config"] = config
    sp.write_text(json.dumps(summary))


def test_runs_of_two_configs_are_scored_apart(tmp_path: Path,
                                              caplog: pytest.LogCaptureFixture) -> None:
    runs = tmp_path / "runs"
    a = write_run(runs, "walk_a", {"mil": make_table(50)})
    b = write_run(runs, "walk_b", {"mil": make_table(50, fp=[30])})
    _set_config(a, "mil", {"theta": 30.0})
    _set_config(b, "mil", {"theta": 30.0})
    pooled = score_corpus([runs])
    assert list(pooled.groups) == ["mil"]
    assert pooled.groups["mil"]["all"]["N"] == 2
    _set_config(b, "mil", {"theta": 40.0})
    with caplog.at_level("WARNING", logger="replay"):
        split = score_corpus([runs])
    ha = tracker_config_hash(json.loads((a / "summary.json").read_text()), "mil")
    hb = tracker_config_hash(json.loads((b / "summary.json").read_text()), "mil")
    assert ha
    assert hb
    assert ha != hb
    assert sorted(split.groups) == sorted([f"mil@{ha[:8]}", f"mil@{hb[:8]}"])
    assert all(g["all"]["N"] == 1 for g in split.groups.values())
    assert {r["tracker_name"] for r in split.runs} == {"mil"}
    assert sum("2 different configs" in r.getMessage() for r in caplog.records) == 1
    res = CliRunner().invoke(app, ["score", str(runs)], terminal_width=200)
    assert res.exit_code == 0, res.output
    assert f"mil@{ha[:8]}" in res.stdout
    assert f"mil@{hb[:8]}" in res.stdout
    assert res.stderr.count("different configs") == 1


@pytest.fixture(scope="module")
def rec(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tiago_bag(tmp_path_factory.mktemp("rec") / "walk.mcap", BagFormat.MCAP,
                     BagSpec(duration_s=1.0))


def test_score_recording_reuses_a_matching_run(rec: Path, tmp_path: Path) -> None:
    runs = tmp_path / "runs"
    res = CliRunner().invoke(app, ["run", str(rec), "-t", "alg1", "-o", str(runs),
                                   "--log-level", "off"])
    assert res.exit_code == 0, res.output
    table = runs / "walk.mcap" / "alg1.parquet"
    before = table.stat().st_mtime_ns
    res = CliRunner().invoke(app, ["score", str(rec), "-t", "alg1", "--runs-out", str(runs)])
    assert res.exit_code == 0, res.output
    assert "reused" in res.stderr
    assert table.stat().st_mtime_ns == before
    other = tmp_path / "theta.toml"
    other.write_text("[alg1]\ntheta = 33.0\n")
    res = CliRunner().invoke(app, ["score", str(rec), "-t", "alg1", "--runs-out", str(runs),
                                   "--config", str(other)])
    assert res.exit_code == 0, res.output
    assert "reused" not in res.stderr  # another config: replayed
    assert table.stat().st_mtime_ns != before


def test_score_and_report_take_a_batch_folder(rec: Path, tmp_path: Path) -> None:
    out = tmp_path / "batch"
    res = CliRunner().invoke(app, ["batch", str(rec), "-t", "alg1", "-o", str(out), "-w", "1",
                                   "--no-report"])
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(app, ["score", str(out), "--json"])
    assert res.exit_code == 0, res.output
    rows = json.loads(res.stdout)["runs"]
    assert [r["tracker"] for r in rows] == ["alg1"]
    res = CliRunner().invoke(app, ["report", str(out), "-o", str(tmp_path / "rep"),
                                   "--bootstrap", "100"])
    assert res.exit_code == 0, res.output
