"""Every topic role can be overridden from the command line, in `info` and in `run`."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from replay.cli import app
from replay.cli.common import topic_overrides
from replay.config import apply_overrides, load_config
from replay.errors import ConfigError

SAMPLE = Path(__file__).parents[1] / "recordings" / "01_paper_trousers_v0.5"


def test_topic_flags_become_frame_overrides() -> None:
    sets = topic_overrides(["odom=/odom", "truth_others = /people"])
    cfg = apply_overrides(load_config(None), sets)
    assert cfg.frames.topics.odom == "/odom"
    assert cfg.frames.topics.truth_others == "/people"
    with pytest.raises(ConfigError, match="ROLE one of scan, image"):
        topic_overrides(["laser=/scan"])


def test_info_with_role_flags() -> None:
    if not SAMPLE.is_dir():
        pytest.skip("no sample recording")
    runner = CliRunner()
    ok = runner.invoke(app, ["info", str(SAMPLE), "--json", "--topic",
                             "odom=mobile_base_controller/odom", "--scan", "scan_raw"])
    assert ok.exit_code == 0, ok.output
    doc = json.loads(ok.output)
    assert doc["roles"]["odom"] == "/mobile_base_controller/odom"
    assert doc["roles"]["scan"] == "/scan_raw"
    bad = runner.invoke(app, ["info", str(SAMPLE), "--topic", "laser=/x"])
    assert bad.exit_code == 2
    assert len(bad.output.strip().splitlines()) == 1
