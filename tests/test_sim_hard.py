"""The hard suite: its schema features, its geometry, and its group through recording and scoring.

Fast: motion is checked on the pure plans; the simulator runs a few seconds, mostly without the
camera.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from replay.cli import app
from replay.config import FramesConfig, ReplayConfig
from replay.corpus import score_corpus
from replay.errors import ScenarioError
from replay.frames import open_frames
from replay.sim.motion import Walk, distractor_walks
from replay.sim.record import Simulation, plan
from replay.sim.scenario import (
    Meet,
    OutputFormat,
    Person,
    Scenario,
    SpeedChange,
    builtin_names,
    builtin_scenario,
    load_scenario,
    vary_scenario,
)
from replay.sim.suites import HARD_RUNS, hard_cases, suite

HARD_DIR = Path(__file__).parents[1] / "replay/sim/scenarios/hard"


def _case(name: str, seed: int = 0) -> Scenario:
    sc = builtin_scenario(f"hard/{name}")
    return vary_scenario(dataclasses.replace(sc, seed=seed))


# ------------------------------------------------------------------ schema and suite (pure)


def test_the_hard_suite_has_many_cases_in_groups_with_several_seeds() -> None:
    files = sorted(HARD_DIR.glob("*.toml"))
    cases = hard_cases()
    assert len(files) == len(cases) >= 12
    for path in files:
        sc = load_scenario(path)  # every shipped file validates as a user's file would
        assert sc.group, path
        assert sc.name == path.stem
    groups = Counter(sc.group for sc in cases)
    assert len(groups) >= 8
    assert {"lookalike", "crossing", "oncoming", "leg_obstacles", "chairs", "walls_doors",
            "stop_turn_sit", "occlusion", "wall_colours", "speed"} <= set(groups)
    runs = list(suite("hard", seed=4))
    assert len(runs) == HARD_RUNS * len(cases)
    assert HARD_RUNS >= 3
    assert runs[0].name.endswith("_s004")
    assert runs[1].name.endswith("_s005")
    speeds = {round(Walk.of(sc.target).speed_mps, 3) for sc in cases if sc.group == "speed"}
    assert min(speeds) <= 0.3
    assert max(speeds) >= 1.2


def test_vary_draws_start_gap_speed_and_timing_per_seed() -> None:
    base = builtin_scenario("hard/crossing_right_to_left")
    a, b, a2 = (vary_scenario(dataclasses.replace(base, seed=s)) for s in (0, 1, 0))
    assert a == a2  # deterministic
    assert a.robot.start_gap_m != b.robot.start_gap_m
    assert 0.5 <= a.robot.start_gap_m <= 1.3
    k = a.target.speed_mps / base.target.speed_mps
    assert 0.9 <= k <= 1.1
    assert a.people[0].speed_mps == pytest.approx(base.people[0].speed_mps * k)
    assert a.people[0].meet is not None
    assert -0.2 <= a.people[0].meet.offset_s <= 0.2
    assert vary_scenario(a) == a  # drawn once: the varied scenario has no [vary] left
    paper = builtin_scenario("paper")
    assert vary_scenario(paper) is paper


def test_speed_changes_and_meet_timing_by_hand() -> None:
    # 10 m: 2 m at 0.5 m/s (4 s), then 8 m at 1.0 m/s (8 s)
    target = Walk.of(Person(route=((0.0, 0.0), (10.0, 0.0)), speed_mps=0.5,
                            speeds=(SpeedChange(2.0, 1.0),)))
    assert target.t_at(10.0) == pytest.approx(4.0 + 8.0)
    assert float(target.s_at(6.0)) == pytest.approx(2.0 + 2.0)
    # at 1 m of its own route (1 s at 1 m/s) when the target is at 4 m (t = 4 + 2 = 6 s): start 5 s
    cross = Person(route=((3.0, -1.0), (3.0, 1.0)), speed_mps=1.0, hide_before_start=True,
                   meet=Meet(target_m=4.0, at_m=1.0))
    (walk,) = distractor_walks([cross], target)
    assert float(walk.s_at(5.0)) == 0.0
    assert float(walk.s_at(5.5)) == pytest.approx(0.5)
    assert float(walk.s_at(6.0)) == pytest.approx(1.0)
    assert not walk.visible(4.9)
    assert walk.visible(5.1)


@pytest.mark.parametrize(("text", "needle"), [
    ("[[people]]\nroute = [[0, 0], [1, 0]]\nstart_s = 2.0\nmeet = { target_m = 1.0 }\n",
     "people[0].meet: give start_s or meet, not both"),
    ("[[people]]\nroute = [[0, 0], [1, 0]]\nmeet = { target_m = 1.0, at_m = 3.0 }\n",
     "people[0].meet.at_m: must be in [0, 1.00]"),
    ("[[people]]\nroute = [[0, 0], [1, 0]]\nmeet = { target_m = 99.0 }\n",
     "people[0].meet.target_m: must be at most the target's route length 38.00"),
    ("[target]\nspeeds = [{ at_m = 5.0, speed_mps = 1.0 }, { at_m = 2.0, speed_mps = 1.0 }]\n",
     "target.speeds[1].at_m: must increase"),
    ("[target]\nstops = [{ at_m = 5.0, duration_s = 2.0, turn_deg = 180.0 }]\n",
     "target.stops[0].duration_s: must be >= 3.00 s"),
    ("[target]\nclothing = 'skirt'\nstops = [{ at_m = 5.0, duration_s = 9.0, posture = 'sit' }]\n",
     "target.stops[0].posture: sitting is modelled in trousers only"),
    ("[target]\nstops = [{ at_m = 5.0, duration_s = 9.0, posture = 'kneel' }]\n",
     "target.stops[0].posture: 'kneel' is not one of stand, sit"),
    ("[vary]\nstart_gap_m = [0.1, 1.0]\n", "vary.start_gap_m: must lie in [0.2, 1.8]"),
    ("[vary]\nspeed_factor = [1.2, 0.8]\n", "vary.speed_factor: low must not exceed high"),
    ("[vary]\nspeed = [1, 2]\n", "vary.speed: unknown key"),
    ("group = 'a/b'\n", "group: must be a plain name"),
])
def test_bad_new_keys_name_the_file_and_key(tmp_path: Path, text: str, needle: str) -> None:
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert str(err.value).startswith(f"{path}: ")
    assert needle in str(err.value)


def _crossing_sides(name: str, seed: int) -> list[tuple[float, float, int]]:
    """(time, share of the robot-to-target segment, +1 leftwards / -1 rightwards) of every time
    a distractor crosses the line from the robot to the target."""
    sc = _case(name, seed)
    p = plan(sc, sc.duration_s)
    out = []
    for walk in p.people:
        prev = None
        for t in np.arange(0.0, sc.duration_s, 0.04):
            if not walk.visible(float(t)):
                prev = None
                continue
            rx, ry, _ = p.robot.pose(float(t))
            tx, ty, _ = p.target.pose(float(t))
            cx, cy, _ = walk.pose(float(t))
            d = np.array([tx - rx, ty - ry])
            c = np.array([cx - rx, cy - ry])
            side = float(np.sign(d[0] * c[1] - d[1] * c[0]))
            if prev is not None and side != prev and side != 0:
                out.append((float(t), float(c @ d / (d @ d)), int(side)))
            prev = side
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_crossers_pass_between_robot_and_target_one_each_way(seed: int) -> None:
    directions = {}
    for name in ("crossing_right_to_left", "crossing_left_to_right"):
        crossings = _crossing_sides(name, seed)
        between = [(t, u, s) for t, u, s in crossings if 0.25 < u < 0.95]
        assert len(between) == 1, (name, crossings)
        directions[name] = between[0][2]
    assert directions == {"crossing_right_to_left": 1, "crossing_left_to_right": -1}
    both = [s for _, u, s in _crossing_sides("crossing_both_ways", seed) if 0.25 < u < 0.95]
    assert sorted(both) == [-1, 1]


# ------------------------------------------------------------------ pybullet


def _target_hits(sim: Simulation, t_s: float) -> np.ndarray:
    """Noise-free laser hit points (odom x, y) on the target's body (or skirt) at ``t_s``."""
    sim.pose_people(t_s)
    pose = sim.base_pose(t_s)
    laser = sim.laser
    start = pose.apply(laser.origin_base[None, :])[0]
    ends = start + (laser.dirs_base @ pose.rotation.T) * laser.cfg.range_max_m
    hits = sim.world.p.rayTestBatch(np.broadcast_to(start, ends.shape).tolist(), ends.tolist(),
                                    physicsClientId=sim.world.cid)
    pts = [h[3][:2] for h in hits if h[0] in (sim.target.body, sim.target.skirt)]
    return np.asarray(pts, dtype=float).reshape(-1, 2)


