"""Every numeric option refuses nonsense with one line and exit 2 (or click's usage error)."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from replay.cli import app
from replay.cli.common import check_number, check_window
from replay.errors import ConfigError
from replay.writers import BagFormat
from tests.bags import BagSpec, tiago_bag


@pytest.fixture(scope="module")
def rec(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tiago_bag(tmp_path_factory.mktemp("rec") / "walk.mcap", BagFormat.MCAP,
                     BagSpec(duration_s=1.0))


def test_check_number() -> None:
    check_number("--x", 0.5, lo=0.0, hi=1.0)
    check_number("--x", None, lo=0.0)
    for bad in (float("nan"), float("inf"), -1.0, 2.0):
        with pytest.raises(ConfigError, match=r"^--x .*: expected a finite number >= 0"):
            check_number("--x", bad, lo=0.0, hi=1.0)
    with pytest.raises(ConfigError, match="> 0"):
        check_number("--x", 0.0, lo=0.0, lo_open=True)
    check_window(None, 3.0)
    with pytest.raises(ConfigError, match="must be after"):
        check_window(3.0, 2.0)


@pytest.mark.parametrize("args", [
    ["--start", "-1"], ["--start", "nan"], ["--end", "0"], ["--end", "1e300"], ["--end", "inf"],
    ["--start", "2", "--end", "1"], ["--web-port", "0"], ["--web-port", "70000"],
])
def test_run_numbers(rec: Path, tmp_path: Path, args: list[str]) -> None:
    res = CliRunner().invoke(app, ["run", str(rec), "-o", str(tmp_path), "--log-level", "off",
                                   *args])
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1, res.output
    assert lines[0].startswith("error: --"), res.output
    assert "index-sized" not in res.output
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("cmd", [
    ["protocol", "--duration-s", "-1"], ["protocol", "--duration-s", "nan"],
    ["batch", "DIR", "--holdout", "1.5"], ["batch", "DIR", "--holdout", "nan"],
])
def test_other_commands(tmp_path: Path, cmd: list[str]) -> None:
    args = [str(tmp_path) if a == "DIR" else a for a in cmd]
    res = CliRunner().invoke(app, [*args, "-o", str(tmp_path / "out")])
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1, res.output
    assert lines[0].startswith("error: --"), res.output
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("cmd", [
    ["protocol", "--runs", "0"], ["sim", "--suite", "paper", "--runs", "0"],
    ["sim", "--suite", "paper", "--duration-s", "-1"],
    ["sim", "--suite", "paper", "--duration-s", "nan"], ["batch", "x", "--workers", "0"],
    ["batch", "x", "--trials", "0"], ["report", "x", "--bootstrap", "5"],
])
def test_integer_ranges_are_usage_errors(tmp_path: Path, cmd: list[str]) -> None:
    res = CliRunner().invoke(app, [*cmd, "-o", str(tmp_path / "out")])
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    assert "ValueError" not in res.output
