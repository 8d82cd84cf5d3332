"""Scenario schema, suites and the follower: pure code, no pybullet."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from replay.cli import app
from replay.errors import ScenarioError
from replay.sim.motion import Polyline, Walk, follow
from replay.sim.record import IMAGE, ODOM, SCAN, events
from replay.sim.scenario import (
    BODY_BACK_M,
    FIG1E_ROUTE,
    Clothing,
    OutputFormat,
    Person,
    Robot,
    Stop,
    builtin_names,
    builtin_scenario,
    load_scenario,
    scenario_from_dict,
)
from replay.sim.suites import suite


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


def test_defaults_are_the_paper_setup() -> None:
    sc = scenario_from_dict({})
    assert sc.target.route == FIG1E_ROUTE
    assert Polyline.of(sc.target.route).length_m == pytest.approx(22 + 3.5 + 5 + 4 + 3.5)  # 38
    assert (sc.laser.beams, sc.laser.fov_deg, sc.laser.range_max_m) == (683, 240.0, 5.6)
    assert sc.format is OutputFormat.MCAP
    assert sc.camera.image_topic == "/usb_cam/image_raw/compressed"


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("speed = 1.0\n", "speed: unknown key"),
        ("[target]\nspeed_mps = -1.0\n", "target.speed_mps: must be > 0"),
        ("[target]\nclothing = 'kilt'\n", "target.clothing: 'kilt' is not one of trousers, skirt"),
        ("[[people]]\nroute = [[0, 0]]\n", "people[0].route: needs at least two waypoints"),
        ("[[people]]\nroute = [[0, 0], [1]]\n", "people[0].route[1]: must have 2 numbers"),
        ("[laser]\nbeams = 2.5\n", "laser.beams: must be an integer"),
        ("[robot]\nstart_gap_m = 3.0\n", "robot.start_gap_m: must be in [0.2, 1.8]"),
        ("[target]\nclothing = 'skirt'\n[robot]\nstart_gap_m = 0.3\n",
         "robot.start_gap_m: a person in skirt reaches 0.38 m behind the pelvis, so it must be "
         "at least 0.43, got 0.3"),
        ("[[world.furniture]]\nkind = \"sofa\"\nxy = [0, 0]\n", "world.furniture[0].kind"),
        ("[world]\nwals = []\n", "world.wals: unknown key"),
        ("duration_s = \"long\"\n", "duration_s: must be a finite number"),
        ("name = [\n", "malformed TOML"),
    ],
)
def test_bad_scenarios_name_the_file_and_key(tmp_path: Path, text: str, needle: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert str(err.value).startswith(f"{path}: ")
    assert needle in str(err.value)
    assert "\n" not in str(err.value)


def test_missing_scenario_file(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "nope.toml")


def test_cli_bad_scenario_is_one_line_exit_2(tmp_path: Path) -> None:
    path = _write(tmp_path, "[target]\nspeed_mps = 0\n")
    result = CliRunner().invoke(app, ["sim", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert lines == [f"error: {path}: target.speed_mps: must be > 0, got 0.0"]
    bad = CliRunner().invoke(app, ["sim", "--suite", "easy", "--out", str(tmp_path)])
    assert bad.exit_code == 2
    assert "--suite 'easy' is not one of paper, hard" in bad.output


def test_shipped_scenarios_load_and_the_hard_suite_has_every_case() -> None:
    names = builtin_names()
    for name in names:
        builtin_scenario(name)
    cases = {sc.name for sc in suite("hard", runs=1)}
    assert cases == {f"{n.split('/')[1]}_s000" for n in builtin_names("hard")}
    assert len(cases) >= 12
    for path in sorted(Path(__file__).parents[1].glob("recordings/scenarios/*.toml")):
        assert load_scenario(path).name == path.stem


def test_paper_suite_grid_and_seeded_variation() -> None:
    runs = list(suite("paper", runs=2, seed=3))
    assert [sc.name for sc in runs] == [
        f"paper_{c}_v{v}_s{s:03d}" for v in ("0.5", "0.9") for c in ("trousers", "skirt")
        for s in (3, 4)]
    assert {sc.target.clothing for sc in runs} == {Clothing.TROUSERS, Clothing.SKIRT}
    gaps = {sc.robot.start_gap_m for sc in runs}
    assert len(gaps) == 2
    assert all(0.2 <= g <= 1.8 for g in gaps)
    a, b = runs[0], runs[1]
    assert a.target.route != b.target.route  # small perturbations differ by seed
    assert a.target.route[0] == b.target.route[0] == FIG1E_ROUTE[0]
    worst = max(math.dist(p, q) for p, q in zip(a.target.route, FIG1E_ROUTE, strict=True))
    assert worst <= 0.15 * math.sqrt(2)
    assert next(iter(suite("paper", runs=2, seed=3))) == a  # deterministic


def test_a_paper_run_never_starts_the_person_inside_the_robot() -> None:
    """Seed 25 draws a 0.21 m gap: the trousers' heels (0.15 m behind the pelvis) are clear of
    the base, a skirt's hem (0.38 m) would reach into it, so the skirt starts 0.43 m away."""
    runs = {sc.name: sc for sc in suite("paper", runs=1, seed=25)}
    trousers, skirt = runs["paper_trousers_v0.5_s025"], runs["paper_skirt_v0.5_s025"]
    assert trousers.robot.start_gap_m == pytest.approx(0.2113, abs=1e-4)  # the draw, as drawn
    assert skirt.robot.start_gap_m == pytest.approx(0.38 + 0.05)
    assert skirt.target.route == trousers.target.route  # the rest of the draw is the same
    for sc in runs.values():
        assert sc.robot.start_gap_m - BODY_BACK_M[sc.target.clothing] >= 0.05 - 1e-9


