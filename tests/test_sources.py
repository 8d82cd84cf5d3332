"""Every recording format behind one source protocol; bad and damaged input as SourceError."""

from __future__ import annotations

import logging
import shutil
from io import StringIO
from pathlib import Path

import pytest
from bags import BagSpec, tiago_bag, truncated_copy
from mcap.writer import Writer as McapWriter
from ruamel.yaml import YAML

from replay.errors import SourceError
from replay.sources import open_source, source_for
from replay.writers import BagFormat, RecordingWriter

SPEC = BagSpec(duration_s=0.5)
#: Messages per topic of SPEC: 5 scans, 5 images, 5 camera_info, 25 odom, 10 + 10 truth, 1 tf_static
EXPECTED = {
    "/scan_raw": 5, "/usb_cam/image_raw/compressed": 5, "/usb_cam/camera_info": 5,
    "/mobile_base_controller/odom": 25, "/ground_truth/target": 10, "/ground_truth/others": 10,
    "/tf_static": 1,
}

CASES = [
    ("plain.bag", BagFormat.ROS1, None, "ros1"),
    ("bz2.bag", BagFormat.ROS1, "bz2", "ros1"),
    ("lz4.bag", BagFormat.ROS1, "lz4", "ros1"),
    ("mcap_dir", BagFormat.MCAP, None, "ros2-mcap"),
    ("mcap_msgzstd", BagFormat.MCAP, "message", "ros2-mcap"),
    ("sqlite_dir", BagFormat.SQLITE3, None, "ros2-sqlite3"),
    ("sqlite_filezstd", BagFormat.SQLITE3, "file", "ros2-sqlite3"),
    ("sqlite_msgzstd", BagFormat.SQLITE3, "message", "ros2-sqlite3"),
    ("bare.db3", BagFormat.SQLITE3, None, "db3"),
    ("bare.mcap", BagFormat.MCAP, None, "mcap-ros2"),
    ("ros1.mcap", BagFormat.ROS1, None, "mcap-ros1"),
]


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("formats")
    return {name: tiago_bag(root / name, fmt, SPEC, compression=comp)
            for name, fmt, comp, _ in CASES}


def _counts(path: Path) -> tuple[str, dict[str, int]]:
    with source_for(path) as src:
        counts: dict[str, int] = {}
        for conn, _, raw in src.messages():
            src.deserialize(raw, conn)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
        assert counts == {c.topic: c.count for c in src.connections}
        return src.format, counts


@pytest.mark.parametrize(("name", "fmt", "comp", "expected_format"), CASES)
def test_every_format_reads_every_message(written: dict[str, Path], name: str, fmt: BagFormat,
                                          comp: str | None, expected_format: str) -> None:
    got_format, counts = _counts(written[name])
    assert got_format == expected_format
    assert counts == EXPECTED


def test_messages_come_in_log_time_order(written: dict[str, Path]) -> None:
    with open_source(written["bz2.bag"]) as src:
        times = [t for _, t, _ in src.messages()]
    assert times == sorted(times)
    assert src.start_ns == times[0]


def _merge_split(a: Path, b: Path, out: Path) -> Path:
    """A split bag: the files of two writers plus one metadata.yaml listing both."""
    yaml = YAML(typ="safe")
    out.mkdir()
    metas = []
    for i, part in enumerate((a, b)):
        src = next(part.glob("*.db3"))
        shutil.copy(src, out / f"split_{i}.db3")
        doc = yaml.load((part / "metadata.yaml").read_text())
        metas.append(doc["rosbag2_bagfile_information"])
    meta = metas[0]
    meta["relative_file_paths"] = ["split_0.db3", "split_1.db3"]
    for i, other in enumerate(metas):
        other["files"][0]["path"] = f"split_{i}.db3"
    meta["files"] = metas[0]["files"] + metas[1]["files"]
    meta["message_count"] = metas[0]["message_count"] + metas[1]["message_count"]
    end = max(m["starting_time"]["nanoseconds_since_epoch"] + m["duration"]["nanoseconds"]
              for m in metas)
    meta["duration"]["nanoseconds"] = end - meta["starting_time"]["nanoseconds_since_epoch"]
    later = {t["topic_metadata"]["name"]: t["message_count"]
             for t in metas[1]["topics_with_message_count"]}
    for topic in meta["topics_with_message_count"]:
        topic["message_count"] += later.get(topic["topic_metadata"]["name"], 0)
    buf = StringIO()
    yaml.dump({"rosbag2_bagfile_information": meta}, buf)
    (out / "metadata.yaml").write_text(buf.getvalue())
    return out