def test_sitting_lowers_the_body_and_changes_the_scan() -> None:
    pytest.importorskip("pybullet")
    sc = _case("sit_down")
    sc = dataclasses.replace(sc, camera=dataclasses.replace(sc.camera, enabled=False))
    with Simulation(sc) as sim:
        (posing,) = sim.plan.target.posings
        assert posing.sit
        seated_t = (posing.start_s + posing.end_s) / 2
        p, body = sim.world.p, sim.target.body

        def head_z(t: float) -> float:
            sim.pose_people(t)
            return float(p.getLinkState(body, 2, physicsClientId=sim.world.cid)[0][2])

        walking_t = posing.start_s - 3.0
        assert head_z(walking_t) - head_z(seated_t) > 0.3
        (_, _, h_walk), _ = sim.pose_people(walking_t)
        (gx, gy, h_sit), _ = sim.pose_people(seated_t)
        assert math.degrees(h_sit - h_walk) == pytest.approx(90.0, abs=3.0)  # turned to sit
        walking = _target_hits(sim, walking_t)
        (wx, wy, _), _ = sim.pose_people(walking_t)
        seated = _target_hits(sim, seated_t)
        assert len(walking) >= 5
        assert len(seated) >= 5
        # walking: the feet are around the pelvis; seated: the shins are 0.4 m in front of it
        assert np.linalg.norm(walking.mean(axis=0) - (wx, wy)) < 0.25
        ahead = (seated - (gx, gy)) @ np.array([math.cos(h_sit), math.sin(h_sit)])
        assert float(np.median(ahead)) > 0.3


