"""Simulated recordings: deterministic payloads, and every format reads back with its roles."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections import defaultdict
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader
from typer.testing import CliRunner

from replay.cli import app
from replay.config import FramesConfig
from replay.errors import ScenarioError
from replay.frames import open_frames
from replay.info import recording_info
from replay.sim.record import simulate
from replay.sim.scenario import OutputFormat, Scenario, builtin_scenario

pytest.importorskip("pybullet")

ROLES = {
    "scan": "/scan_raw",
    "image": "/usb_cam/image_raw/compressed",
    "camera_info": "/usb_cam/camera_info",
    "odom": "/mobile_base_controller/odom",
    "tf": "/tf",
    "tf_static": "/tf_static",
    "truth_target": "/ground_truth/target",
    "truth_others": "/ground_truth/others",
}
SHORT_S = 0.5


def _scenario(name: str, *, seed: int = 0, fmt: OutputFormat = OutputFormat.MCAP) -> Scenario:
    base = builtin_scenario("hard_crossing")  # a distractor, so /ground_truth/others has poses
    people = tuple(dataclasses.replace(p, start_s=0.0, route=((2.0, -0.9), (2.0, 0.9)))
                   for p in base.people)
    return dataclasses.replace(base, name=name, seed=seed, format=fmt, people=people)


def _payloads(path: Path) -> dict[str, list[tuple[int, str]]]:
    out: dict[str, list[tuple[int, str]]] = defaultdict(list)
    with AnyReader([path]) as reader:
        for conn, t, raw in reader.messages():
            out[conn.topic].append((t, hashlib.sha256(bytes(raw)).hexdigest()))
    return dict(out)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("sim")
    made = {}
    for key, seed, fmt in (("a", 0, OutputFormat.MCAP), ("b", 0, OutputFormat.MCAP),
                           ("c", 1, OutputFormat.MCAP), ("sqlite3", 0, OutputFormat.SQLITE3)):
        made[key] = simulate(_scenario(f"run_{key}", seed=seed, fmt=fmt), out,
                             duration_s=SHORT_S).path
    scenario = Path(__file__).parents[1] / "replay/sim/scenarios/hard_crossing.toml"
    result = CliRunner().invoke(app, ["sim", str(scenario), "--seed", "4", "--duration-s", "0.3",
                                      "--format", "ros1", "--out", str(out / "cli")])
    assert result.exit_code == 0, result.output
    made["ros1"] = out / "cli" / "hard_crossing_s004.bag"
    return made


def test_same_seed_same_payloads_other_seed_differs(runs: dict[str, Path]) -> None:
    a, b, c = (_payloads(runs[k]) for k in "abc")
    assert a == b
    assert set(a) == set(c) == set(ROLES.values())
    assert a["/scan_raw"] != c["/scan_raw"]  # other noise
    assert a["/tf"] == c["/tf"]  # the motion does not depend on the seed
    assert len(a["/scan_raw"]) == 6
    assert len(a["/mobile_base_controller/odom"]) == 26
    assert len(a["/usb_cam/image_raw/compressed"]) == 6


@pytest.mark.parametrize("key", ["a", "sqlite3", "ros1"])
def test_every_format_reads_back_with_its_roles(runs: dict[str, Path], key: str) -> None:
    path = runs[key]
    info = recording_info(path, FramesConfig())
    assert {k: (v or "").lstrip("/") for k, v in info.roles.items() if k in ROLES} == {
        k: v.lstrip("/") for k, v in ROLES.items()}
    assert info.rig_source == "tf_static+camera_info"
    # every message, the scenario's description too, is stamped in the recording's time: its
    # duration is the run's, not the stamps' distance from 1970
    assert 0 < info.duration_s < 2.0
    assert {t.name: t.rate_hz for t in info.topics}["/scan_raw"] == pytest.approx(10.0, rel=0.3)
    with open_frames(path, FramesConfig()) as frames:
        got = list(frames)
        meta = frames.meta
    assert meta.format == {"a": "ros2-mcap", "sqlite3": "ros2-sqlite3", "ros1": "ros1"}[key]
    assert len(got) == (4 if key == "ros1" else 6)
    for f in got:
        assert f.scan.ranges_m.size == 683
        assert f.image is not None
        assert f.image.bgr.shape == (480, 640, 3)
        assert f.pose is not None
        assert f.truth is not None
        assert f.truth.target_xy_m is not None
        if key != "ros1":  # the CLI run keeps the scenario's late-starting distractor
            assert f.truth.others_xy_m.shape == (1, 2)
    # the recorded rig is the tiago-webcam profile
    assert meta.rig.laser_in_base.translation.tolist() == pytest.approx([0.202, 0.0, 0.10])
    assert meta.rig.camera_in_base.translation.tolist() == pytest.approx([0.20, 0.0, 0.40])
    assert meta.rig.camera.hfov_deg == pytest.approx(60.0)


def test_replay_info_cli_on_a_simulated_recording(runs: dict[str, Path]) -> None:
    result = CliRunner().invoke(app, ["info", str(runs["sqlite3"]), "--json"])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.output)
    assert doc["scan"]["beams"] == 683
    assert doc["image"]["width"] == 640
    assert doc["image"]["height"] == 480
    assert doc["problems"] == []


def test_sample_recordings_are_small_and_sorted() -> None:
    root = Path(__file__).parents[1] / "recordings"
    samples = sorted(p for p in root.iterdir() if p.is_dir() and p.name != "scenarios")
    if not samples:
        pytest.skip("no sample recordings")
    assert samples[0].name.startswith("01_paper_trousers_v0.5")
    size = sum(f.stat().st_size for p in samples for f in p.rglob("*") if f.is_file())
    assert size <= 25 * 1024 * 1024


def _closed_loop_travel_m(out: Path) -> float:
    """Simulate 5 s with the robot driven by mil; return how far it drove along x."""
    sc = builtin_scenario("paper")
    sc = dataclasses.replace(sc, name="loop", robot=dataclasses.replace(sc.robot, follow="mil"),
                             camera=dataclasses.replace(sc.camera, enabled=False))
    path = simulate(sc, out, duration_s=5.0).path
    with open_frames(path, FramesConfig()) as frames:
        got = list(frames)
    start, end = got[0].pose, got[-1].pose
    assert start is not None
    assert end is not None
    return end.x_m - start.x_m


def test_closed_loop_follow_drives_from_the_tracker(tmp_path: Path) -> None:
    # TrackerMIL's random state is process-wide (DESIGN 6): a closed loop is only reproducible
    # in a fresh process, so it runs in one, as `replay sim` does.
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(1, mp_context=mp.get_context("spawn")) as pool:
        travel_m = pool.submit(_closed_loop_travel_m, tmp_path).result(timeout=300)
    assert travel_m > 0.3  # it moved towards what the tracker reported
    sc = builtin_scenario("paper")
    with pytest.raises(ScenarioError, match=r"robot\.follow: 'nobody'"):
        simulate(dataclasses.replace(sc, name="nobody", robot=dataclasses.replace(
            sc.robot, follow="nobody")), tmp_path, duration_s=0.2)


def test_log_time_is_the_stamp_plus_the_configured_delay(tmp_path: Path) -> None:
    sc = dataclasses.replace(builtin_scenario("paper"), name="delayed", log_delay_ms=7.0,
                             camera=dataclasses.replace(builtin_scenario("paper").camera,
                                                        enabled=False))
    path = simulate(sc, tmp_path, duration_s=0.2).path
    with AnyReader([path]) as reader:
        for conn, log_ns, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            header = msg.transforms[0].header if conn.topic.startswith("/tf") else msg.header
            stamp_ns = header.stamp.sec * 1_000_000_000 + header.stamp.nanosec
            assert log_ns == stamp_ns + 7_000_000, conn.topic


def test_a_suite_recording_lasts_as_long_as_its_run(tmp_path: Path) -> None:
    # a hard-suite scenario also records what it is (/sim/scenario), stamped at its start like
    # every other message, so the recording's duration and rates are the run's
    from replay.sim.suites import suite

    sc = next(iter(suite("hard", runs=1, seed=0)))
    info = recording_info(simulate(sc, tmp_path, duration_s=0.5).path, FramesConfig())
    assert 0 < info.duration_s < 2.0
    assert {t.name: t.rate_hz for t in info.topics}["/scan_raw"] == pytest.approx(10.0, rel=0.3)


def test_other_people_keep_their_truth_id_as_people_come_and_go(tmp_path: Path) -> None:
    # the others' truth is a PoseArray whose index is the person's id: a person who enters late
    # must not take the index of one already there (it did: CLEAR MOT then counted a switch
    # between two different people)
    base = _scenario("ids")
    late, early = (dataclasses.replace(base.people[0], route=route, start_s=start,
                                       hide_before_start=True)
                   for route, start in ((((2.0, -0.9), (2.0, 0.9)), 0.3),
                                        (((3.0, 0.9), (3.0, -0.9)), 0.0)))
    sc = dataclasses.replace(base, people=(late, early), camera=dataclasses.replace(
        base.camera, enabled=False))
    with open_frames(simulate(sc, tmp_path, duration_s=0.6).path, FramesConfig()) as frames:
        seen = [dict(zip(f.truth.others_ids, f.truth.others_xy_m[:, 0].round(1), strict=True))
                for f in frames if f.truth is not None]
    assert seen[0] == {"#1": 3.0}  # only the early person, under its own index
    assert seen[-1] == {"#0": 2.0, "#1": 3.0}
    assert all(v.get("#1") == 3.0 for v in seen)
