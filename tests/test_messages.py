"""Messages are said once, on one line, without Python reprs, in the words of the CLI."""

from __future__ import annotations

import io
import logging
from pathlib import Path

import pytest
from typer.testing import CliRunner

from replay.cli import app
from replay.errors import plain
from replay.writers import BagFormat
from tests.bags import BagSpec, tiago_bag, truncated_copy


def test_plain_drops_tuple_reprs() -> None:
    err = ValueError("Bag index looks damaged: ('Header could not be read from file.',)")
    assert plain(err) == "Bag index looks damaged: Header could not be read from file."
    assert plain(RuntimeError()) == "RuntimeError"


@pytest.fixture(scope="module")
def recs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("m")
    spec = BagSpec(duration_s=1.0, image="bgr8", image_size=(320, 240), noisy_images=True)
    whole = tiago_bag(d / "whole.mcap", BagFormat.MCAP, spec)
    bag = tiago_bag(d / "whole.bag", BagFormat.ROS1, spec)
    return {"whole": whole,
            "mcap": truncated_copy(whole, d / "cut.mcap", 0.6),
            "bag": truncated_copy(bag, d / "cut.bag", 0.6),
            "notruth": tiago_bag(d / "notruth.mcap", BagFormat.MCAP,
                                 BagSpec(duration_s=1.0, truth=False)),
            "two_scans": tiago_bag(d / "two.mcap", BagFormat.MCAP,
                                   BagSpec(duration_s=1.0, scan_topics=("/a_scan", "/b_scan")))}


@pytest.mark.parametrize("key", ["mcap", "bag"])
def test_info_says_truncated_once(recs: dict[str, Path], key: str) -> None:
    res = CliRunner().invoke(app, ["info", str(recs[key])], terminal_width=200)
    assert res.exit_code == 0, res.output
    assert res.stderr.count("truncated after") == 1, res.stderr
    assert res.stdout.count("truncated after") == 1, res.stdout
    assert "('" not in res.output


def test_topic_type_error_once(recs: dict[str, Path]) -> None:
    res = CliRunner().invoke(app, ["info", str(recs["whole"]), "--topic",
                                   "scan=/usb_cam/camera_info"], terminal_width=200)
    assert res.exit_code == 2  # nothing to replay: reported, then exit 2
    assert res.output.count("has type sensor_msgs/msg/CameraInfo") == 1, res.output


def test_ambiguous_scan_names_the_flag(recs: dict[str, Path]) -> None:
    res = CliRunner().invoke(app, ["run", str(recs["two_scans"]), "--log-level", "off"])
    assert res.exit_code == 2
    assert "choose one with --topic scan=TOPIC" in res.output
    assert "topics.scan" not in res.output


def test_unscored_wording(recs: dict[str, Path], tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["run", str(recs["notruth"]), "-t", "alg1", "-o",
                                   str(tmp_path), "--log-level", "off"])
    assert res.exit_code == 0, res.output
    assert "unscored: no truth and no annotations; left out of mu" in res.stdout
    said = [ln for ln in res.stdout.splitlines() if ln.strip().startswith("unscored")]
    assert said == ["  unscored: no truth and no annotations; left out of mu"]
    res = CliRunner().invoke(app, ["info", str(recs["notruth"])], terminal_width=200)
    assert "runs are scored by annotations" not in res.stdout
    assert "no annotations: runs are unscored" in res.stdout


def test_verbose_lines_once_even_with_a_root_handler(recs: dict[str, Path],
                                                     tmp_path: Path) -> None:
    root_out = io.StringIO()
    handler = logging.StreamHandler(root_out)
    logging.getLogger().addHandler(handler)  # as a library might
    try:
        res = CliRunner().invoke(app, ["-v", "run", str(recs["notruth"]), "-t", "alg1", "-o",
                                       str(tmp_path), "--log-level", "off"])
    finally:
        logging.getLogger().removeHandler(handler)
    assert res.exit_code == 0, res.output
    debug = [ln for ln in res.stderr.splitlines() if ln.startswith("debug:")]
    assert debug
    assert len(debug) == len(set(debug))
    assert "frames in" not in root_out.getvalue()


def test_batch_error_once_on_one_line(recs: dict[str, Path], tmp_path: Path) -> None:
    bad = tmp_path / "bad.bag"
    bad.write_bytes(b"not a bag at all, and a long enough name to wrap at eighty columns " * 2)
    res = CliRunner().invoke(app, ["batch", str(bad), "-t", "alg1", "-t", "mil", "-o",
                                   str(tmp_path / "out"), "-w", "1", "--no-report"],
                             terminal_width=80)
    assert res.exit_code == 2
    errors = [ln for ln in res.stderr.splitlines() if "bad.bag" in ln]
    assert len(errors) == 1, res.stderr
    assert errors[0].startswith("error: ")
    assert "not a recording" in errors[0]