def test_walk_with_stops() -> None:
    person = Person(route=((0.0, 0.0), (10.0, 0.0)), speed_mps=0.5, start_s=1.0,
                    stops=(Stop(at_m=2.0, duration_s=3.0),))
    walk = Walk.of(person)
    assert walk.s_at(1.0) == 0.0
    assert walk.s_at(1.0 + 2.0 / 0.5) == pytest.approx(2.0)
    assert walk.s_at(1.0 + 4.0 + 3.0) == pytest.approx(2.0)  # still standing
    assert walk.s_at(1.0 + 4.0 + 3.0 + 2.0) == pytest.approx(3.0)
    assert walk.hide_after_s == pytest.approx(1.0 + 10.0 / 0.5 + 3.0)


def test_a_stopping_walker_closes_the_step() -> None:
    walk = Walk.of(Person(route=((0.0, 0.0), (10.0, 0.0)), speed_mps=0.5,
                          stops=(Stop(at_m=2.1, duration_s=3.0),)))
    together = (0.25, 0.75)  # stride 1 m: the stop at 2.1 m is 0.15 cycles short of 2.25

    def gait(t_s: float) -> tuple[float, float]:
        return walk.gait_at(t_s, 1.0, together)

    assert gait(2.1 / 0.5) == pytest.approx((2.1, 0.0))
    assert gait(4.2 + 0.15) == pytest.approx((2.175, 0.5))  # half-way through 0.3 s
    assert gait(4.2 + 2.0) == pytest.approx((2.25, 1.0))  # standing, feet together
    assert gait(7.2 + 0.15) == pytest.approx((2.1 + 0.075 + 0.15, 0.5))  # setting off
    assert gait(7.2 + 1.0) == pytest.approx((2.1 + 0.5 + 0.15, 0.0))
    assert gait(100.0) == pytest.approx((10.25, 1.0))  # standing at the end


def test_follower_keeps_its_distance_within_limits() -> None:
    robot = Robot(start_gap_m=1.5)
    walk = Walk.of(Person(route=FIG1E_ROUTE, speed_mps=0.9))
    track = follow(walk, robot, 45.0)
    assert np.all(track.v <= robot.max_v_mps + 1e-9)
    assert np.all(track.v >= 0)
    assert np.all(np.abs(track.w) <= robot.max_w_radps + 1e-9)
    x0, y0, _ = track.pose(0.0)
    assert math.dist((x0, y0), walk.route.at(0.0)) == pytest.approx(robot.radius_m + 1.5)
    gaps = []
    for t in np.arange(10.0, 20.0, 0.5):  # straight corridor, steady walking
        x, y, _ = track.pose(float(t))
        gaps.append(math.dist((x, y), walk.route.at(float(walk.s_at(t)))) - robot.radius_m)
    assert np.median(gaps) == pytest.approx(robot.follow_distance_m, abs=0.1)
    # after the lab door the robot is in the lab too (x in [18, 30], y > 1.2)
    x, y, _ = track.pose(44.0)
    assert 18.0 < x < 30.0
    assert y > 1.2


def test_sensor_schedule_and_camera_rate() -> None:
    sc = scenario_from_dict({"camera": {"rate_hz": 30.0}})
    kinds = [k for _, k in events(sc, 1.0)]
    assert (kinds.count(ODOM), kinds.count(SCAN), kinds.count(IMAGE)) == (51, 11, 31)
    stamps = [t for t, _ in events(sc, 1.0)]
    assert stamps == sorted(stamps)
    assert stamps[-1] == 1_000_000_000


def test_pybullet_is_imported_lazily() -> None:
    code = ("import sys, replay.cli, replay.sim.record, replay.sim.suites; "
            "sys.exit('pybullet' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
