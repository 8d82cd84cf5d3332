"""replay info: the library result, the documented JSON keys and the CLI's one-line errors."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from bags import BagSpec, tiago_bag
from typer.testing import CliRunner

from replay.cli import app
from replay.info import recording_info
from replay.writers import BagFormat

runner = CliRunner()
SPEC = BagSpec(duration_s=1.0)
TOP_KEYS = {"path", "format", "duration_s", "message_count", "topics", "roles", "scan", "image",
            "sync", "clock", "rig_source", "problems"}


@pytest.fixture(scope="module")
def root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("info")


def _bag(root: Path, name: str, spec: BagSpec = SPEC, fmt: BagFormat = BagFormat.MCAP) -> Path:
    path = root / name
    return path if path.exists() else tiago_bag(path, fmt, spec)


def test_json_has_every_documented_key(root: Path) -> None:
    result = runner.invoke(app, ["info", str(_bag(root, "plain")), "--json"])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    assert set(doc) >= TOP_KEYS
    assert doc["format"] == "ros2-mcap"
    assert doc["duration_s"] == pytest.approx(1.0, abs=0.05)
    assert {"name", "type", "count", "rate_hz"} == set(doc["topics"][0])
    assert doc["roles"]["scan"] == "/scan_raw"
    assert doc["scan"]["beams"] == 683
    assert {"beams", "angle_min", "angle_max", "range_min", "range_max",
            "invalid_fraction"} <= set(doc["scan"])
    assert doc["image"] == {"encoding": "jpeg", "width": 64, "height": 48}
    assert doc["sync"]["median_skew_ms"] == pytest.approx(10.0, abs=0.01)
    assert doc["sync"]["image_share"] == 1.0
    assert doc["clock"]["offset_median_s"] == pytest.approx(0.0)
    assert doc["rig_source"] == "tf_static+camera_info"
    assert doc["problems"] == []


def test_human_output_is_a_table(root: Path) -> None:
    result = runner.invoke(app, ["info", str(_bag(root, "plain"))])
    assert result.exit_code == 0, result.output
    assert "/scan_raw" in result.stdout
    assert "no problems found" in result.stdout


def test_problems_are_reported_not_raised(root: Path) -> None:
    spec = dataclasses.replace(SPEC, scan_topics=("/front", "/rear"), camera_info=False,
                               odom=False, truth=False, clock_offset_s=2.0)
    info = recording_info(_bag(root, "bad", spec))
    text = " | ".join(info.problems)
    assert "/front" in text
    assert "/rear" in text
    assert "ambiguous" in text
    assert "missing camera_info" in text
    assert "no odometry" in text
    assert "no truth" in text
    assert info.roles["scan"] is None


def test_clock_offset_nonmonotonic_special_ranges(root: Path) -> None:
    spec = dataclasses.replace(SPEC, clock_offset_s=2.0, nonmonotonic=True, special_ranges=True)
    info = recording_info(_bag(root, "odd", spec))
    text = " | ".join(info.problems)
    assert "differ by 2.00 s" in text
    assert "non-monotonic" in text
    assert info.clock is not None
    assert info.clock["offset_median_s"] == pytest.approx(2.0)
    assert info.scan is not None
    assert info.scan["invalid_fraction"] == pytest.approx(5 / 683, abs=1e-5)


def test_no_scan_and_no_image(root: Path) -> None:
    info = recording_info(_bag(root, "noscan", dataclasses.replace(SPEC, scan_topics=(),
                                                                    image=None)))
    assert "no scan topic (no sensor_msgs/LaserScan in the recording)" in info.problems
    assert "no image topic" in info.problems


def test_truncated_bag_is_reported(root: Path, tmp_path: Path) -> None:
    spec = BagSpec(duration_s=1.0, image="bgr8", image_size=(320, 240), noisy_images=True)
    data = _bag(root, "big.bag", spec, BagFormat.ROS1).read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    result = runner.invoke(app, ["info", str(cut), "--json"])
    assert result.exit_code == 0
    doc = json.loads(result.stdout)
    assert any("truncated after" in p for p in doc["problems"])


@pytest.mark.parametrize("kind", ["missing", "junk", "folder", "empty"])
def test_bad_input_exits_2_with_one_line(tmp_path: Path, kind: str) -> None:
    path = tmp_path / {"missing": "nope.bag", "junk": "junk.mcap", "folder": "dir",
                       "empty": "empty.db3"}[kind]
    if kind == "junk":
        path.write_bytes(b"\x89MCAP0\r\n" + bytes(range(200)))
    elif kind == "folder":
        path.mkdir()
    elif kind == "empty":
        path.write_bytes(b"")
    result = runner.invoke(app, ["info", str(path)])
    assert result.exit_code == 2
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1
    assert str(path) in lines[0]
    assert "Traceback" not in result.output
