"""The simulated laser and camera against geometry placed by the test (pybullet, DIRECT)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator

import cv2
import numpy as np
import pytest

from replay.rig import load_profile
from replay.sim.mocap import WalkCycle
from replay.sim.person import SimPerson
from replay.sim.record import Simulation
from replay.sim.scenario import (
    Clothing,
    Furniture,
    FurnitureKind,
    Laser,
    Person,
    Wall,
    World,
    builtin_scenario,
)
from replay.sim.sensors import LaserModel, base_in_odom
from replay.sim.world import SimWorld
from replay.types import Pose2D

pytest.importorskip("pybullet")

RIG = load_profile("tiago-webcam")
QUIET = Laser(noise_sigma_m=0.0, dropout_rate=0.0)


def clusters(xy: np.ndarray, gap_m: float = 0.1) -> list[np.ndarray]:
    """Consecutive returns closer than ``gap_m`` (the trackers' cluster rule)."""
    out: list[list[np.ndarray]] = []
    for p in xy:
        if out and np.linalg.norm(p - out[-1][-1]) < gap_m:
            out[-1].append(p)
        else:
            out.append([p])
    return [np.array(c) for c in out]


def scan_xy(ranges: np.ndarray, laser: LaserModel) -> np.ndarray:
    a = laser.angle_min + laser.angle_increment * np.arange(ranges.size)
    ok = np.isfinite(ranges)
    return np.stack([ranges[ok] * np.cos(a[ok]), ranges[ok] * np.sin(a[ok])], axis=1)


def truth_in_laser(sim: Simulation, t_s: float, xy_odom: tuple[float, float]) -> np.ndarray:
    x, y, yaw = sim.plan.robot.pose(t_s)
    base = Pose2D(x, y, yaw).from_odom(np.array([xy_odom]))
    return sim.rig.base_to_laser(np.column_stack([base, np.zeros(1)]))[0]


def test_laser_matches_analytic_wall_and_cylinder() -> None:
    wall_x, pillar, radius = 3.0, (0.5, 2.0), 0.1
    world = SimWorld(World(preset="none", walls=(Wall((wall_x, -6.0), (wall_x, 6.0)),),
                           furniture=(Furniture(FurnitureKind.PILLAR, pillar, radius_m=radius),)))
    try:
        laser = LaserModel.of(QUIET, RIG)
        ranges = laser.true_ranges(world, base_in_odom(0.0, 0.0, 0.0))
    finally:
        world.close()
    ox = float(RIG.laser_in_base.translation[0])
    theta = laser.angle_min + laser.angle_increment * np.arange(ranges.size)
    # wall face at x = 3.0 - 0.05: range = (2.95 - ox) / cos(theta) for |theta| < 40 deg
    front = np.abs(theta) < math.radians(40)
    expected = (wall_x - 0.05 - ox) / np.cos(theta[front])
    np.testing.assert_allclose(ranges[front], expected, atol=0.005)
    # cylinder: the nearer root of |o + r d - c| = radius
    cx, cy = pillar[0] - ox, pillar[1]
    b = cx * np.cos(theta) + cy * np.sin(theta)
    disc = b * b - (cx * cx + cy * cy - radius * radius)
    hit = (disc > 1e-3) & (b > 0)
    analytic = b[hit] - np.sqrt(disc[hit])
    assert hit.sum() >= 5
    np.testing.assert_allclose(ranges[hit], analytic, atol=0.005)
    # beyond 5.6 m nothing answers: inf, never clamped
    backwards = np.abs(theta) > math.radians(100)
    assert np.all(np.isinf(ranges[backwards]))


def _person_scan(clothing: Clothing, phases: list[float]) -> list[int]:
    world = SimWorld(World(preset="none"))
    try:
        person = SimPerson(world, Person(route=((0, 0), (1, 0)), clothing=clothing),
                           WalkCycle.load())
        laser = LaserModel.of(QUIET, RIG)
        counts = []
        for phase in phases:
            person.place(2.0, 0.0, 0.0, phase)
            xy = scan_xy(laser.true_ranges(world, base_in_odom(0.0, 0.0, 0.0)), laser)
            near = xy[np.linalg.norm(xy - (2.0 - RIG.laser_in_base.translation[0], 0.0),
                                     axis=1) < 0.7]
            counts.append(len([c for c in clusters(near) if len(c) >= 2]))
        return counts
    finally:
        world.close()


def test_skirt_shows_one_curve_where_trousers_show_two() -> None:
    phases = [k / 8 for k in range(8)]
    trousers = _person_scan(Clothing.TROUSERS, phases)
    skirt = _person_scan(Clothing.SKIRT, phases)
    assert skirt == [1] * 8
    # seen from straight behind, one leg hides the other around mid-stance; apart, two curves
    assert sum(c == 2 for c in trousers) >= 3, trousers
    assert all(c >= 1 for c in trousers)


@pytest.fixture(scope="module")
def paper_sim() -> Iterator[Simulation]:
    sim = Simulation(builtin_scenario("paper"), duration_s=12.0)
    yield sim
    sim.close()


def test_every_scan_has_returns_near_the_truth(paper_sim: Simulation) -> None:
    rng = np.random.default_rng(0)
    for t in np.arange(0.0, 12.0, 0.1):
        ranges = paper_sim.scan(float(t), rng)
        (gx, gy, _), _ = paper_sim.pose_people(float(t))
        xy = scan_xy(ranges, paper_sim.laser)
        truth = truth_in_laser(paper_sim, float(t), (gx, gy))
        assert np.min(np.linalg.norm(xy - truth, axis=1)) < 0.35, t


def test_truth_returns_unless_occluded_with_a_crossing_person() -> None:
    sc = builtin_scenario("hard_crossing")
    occluded = seen = 0
    with Simulation(sc, duration_s=16.0) as sim:
        rng = np.random.default_rng(0)
        for t in np.arange(11.0, 16.0, 0.1):
            ranges = sim.scan(float(t), rng)
            (gx, gy, _), others = sim.pose_people(float(t))
            truth = truth_in_laser(sim, float(t), (gx, gy))
            blocked = False
            for ox, oy, _ in others:  # someone near the line of sight (feet reach 0.5 m)
                o = truth_in_laser(sim, float(t), (ox, oy))
                u = float(np.clip(np.dot(o, truth) / np.dot(truth, truth), 0.0, 1.0))
                blocked |= bool(np.linalg.norm(o - u * truth) < 0.6 and u < 0.95)
            xy = scan_xy(ranges, sim.laser)
            if blocked:
                occluded += 1
                continue
            seen += 1
            assert np.min(np.linalg.norm(xy - truth, axis=1)) < 0.35, t
    assert occluded >= 1
    assert seen >= 20


def test_camera_shows_the_clothing_inside_the_projected_truth_box(paper_sim: Simulation) -> None:
    clothing_inside_the_truth_box(paper_sim)


def test_gl_camera_shows_the_clothing_inside_the_projected_truth_box() -> None:
    from replay.sim.render import gl_available

    if not gl_available():
        pytest.skip("renderer gl does not work here")
    with Simulation(builtin_scenario("paper"), duration_s=9.0, renderer="gl") as sim:
        clothing_inside_the_truth_box(sim)


def clothing_inside_the_truth_box(paper_sim: Simulation) -> None:
    t = 8.0
    bgr = paper_sim.image(t)
    (gx, gy, _), _ = paper_sim.pose_people(t)
    x, y, yaw = paper_sim.plan.robot.pose(t)
    base_xy = Pose2D(x, y, yaw).from_odom(np.array([[gx, gy]]))[0]
    # a 0.5 m wide, 1.0 m tall upright rectangle at the truth (DESIGN 5.3), facing the camera
    corners = np.array([[base_xy[0], base_xy[1] + dy, z] for dy in (-0.25, 0.25) for z in (0, 1)])
    uv = RIG.camera.project(RIG.base_to_optical(corners))
    u0, v0 = np.clip(uv.min(axis=0), 0, [639, 479]).astype(int)
    u1, v1 = np.clip(uv.max(axis=0), 0, [639, 479]).astype(int)
    hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
    r, g, b, _ = paper_sim.sc.target.colors.bottom
    want = cv2.cvtColor(np.uint8([[[b * 255, g * 255, r * 255]]]), cv2.COLOR_BGR2HSV)[0, 0]
    match = (np.abs(hsv[..., 0].astype(int) - int(want[0])) <= 8) & (hsv[..., 1] > 80)
    inside = match[v0:v1, u0:u1].mean()
    outside = match.copy()
    outside[v0:v1, u0:u1] = False
    assert inside > 0.15
    assert outside.sum() < 0.1 * match.sum()


def test_people_differ_in_colour() -> None:
    sc = builtin_scenario("paper")
    red = dataclasses.replace(sc.target.colors, bottom=(0.7, 0.1, 0.1, 1.0))
    hists = []
    for colors in (sc.target.colors, red):
        scen = dataclasses.replace(sc, target=dataclasses.replace(sc.target, colors=colors))
        with Simulation(scen, duration_s=6.0) as sim:
            hsv = cv2.cvtColor(sim.image(5.0)[240:, 200:440], cv2.COLOR_BGR2HSV)
        vivid = (hsv[..., 1] > 60).astype(np.uint8)  # the clothes, not the grey corridor
        h = cv2.calcHist([hsv], [0, 1], vivid, [30, 32], [0, 180, 0, 256])
        hists.append(cv2.normalize(h, None, 0, 1, cv2.NORM_MINMAX))
    assert cv2.compareHist(hists[0], hists[1], cv2.HISTCMP_CORREL) < 0.5