@pytest.mark.parametrize(("name", "seed"), [("occlusion_cut_in", 0), ("occlusion_cut_in", 2),
                                            ("occlusion_during_stop", 1)])
def test_the_passer_by_hides_the_target_for_1_to_2_s(name: str, seed: int) -> None:
    pytest.importorskip("pybullet")
    sc = _case(name, seed)
    sc = dataclasses.replace(sc, camera=dataclasses.replace(sc.camera, enabled=False))
    with Simulation(sc) as sim:
        walk = sim.plan.people[0]
        meet = sc.people[0].meet
        assert meet is not None
        t_meet = sim.plan.target.t_at(meet.target_m) + meet.offset_s
        dt, hidden, longest = 0.05, 0, 0
        for t in np.arange(t_meet - 4.0, t_meet + 4.0, dt):
            blocked = walk.visible(float(t)) and len(_target_hits(sim, float(t))) == 0
            hidden = hidden + 1 if blocked else 0
            longest = max(longest, hidden)
        assert 1.0 <= longest * dt <= 2.0, longest * dt
        assert len(_target_hits(sim, t_meet - 4.0)) >= 5  # seen before and after
        assert len(_target_hits(sim, t_meet + 4.0)) >= 5


@pytest.mark.parametrize("name", [n.split("/", 1)[1] for n in builtin_names("hard")])
def test_every_hard_case_simulates_two_seconds(name: str) -> None:
    pytest.importorskip("pybullet")
    sc = _case(name)
    sc = dataclasses.replace(sc, camera=dataclasses.replace(sc.camera, enabled=False))
    rng = np.random.default_rng(0)
    with Simulation(sc, duration_s=2.0) as sim:
        for t in (0.0, 1.0, 2.0):
            ranges = sim.scan(t, rng)
            assert np.isfinite(ranges).sum() > 100
            assert len(_target_hits(sim, t)) >= 3, (name, t)


def _ids(path: Path) -> dict:
    with open_frames(path, FramesConfig()) as fs:
        return fs.meta.scenario


@pytest.mark.parametrize("fmt", [OutputFormat.MCAP, OutputFormat.ROS1])
def test_the_group_survives_recording_scoring_and_a_rename(tmp_path: Path,
                                                          fmt: OutputFormat) -> None:
    pytest.importorskip("pybullet")
    from replay.runner import run_replay
    from replay.sim.record import simulate

    sc = dataclasses.replace(builtin_scenario("hard/crossing_left_to_right"), seed=1,
                             name="crossing_left_to_right_s001", format=fmt)
    made = simulate(sc, tmp_path / "sim", duration_s=1.0).path
    renamed = made.with_name("field_day" + made.suffix)
    shutil.move(made, renamed)
    meta = _ids(renamed)
    assert (meta["group"], meta["name"], meta["seed"]) == ("crossing", "crossing_left_to_right", 1)
    assert meta["speed_mps"] == 0.7
    assert meta["walk_speed_mps"] != 0.7
    runs = tmp_path / "runs"
    run_replay(renamed, ["alg1"], ReplayConfig(), out_dir=runs, sinks=(), isolate=False)
    summary = json.loads((runs / renamed.name / "summary.json").read_text())
    assert summary["recording"]["scenario"]["group"] == "crossing"
    corpus = score_corpus([runs], group_by="group")
    assert list(corpus.groups["alg1"]) == ["crossing"]
    (row,) = corpus.runs
    assert (row["recording"], row["group"], row["scenario"], row["speed"]) == (
        renamed.name, "crossing", "crossing_left_to_right", "0.7")
    result = CliRunner().invoke(app, ["score", str(runs), "--group-by", "group", "--json"])
    assert result.exit_code == 0, result.output
    assert list(json.loads(result.output)["groups"]["alg1"]) == ["crossing"]


def test_scenarios_without_group_write_no_metadata(tmp_path: Path) -> None:
    pytest.importorskip("pybullet")
    from replay.sim.record import simulate

    sc = dataclasses.replace(builtin_scenario("hard_crossing"), name="plain")
    path = simulate(sc, tmp_path, duration_s=0.2).path
    assert _ids(path) == {}


def test_group_key_comes_from_the_recording_else_the_scenario() -> None:
    from replay.corpus import group_keys

    meta = {"recording": {"scenario": {"name": "sit_down", "group": "stop_turn_sit"}}}
    assert group_keys("renamed", meta)["group"] == "stop_turn_sit"
    assert group_keys("renamed", meta)["scenario"] == "sit_down"
    assert group_keys("paper_skirt_v0.9_s004", {})["group"] == "paper_skirt_v0.9"
