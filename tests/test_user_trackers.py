"""The user's own tracker: ``-t module:Class``, entry points, config, bad specs (replay.plugins).

The example tracker (examples/nearest_tracker.py) runs through the CLI in its own worker
process, like the built-ins.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from truth_bags import TruthBag, write_truth_bag
from typer.testing import CliRunner
from user_tracker_env import examples_importable  # noqa: F401  (autouse: examples on sys.path)

import replay.plugins as plugins
from replay.cli import app
from replay.writers import BagFormat

SPEC = "nearest_tracker:NearestObject"




@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_truth_bag(tmp_path_factory.mktemp("bags") / "leg.bag",
                           TruthBag(kind="leg_person", fmt=BagFormat.ROS1))


def run(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(app, ["run", *args])
    return result.exit_code, result.output


def test_example_tracker_runs_through_the_cli(bag: Path, tmp_path: Path) -> None:
    code, out = run(str(bag), "-t", SPEC, "--set", "nearest.gate_m=0.4", "--log-level", "off",
                    "--out", str(tmp_path))
    assert code == 0, out
    assert "nearest: tracking 20" in out
    assert "correct 100%" in out
    summary = json.loads((tmp_path / "leg.bag" / "summary.json").read_text())
    entry = summary["trackers"]["nearest"]
    assert entry["config"]["gate_m"] == 0.4
    assert entry["clear_mot"]["mota"] == 1.0
    assert (tmp_path / "leg.bag" / "nearest.parquet").is_file()


def test_example_tracker_gets_the_rerun_logging(bag: Path, tmp_path: Path) -> None:
    rrd = tmp_path / "x.rrd"
    code, out = run(str(bag), "-t", SPEC, "--rrd", str(rrd), "--out", str(tmp_path))
    assert code == 0, out
    assert rrd.stat().st_size > 0


def test_entry_point_name(bag: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(plugins, "_entry_points", lambda: {"nearby": SPEC})
    code, out = run(str(bag), "-t", "nearby", "--log-level", "off", "--out", str(tmp_path))
    assert code == 0, out
    assert (tmp_path / "leg.bag" / "nearby.parquet").is_file()
    assert "nearby: tracking 20" in out


@pytest.mark.parametrize(("spec", "why"), [
    ("no_such_module_xyz:Thing", "no module 'no_such_module_xyz'"),
    ("nearest_tracker:Missing", "module 'nearest_tracker' has no 'Missing'"),
    ("json:JSONDecoder", "not a tracker (no reset or step method)"),
    ("json:dumps", "'dumps' is not a class"),
    ("nearest_tracker:", "expected a name or package.module:Class"),
    ("no_such_tracker", "unknown tracker 'no_such_tracker'"),
])
def test_bad_spec_is_one_line_exit_2(bag: Path, tmp_path: Path, spec: str, why: str) -> None:
    code, out = run(str(bag), "-t", spec, "--log-level", "off", "--out", str(tmp_path))
    assert code == 2
    lines = out.strip().splitlines()
    assert len(lines) == 1, out
    assert spec in lines[0]
    assert why in lines[0]
