"""A missing extra is one line naming the extra to install, exit 2, never a traceback."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from replay.cli import app
from replay.extras import MissingExtraError, require


def _one_error_line(output: str) -> str:
    lines = [ln for ln in output.splitlines() if ln.strip()]
    assert len(lines) == 1, output
    assert "Traceback" not in output
    return lines[0]


def test_require_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pybullet", None)
    with pytest.raises(MissingExtraError, match=r"pip install 'replay\[sim\]'"):
        require("pybullet")


def test_sim_without_pybullet(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setitem(sys.modules, "pybullet", None)
    res = CliRunner().invoke(app, ["sim", "--suite", "paper", "-o", str(tmp_path)])
    assert res.exit_code == 2
    line = _one_error_line(res.output)
    assert "pybullet" in line
    assert "replay[sim]" in line
    assert not any(tmp_path.iterdir())


def test_sweep_without_optuna(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setitem(sys.modules, "optuna", None)
    space = tmp_path / "space.toml"
    space.write_text('["alg1.theta"]\nlow = 20.0\nhigh = 40.0\n')
    res = CliRunner().invoke(app, ["batch", str(tmp_path), "--sweep", str(space),
                                   "-o", str(tmp_path / "out")])
    assert res.exit_code == 2
    line = _one_error_line(res.output)
    assert "optuna" in line
    assert "replay[cluster]" in line


def test_ray_without_ray(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)
    res = CliRunner().invoke(app, ["batch", str(tmp_path), "--ray", "local",
                                   "-o", str(tmp_path / "out")])
    assert res.exit_code == 2
    assert "replay[cluster]" in _one_error_line(res.output)