def test_split_bag_reads_both_files(tmp_path: Path) -> None:
    first = tiago_bag(tmp_path / "a", BagFormat.SQLITE3, SPEC)
    second = tmp_path / "b"
    with RecordingWriter(second, BagFormat.SQLITE3) as w:  # the same topics, later
        w.add_topic("/scan_raw", "sensor_msgs/msg/LaserScan")
        for i in range(3):
            t = 1_800_000_000 * 10**9 + i * 10**8
            w.write("/scan_raw", t, w.msgs.laser_scan(t, "laser", angle_min=0, angle_increment=0.1,
                                                      range_min=0, range_max=5, ranges=[1.0] * 4))
    split = _merge_split(first, second, tmp_path / "split")
    _, counts = _counts(split)
    assert counts["/scan_raw"] == 5 + 3


def test_unparsable_schema_is_skipped_with_one_warning(tmp_path: Path,
                                                        caplog: pytest.LogCaptureFixture) -> None:
    path = tmp_path / "service.mcap"
    good = tiago_bag(tmp_path / "good.mcap", BagFormat.MCAP, BagSpec(duration_s=0.2))
    with source_for(good) as src:
        scan_conn = next(c for c in src.connections if c.topic == "/scan_raw")
        raws = [(t, raw) for c, t, raw in src.messages([scan_conn])]
    with path.open("wb") as f:
        w = McapWriter(f)
        w.start(profile="ros2", library="test")
        bad = w.register_schema("pkg/srv/Thing_Event", "ros2msg", b"int32 a\n---\nint32 b\n"
                                b"-- this is not a field\n")
        ok = w.register_schema("sensor_msgs/msg/LaserScan", "ros2msg",
                               scan_conn.msgdef.encode())
        bad_ch = w.register_channel("/svc/_service_event", "cdr", bad)
        ok_ch = w.register_channel("/scan_raw", "cdr", ok)
        for t, raw in raws:
            w.add_message(bad_ch, t, b"\x00\x01\x00\x00garbage", t)
            w.add_message(ok_ch, t, raw, t)
        w.finish()
    caplog.set_level(logging.WARNING, logger="replay")
    with source_for(path) as src:
        assert list(src.skipped) == ["/svc/_service_event"]
        got = [c.topic for c, _, raw in src.messages()]
    assert got == ["/scan_raw"] * len(raws)
    assert sum("skipping topic /svc/_service_event" in r.message for r in caplog.records) == 1


#: Raw 320x240 images make a recording of several chunks (rosbags and mcap chunk at 1 MiB).
BIG = BagSpec(duration_s=1.0, image="bgr8", image_size=(320, 240), truth=False,
              noisy_images=True)


@pytest.mark.parametrize(("name", "fmt"), [("cut.bag", BagFormat.ROS1),
                                           ("cut.mcap", BagFormat.MCAP),
                                           ("cut1.mcap", BagFormat.ROS1),
                                           ("cutdir", BagFormat.MCAP)])
def test_truncated_copy_yields_what_was_read(tmp_path: Path, name: str, fmt: BagFormat,
                                             caplog: pytest.LogCaptureFixture) -> None:
    whole = tiago_bag(tmp_path / "whole" / name, fmt, BIG)
    total = sum(1 for _ in open_source(whole).messages())
    cut = truncated_copy(whole, tmp_path / name, 0.7)
    caplog.set_level(logging.WARNING, logger="replay")
    with source_for(cut) as src:
        n = sum(1 for _ in src.messages())
    assert 0 < n < total
    warnings = [r.message for r in caplog.records if "truncated after" in r.message]
    assert len(warnings) == 1
    assert str(cut) in warnings[0]


def test_truncated_sqlite_never_tracebacks(written: dict[str, Path], tmp_path: Path) -> None:
    data = next(written["sqlite_dir"].glob("*.db3")).read_bytes()
    cut = tmp_path / "cut.db3"
    cut.write_bytes(data[: len(data) // 2])
    error: SourceError | None = None
    try:
        with source_for(cut) as src:
            list(src.messages())
    except SourceError as err:
        error = err
    assert error is None or str(cut) in str(error)


@pytest.mark.parametrize("name", ["junk.bag", "junk.mcap", "junk.db3", "empty.bag"])
def test_non_recordings_raise_one_line_source_error(tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    path.write_bytes(b"" if name.startswith("empty") else bytes(range(256)) * 8)
    with pytest.raises(SourceError) as info, source_for(path):
        pass
    assert str(path) in str(info.value)
    assert "\n" not in str(info.value)
    reason = "empty file" if name.startswith("empty") else "does not start like"
    assert reason in str(info.value)


def test_missing_path_and_plain_folder(tmp_path: Path) -> None:
    with pytest.raises(SourceError, match="no such file"):
        source_for(tmp_path / "nope.bag")
    with pytest.raises(SourceError, match=r"metadata\.yaml"):
        source_for(tmp_path)
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(SourceError, match="not a recording"):
        source_for(tmp_path / "notes.txt")


def test_bad_metadata_yaml(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    with pytest.raises(SourceError, match="metadata"), source_for(bag):
        pass
