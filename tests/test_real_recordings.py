"""Files nobody on this team wrote: every real recording opens, reads and gets a `replay info`."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from replay.cli import app
from replay.config import FramesConfig
from replay.frames import open_frames
from replay.sources import source_for

pytestmark = pytest.mark.real
runner = CliRunner()


def _recordings(real: Path) -> list[Path]:
    return sorted([*real.glob("*/*.bag"), *(p for p in (real / "rosbag2").glob("*") if p.is_dir())])


def test_every_real_recording_reads_and_has_info(real_dir: Path) -> None:
    paths = _recordings(real_dir)
    assert len(paths) >= 15
    for path in paths:
        with source_for(path) as src:
            n = sum(1 for _ in src.messages())
            assert n == sum(c.count for c in src.readable()), path
        result = runner.invoke(app, ["info", str(path), "--json"])
        data = json.loads(result.stdout)
        assert data["path"] == str(path)
        # the full report always; exit 2 when there is no scan to replay (README, --help)
        assert result.exit_code == (0 if data["scan"] else 2), (path, result.output)


def test_storage_files_open_bare(real_dir: Path) -> None:
    """Each .db3 and .mcap inside the ROS 2 folders also reads on its own."""
    files = sorted(p for p in (real_dir / "rosbag2").glob("*/*") if p.suffix in {".db3", ".mcap"})
    assert files
    for path in files:
        with source_for(path) as src:
            assert src.format in {"db3", "mcap-ros2"}
            assert sum(1 for _ in src.messages()) == sum(c.count for c in src.readable()), path


def test_leg_tracker_demo_gives_1265_scans_of_512_beams(real_dir: Path) -> None:
    path = real_dir / "leg_tracker" / "demo_stationary_simple_environment.bag"
    with open_frames(path, FramesConfig()) as stream:
        assert stream.meta.roles.scan == "/scan"
        assert stream.meta.rig.source == "profile:tiago-webcam"
        beams = {f.scan.ranges_m.size for f in stream}
        assert stream.stats.frames == 1265
    assert beams == {512}


def test_zero_ranges_are_invalid(real_dir: Path) -> None:
    with open_frames(real_dir / "leg_tracker" / "positive_1.bag", FramesConfig()) as stream:
        assert stream.meta.roles.scan == "right_scan"  # as recorded, without a slash
        frames = list(stream)
    assert frames
    assert not any((f.scan.ranges_m == 0).any() for f in frames)
    assert any(np.isnan(f.scan.ranges_m).any() for f in frames)


def test_three_rosbag_js_copies_are_identical(real_dir: Path) -> None:
    payloads = []
    for name in ("example.bag", "example-bz2.bag", "example-lz4.bag"):
        with source_for(real_dir / "rosbag_js" / name) as src:
            payloads.append([(c.topic, t, bytes(raw)) for c, t, raw in src.messages()])
    assert len(payloads[0]) == 8647
    assert payloads[0] == payloads[1] == payloads[2]


@pytest.mark.parametrize("name", ["example.bag", "example-unsorted-chunks.bag"])
def test_ros1_reading_matches_rosbags_own_reader(real_dir: Path, name: str) -> None:
    """The compact index yields exactly what rosbags' Reader yields, in the same order."""
    from rosbags.rosbag1 import Reader

    path = real_dir / "rosbag_js" / name
    with Reader(path) as reader:
        theirs = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
    with source_for(path) as src:
        ours = [(c.topic, t, bytes(raw)) for c, t, raw in src.messages()]
    assert ours == theirs


def test_service_event_channels_are_skipped_once_each(real_dir: Path,
                                                      caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.WARNING, logger="replay")
    path = real_dir / "rosbag2" / "mcap_topics_and_service_events"
    with source_for(path) as src:
        assert sorted(src.skipped) == ["/test_service1/_service_event",
                                       "/test_service2/_service_event"]
        topics = [c.topic for c, _, raw in src.messages() if src.deserialize(raw, c)]
    assert sorted(topics) == ["/test_topic1", "/test_topic2"]
    for topic in src.skipped:
        assert sum(topic in r.message for r in caplog.records) == 1


def test_no_messages_bag(real_dir: Path) -> None:
    result = runner.invoke(app, ["info", str(real_dir / "rosbag_js" / "no-messages.bag")])
    assert result.exit_code == 2
    assert "no scan topic" in result.stdout


def test_truncated_recorded_definition_falls_back_to_the_distro(
        real_dir: Path, caplog: pytest.LogCaptureFixture) -> None:
    """sqlite3_talker records `rcl_interfaces/msg/Log` as just "uint8 level"."""
    caplog.set_level(logging.WARNING, logger="replay")
    with source_for(real_dir / "rosbag2" / "sqlite3_talker") as src:
        logs = [src.deserialize(raw, c) for c, _, raw in src.messages() if c.topic == "/rosout"]
    assert len(logs) == 10
    assert all(isinstance(m.msg, str) for m in logs)
    assert sum("does not match its messages" in r.message for r in caplog.records) == 1
