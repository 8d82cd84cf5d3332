"""Run folders never collide, never take over another recording's run, and an empty selection
is refused before anything is written."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from replay.cli import app
from replay.run_folders import folder_name, recording_stem
from replay.writers import BagFormat
from tests.bags import BagSpec, tiago_bag

RUN = ["-t", "alg1", "--log-level", "off"]


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def recs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("recs")
    (d / "a").mkdir()
    (d / "b").mkdir()
    return {
        "bag": tiago_bag(d / "x.bag", BagFormat.ROS1, BagSpec(duration_s=1.0)),
        "mcap": tiago_bag(d / "x.mcap", BagFormat.MCAP, BagSpec(duration_s=1.0)),
        "a": tiago_bag(d / "a" / "y.mcap", BagFormat.MCAP, BagSpec(duration_s=1.0)),
        "b": tiago_bag(d / "b" / "y.mcap", BagFormat.MCAP, BagSpec(duration_s=1.5)),
    }


def test_names() -> None:
    assert folder_name(Path("/data/x.bag")) == "x.bag"
    assert folder_name(Path("/data/bag_folder/")) == "bag_folder"
    assert recording_stem("paper_trousers_v0.5_s003.mcap") == "paper_trousers_v0.5_s003"
    assert recording_stem("01_paper_trousers_v0.5") == "01_paper_trousers_v0.5"


def test_bag_and_mcap_of_one_stem_get_two_folders(recs: dict[str, Path], tmp_path: Path) -> None:
    for key in ("bag", "mcap"):
        res = CliRunner().invoke(app, ["run", str(recs[key]), "-o", str(tmp_path), *RUN])
        assert res.exit_code == 0, res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.bag", "x.mcap"]


def test_folder_of_another_recording_is_refused(recs: dict[str, Path], tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["run", str(recs["a"]), "-o", str(tmp_path), *RUN])
    assert res.exit_code == 0, res.output
    before = _snapshot(tmp_path / "y.mcap")
    res = CliRunner().invoke(app, ["run", str(recs["b"]), "-o", str(tmp_path), *RUN])
    assert res.exit_code == 2
    assert "holds the run of another recording" in res.output
    assert len(res.output.strip().splitlines()) == 1
    assert _snapshot(tmp_path / "y.mcap") == before
    # the same recording again is fine: its own folder is replaced
    res = CliRunner().invoke(app, ["run", str(recs["a"]), "-o", str(tmp_path), *RUN])
    assert res.exit_code == 0, res.output


@pytest.mark.parametrize("window", [["--start", "5"], ["--start", "0.51", "--end", "0.55"]])
def test_empty_selection_is_refused_and_writes_nothing(recs: dict[str, Path], tmp_path: Path,
                                                      window: list[str]) -> None:
    res = CliRunner().invoke(app, ["run", str(recs["mcap"]), "-o", str(tmp_path), "-t", "alg1"])
    assert res.exit_code == 0, res.output
    before = _snapshot(tmp_path / "x.mcap")
    assert "replay.rrd" in before
    res = CliRunner().invoke(app, ["run", str(recs["mcap"]), "-o", str(tmp_path), "-t", "alg1",
                                   *window])
    assert res.exit_code == 2
    assert "nothing to replay" in res.output
    assert len(res.output.strip().splitlines()) == 1
    assert _snapshot(tmp_path / "x.mcap") == before
    assert sorted(p.name for p in (tmp_path / "x.mcap").iterdir()) == sorted(before)
