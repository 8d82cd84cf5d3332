"""The Rerun sink, read back from the .rrd it writes (synthetic frames and steps)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from replay.annotations import AnnotationEvent, Kind
from replay.attribution import Episode
from replay.config import ReplayConfig, to_dict
from replay.rerun_log import LogLevel, RerunSink, RhoClasses, entity_paths
from replay.rig import load_profile
from replay.sinks import FrameClass, RunMeta, ScoredStep
from replay.trackers.base import Box, Event, Features, State, TrackStep
from replay.types import CameraImage, Frame, Pose2D, Scan, Truth

TRACKERS = ("alg1", "mil")
N_FRAMES = 6
K = 100
T0_NS = 1_700_000_000_000_000_000
DT_NS = 100_000_000


def _scan(stamp_ns: int) -> Scan:
    angles = np.linspace(-np.pi / 2, np.pi / 2, 361)
    ranges = np.full(angles.shape, 4.0)
    ranges[175:186] = 1.2  # a person 1.2 m ahead
    ranges[:5] = np.nan
    return Scan(stamp_ns, "base_laser_link", float(angles[0]), float(angles[1] - angles[0]),
                0.05, 10.0, ranges)


def _image(stamp_ns: int, i: int) -> CameraImage:
    bgr = np.zeros((480, 640, 3), np.uint8)
    cv2.rectangle(bgr, (280 + i, 200), (360 + i, 470), (30, 30, 200), -1)
    ok, buf = cv2.imencode(".jpg", bgr)
    assert ok
    data = buf.tobytes()
    return CameraImage(stamp_ns, "cam", "jpeg", data,
                       lambda: cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR))


def _rho(i: int) -> np.ndarray:
    return 3.0 + 0.5 * np.arange(K) + i  # min_rho of frame i is 3 + i


def _classes(i: int) -> dict[str, str]:
    fp = FrameClass.FALSE_POSITIVE if i == 4 else FrameClass.CORRECT
    return {"alg1": fp, "mil": FrameClass.CORRECT}


def _steps(i: int, stamp_ns: int) -> dict[str, ScoredStep]:
    angle = i * np.pi * (3 - np.sqrt(5)) * np.arange(1, K + 1)
    cand = np.column_stack([300 + np.round(10 * np.cos(angle)), 250 + np.round(10 * np.sin(angle))])
    rho = _rho(i)
    alg1 = TrackStep(
        frame=i, stamp_ns=stamp_ns, state=State.TRACKING if i else State.INIT,
        target_xy_m=(1.2, 0.0), target_px=(370, 250), min_rho=float(rho.min()),
        candidates_px=cand.astype(np.int64), candidates_rho=rho,
        chosen=Features(1, 2, 30, 4, 0, 0.1 * i, 0), c_p=Box(280 + i, 200, 80, 270),
        c_tau=None if i == 3 else Box(282, 205, 78, 260), reinit=i == 2, camera_used=True,
        events=(Event.INIT,) if i == 0 else ((Event.REINIT,) if i == 2 else ()),
        sample=np.full((270, 80, 3), 120, np.uint8) if i == 0 else None,
    )
    mil = TrackStep(frame=i, stamp_ns=stamp_ns, state=State.TRACKING, target_xy_m=(1.1, 0.1),
                    target_px=(360, 260), lrf_box=Box(230, 330, 60, 60))
    err = {"alg1": 0.05 * i, "mil": 0.1}
    return {
        "alg1": ScoredStep(alg1, (1.2 + 0.1 * i, 0.0), err["alg1"], _classes(i)["alg1"]),
        "mil": ScoredStep(mil, (1.1 + 0.1 * i, 0.1), err["mil"], _classes(i)["mil"]),
    }


def _frames() -> list[tuple[Frame, dict[str, ScoredStep]]]:
    out = []
    for i in range(N_FRAMES):
        stamp = T0_NS + i * DT_NS
        frame = Frame(i, stamp, stamp, _scan(stamp), _image(stamp, i), Pose2D(0.1 * i, 0.0, 0.0),
                      Truth((1.3 + 0.1 * i, 0.0), np.array([[3.0, 1.0]])))
        out.append((frame, _steps(i, stamp)))
    return out


ANNOTATION = AnnotationEvent("ab12cd34ef56", "alg1", Kind.FALSE_POSITIVE, T0_NS + 4 * DT_NS + 5,
                             None, "jumped onto the table leg", "test", "2026-01-01T00:00:00+00:00")


def _meta() -> RunMeta:
    return RunMeta(recording_path=Path("bags/synthetic.mcap"), recording_name="synthetic",
                   recording_sha256="f" * 64, recording_format="mcap-ros2",
                   rig=load_profile("tiago-webcam"), config=ReplayConfig(), trackers=TRACKERS,
                   replay_version="0.1.0")


def _write(path: Path, level: LogLevel) -> Path:
    sink = RerunSink(rrd_path=path, level=level, annotations=[ANNOTATION])
    sink.open(_meta())
    for frame, steps in _frames():
        sink.frame(frame, steps)
    sink.close({"trackers": {"alg1": {"paper": {"ended_by": "end", "l_m": 1.0, "fp": 0},
                                      "episodes": [FP_EPISODE.to_dict()]}}})
    return path


#: alg1's false positive at frame 4 (see _classes), as the summary carries it.
FP_EPISODE = Episode("false_positive", 4, 4, T0_NS + 4 * DT_NS, T0_NS + 5 * DT_NS, 1, "scoring",
                     "n0 +9.1, camera +0.4", then="correct")


class Rrd:
    """The chunks of one .rrd, grouped by entity path."""

    def __init__(self, path: Path) -> None:
        self.reader = RrdReader(path)
        self.store = self.reader.stream().collect()
        self.chunks: dict[str, list] = {}
        for chunk in self.store.stream():
            self.chunks.setdefault(chunk.entity_path, []).append(chunk)

    def table(self, entity: str) -> pa.Table:
        batches = [c.to_record_batch() for c in self.chunks[entity]]
        tables = [pa.Table.from_batches([b]) for b in batches]
        return pa.concat_tables(tables, promote_options="default")

    def values(self, entity: str, suffix: str) -> list:
        """Every value of the component column ending in ``suffix`` (static and timed rows)."""
        tab = self.table(entity)
        name = next(n for n in tab.column_names if n.endswith(suffix))
        return [v for v in tab.column(name).to_pylist() if v is not None]

    def column(self, entity: str, suffix: str) -> list:
        """The values of the component ending in ``suffix`` on the frame timeline, in order."""
        tab = self.table(entity)
        name = next(n for n in tab.column_names if n.endswith(suffix))
        pairs = [(f, v) for f, v in zip(tab.column("frame").to_pylist(),
                                        tab.column(name).to_pylist(), strict=True)
                 if f is not None and v is not None]
        return [v for _, v in sorted(pairs, key=lambda p: p[0])]


@pytest.fixture(scope="module")
def rrd(tmp_path_factory: pytest.TempPathFactory) -> Rrd:
    return Rrd(_write(tmp_path_factory.mktemp("rr") / "replay.rrd", LogLevel.FULL))


def test_every_entity_path_is_present_for_each_tracker(rrd: Rrd) -> None:
    present = set(rrd.chunks)
    missing = [p for p in entity_paths(TRACKERS) if f"/{p}" not in present]
    assert missing == []
    assert "/world/annotations/ab12cd34ef56" in present
    assert "/camera/alg1/sample" in present
    assert rrd.reader.blueprints(), "the default blueprint is in the file"


def test_rho_series_equals_min_rho(rrd: Rrd) -> None:
    rho = [v[0] for v in rrd.column("/metrics/alg1/rho", ":scalars")]
    assert rho == [3.0 + i for i in range(N_FRAMES)]
    theta = rrd.column("/metrics/alg1/theta", ":scalars")
    assert theta == [[34.0]] * N_FRAMES
    assert rrd.column("/metrics/alg1/sigma_tau", ":scalars") == [[7.0]] * N_FRAMES
    assert [v[0] for v in rrd.column("/metrics/alg1/false_positive", ":scalars")] == [3.0 + 4]
    feats = rrd.column("/metrics/alg1/features", ":scalars")
    assert feats[2] == pytest.approx([1, 2, 30, 4, 0, 0.2, 0])


def test_candidates_are_k_per_frame_in_image_coordinates(rrd: Rrd) -> None:
    positions = rrd.column("/lrf/alg1/candidates", ":positions")
    assert [len(p) for p in positions] == [K] * N_FRAMES
    expected = _steps(1, 0)["alg1"].step.candidates_px[:, ::-1]  # x = col, y = row
    assert np.array(positions[1]) == pytest.approx(expected)
    ids = rrd.column("/lrf/alg1/candidates", ":class_ids")
    classes = RhoClasses(34.0, 7.0)
    assert ids[1] == list(classes.class_ids(_rho(1)))
    # mil has no candidates: one empty batch, not one per frame.
    assert [len(p) for p in rrd.column("/lrf/mil/candidates", ":positions")] == [0]


def test_image_dimensions(rrd: Rrd) -> None:
    fmt = rrd.column("/lrf/image", "Image:format")[0][0]
    assert (fmt["width"], fmt["height"]) == (500, 500)
    blob = rrd.column("/camera/image", ":blob")[0]
    img = cv2.imdecode(np.frombuffer(bytes(blob[0]), np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == (480, 640, 3)
    assert bytes(blob[0]) == _frames()[0][0].image.data  # the recorded JPEG, not re-encoded
    patch = rrd.column("/lrf/alg1/patch", "Image:format")[0][0]
    assert (patch["width"], patch["height"]) == (75, 75)


def test_truth_lands_in_lrf_pixels(rrd: Rrd) -> None:
    # Frame 0: robot at the odom origin, target 1.3 m ahead of base_footprint, so 1.3 - laser_x
    # ahead of the laser: forward is down (row), 1 px = 1 cm, x = col stays at the centre.
    lx = 1.3 - float(load_profile("tiago-webcam").laser_in_base.translation[0])
    pos = rrd.column("/lrf/truth", ":positions")[0][0]
    assert pos == pytest.approx([250.0, 250.0 + lx / 0.01], abs=1e-3)


def test_properties_hold_config_and_recording(rrd: Rrd) -> None:
    def prop(name: str, field: str) -> object:
        return rrd.values(f"/__properties/{name}", field)[0][0]

    cfg = json.loads(str(prop("config_alg1", "config_json")))
    assert cfg == json.loads(json.dumps(to_dict(ReplayConfig().tracker("alg1"))))
    assert prop("config_alg1", "theta") == 34.0
    assert prop("config_alg1", "lrf.n") == 500
    assert prop("config_mil", "lrf.d") == 75
    assert prop("recording", "sha256") == "f" * 64
    assert prop("recording", "path") == str(Path("bags/synthetic.mcap"))
    assert prop("replay", "version") == "0.1.0"


def test_events_hold_init_fp_and_annotation(rrd: Rrd) -> None:
    texts = [t[0] for t in rrd.values("/events/alg1", ":text") if t]
    joined = "\n".join(texts)
    assert "alg1 init" in joined
    assert ("alg1 false positive for 0.1 s (1 frame): cause scoring (n0 +9.1, camera +0.4)"
            in joined)
    assert "alg1 reacquired the target after a false positive of 0.1 s" in joined
    assert "annotation false_positive: jumped onto the table leg" in joined


def test_light_level_drops_crops_and_scan(tmp_path: Path) -> None:
    light = Rrd(_write(tmp_path / "light.rrd", LogLevel.LIGHT))
    present = set(light.chunks)
    assert [p for p in entity_paths(TRACKERS, LogLevel.LIGHT) if f"/{p}" not in present] == []
    for gone in ("/lrf/alg1/patch", "/camera/alg1/c_p", "/world/robot/laser/scan"):
        assert gone not in present
    assert [len(p) for p in light.column("/lrf/alg1/candidates", ":positions")] == [K] * N_FRAMES


def test_failed_run_leaves_no_file(tmp_path: Path) -> None:
    target = tmp_path / "replay.rrd"
    sink = RerunSink(rrd_path=target)
    sink.open(_meta())
    frame, steps = _frames()[0]
    sink.frame(frame, steps)
    sink.close(None)
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []


def test_rho_classes_split_at_the_thresholds() -> None:
    c = RhoClasses(34.0, 7.0)
    ids = c.class_ids(np.array([math.nan, 0.0, 6.99, 7.0, 33.9, 34.0, 500.0]))
    assert ids[0] == 0
    labels = [c.labels[i - 1] for i in ids[1:]]
    assert ["re-init" in lab for lab in labels] == [True, True, False, False, False, False]
    assert ["accepted (<" in lab for lab in labels] == [False, False, True, True, False, False]
    assert ["rejected" in lab for lab in labels] == [False] * 4 + [True, True]


def test_replay_run_writes_an_rrd_that_matches_the_tables(tmp_path: Path) -> None:
    import pandas as pd
    from synth import SynthSpec, write_recording
    from typer.testing import CliRunner

    from replay.cli import app

    rec = write_recording(tmp_path / "walk.mcap", SynthSpec(duration_s=3.0)).path
    rrd_path = tmp_path / "walk.rrd"
    result = CliRunner().invoke(app, ["run", str(rec), "--out", str(tmp_path / "runs"),
                                      "--rrd", str(rrd_path)])
    assert result.exit_code == 0, result.output
    out = Rrd(rrd_path)
    assert [p for p in entity_paths(TRACKERS) if f"/{p}" not in out.chunks] == []
    table = pd.read_parquet(tmp_path / "runs" / "walk.mcap" / "alg1.parquet")
    rho = table.dropna(subset=["min_rho"])
    assert [v[0] for v in out.column("/metrics/alg1/rho", ":scalars")] == pytest.approx(
        rho["min_rho"].tolist())
    counts = [len(p) for p in out.column("/lrf/alg1/candidates", ":positions")]
    assert len(counts) == len(table)
    k = ReplayConfig().tracker("alg1").K
    # K candidates around psi_prev after a tracking frame; K around each object while searching.
    assert all(c % k == 0 for c in counts)
    after_tracking = table["state"].shift() == "tracking"
    assert after_tracking.any()
    assert {c for c, t in zip(counts, after_tracking, strict=True) if t} == {k}
    fmt = out.column("/lrf/image", "Image:format")[0][0]
    assert (fmt["width"], fmt["height"]) == (500, 500)
    blob = out.column("/camera/image", ":blob")[0]
    assert cv2.imdecode(np.frombuffer(bytes(blob[0]), np.uint8), cv2.IMREAD_COLOR).shape == \
        (480, 640, 3)


def test_serve_web_binds_localhost_and_stops(tmp_path: Path) -> None:
    import urllib.parse
    import urllib.request

    sink = RerunSink(serve_web=True, web_port=0, rrd_path=tmp_path / "web.rrd")
    try:
        sink.open(_meta())
        for frame, steps in _frames()[:2]:
            sink.frame(frame, steps)
        sink.close({})
        assert sink.web_url is not None
        url = urllib.parse.urlsplit(sink.web_url)
        assert url.hostname == "127.0.0.1"
        assert urllib.parse.parse_qs(url.query)["url"] == [sink.grpc_url]
        with urllib.request.urlopen(f"http://127.0.0.1:{url.port}/", timeout=10) as resp:
            assert resp.status == 200
        assert (tmp_path / "web.rrd").exists()
    finally:
        sink.stop()
    assert sink._server is None
