"""In-memory laser Frames with several walkers, a teleport and a hidden stretch (fusion tests).

The robot follows the target ``follow_m`` behind along odom +x, facing +x. Every person is two
leg circles (tests/synth.py's ``Walker``); the corridor walls are out of range, the far wall is
at ``wall_x_m``. Pure functions of their arguments, so two calls give equal frames.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from person_frames import (
    BEAM_INC_RAD,
    BEAMS,
    FOV_RAD,
    NS,
    RANGE_MAX_M,
    T0_NS,
    ranges_m,
    scan_angles,
)
from synth import LEG_RADIUS_M, Walker

from replay.rig import Rig
from replay.types import Frame, Pose2D, Scan, Truth


@dataclass(frozen=True)
class Crowd:
    """A target and others; the target is shifted sideways by ``teleport_m`` from
    ``teleport_s`` on, and missing from the scan during ``hidden_s``."""

    target: Walker = field(default_factory=lambda: Walker((1.3, 0.0), (0.5, 0.0)))
    others: Sequence[Walker] = ()
    n_frames: int = 40
    dt_s: float = 0.1
    follow_m: float = 1.2
    wall_x_m: float = 8.0
    teleport_s: float | None = None
    teleport_m: float = 0.0
    hidden_s: tuple[float, float] | None = None
    #: A post (a circle of ``post_radius_m``, no leg to the classifier) at ``post_xy``; during
    #: ``post_leg_s`` it returns as a leg-sized circle at the same centre (a view that makes a
    #: door post or a wall end look like a leg for a scan).
    post_xy: tuple[float, float] | None = None
    post_radius_m: float = 0.15
    post_leg_s: tuple[float, float] | None = None
    odometry: bool = True
    noise_m: float = 0.004
    seed: int = 0

    def target_xy(self, t_s: float) -> tuple[float, float]:
        x, y = self.target.xy(t_s)
        if self.teleport_s is not None and t_s >= self.teleport_s - 1e-9:
            y += self.teleport_m
        return (x, y)

    def hidden(self, t_s: float) -> bool:
        return _within(self.hidden_s, t_s)

    def post_radius(self, t_s: float) -> float:
        return LEG_RADIUS_M if _within(self.post_leg_s, t_s) else self.post_radius_m


def _within(span: tuple[float, float] | None, t_s: float) -> bool:
    return span is not None and span[0] <= t_s < span[1]


def circle_ranges(origin: np.ndarray, angles: np.ndarray, centre: Sequence[float],
                  radius_m: float) -> np.ndarray:
    """Ray lengths from ``origin`` along odom ``angles`` onto one circle (inf: missed)."""
    d = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    oc = origin - np.asarray(centre, dtype=np.float64)
    b = d @ oc
    disc = b * b - (oc @ oc - radius_m**2)
    with np.errstate(invalid="ignore"):
        t = -b - np.sqrt(disc)
    return np.where((disc >= 0) & (t > 0), t, np.inf)


def legs(w: Walker, xy: tuple[float, float], t_s: float) -> np.ndarray:
    return w.legs_xy(t_s) - np.asarray(w.xy(t_s)) + np.asarray(xy)


def crowd_frames(crowd: Crowd, rig: Rig) -> list[Frame]:
    """The crowd's frames (no images): scan, odom pose (or none) and truth (target, others)."""
    rng = np.random.default_rng(crowd.seed)
    beam_angles = scan_angles()
    laser_x = float(rig.laser_in_base.translation[0])
    frames = []
    for i in range(crowd.n_frames):
        t = i * crowd.dt_s
        stamp = T0_NS + round(t * NS)
        target = crowd.target_xy(t)
        pose = Pose2D(max(0.0, crowd.target.xy(t)[0] - crowd.follow_m - laser_x), 0.0, 0.0)
        circles = [] if crowd.hidden(t) else [legs(crowd.target, target, t)]
        circles += [w.legs_xy(t) for w in crowd.others]
        all_legs = np.vstack(circles) if circles else np.zeros((0, 2))
        origin = np.array([pose.x_m + laser_x, pose.y_m])
        r = ranges_m(origin, beam_angles, all_legs, crowd.wall_x_m)
        if crowd.post_xy is not None:
            post = circle_ranges(origin, beam_angles, crowd.post_xy, crowd.post_radius(t))
            r = np.where(post < np.nan_to_num(r, nan=np.inf), post, r)
        r = r + rng.normal(0.0, crowd.noise_m, BEAMS)
        scan = Scan(stamp, rig.laser_frame, -FOV_RAD / 2, BEAM_INC_RAD, 0.02, RANGE_MAX_M, r)
        others = np.array([w.xy(t) for w in crowd.others]).reshape(-1, 2)
        frames.append(Frame(i, stamp, stamp, scan, None,
                            pose if crowd.odometry else None, Truth(target, others)))
    return frames


def in_laser(frame: Frame, rig: Rig, xy_odom: tuple[float, float]) -> np.ndarray:
    """An odom point in the laser frame at ``frame``'s pose."""
    assert frame.pose is not None
    base = frame.pose.from_odom(np.array([xy_odom]))
    return rig.base_to_laser(np.column_stack([base, np.zeros(1)]))[0]


def distance(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray) -> float:
    return math.hypot(float(a[0]) - float(b[0]), float(a[1]) - float(b[1]))


@dataclass(frozen=True)
class CornerWalker(Walker):
    """A walker whose pelvis path turns left by 90 degrees at ``corner_s``, at its speed."""

    corner_s: float = 2.0

    def xy(self, t_s: float) -> tuple[float, float]:
        v = math.hypot(*self.velocity_mps)
        x0, y0 = self.start_xy_m
        if t_s <= self.corner_s:
            return (x0 + v * t_s, y0)
        return (x0 + v * self.corner_s, y0 + v * (t_s - self.corner_s))


@dataclass(frozen=True)
class TurningWalker(CornerWalker):
    """A corner walker whose body turns over ``turn_s`` about the corner as the simulator's
    people do: the legs scissor ``stride_m`` either way along the body's heading, so across the
    corner they part along a line the walking direction has not reached yet."""

    turn_s: float = 0.8
    stride_m: float = 0.3

    def heading_rad(self, t_s: float) -> float:
        u = min(max((t_s - self.corner_s) / self.turn_s + 0.5, 0.0), 1.0)
        return 0.5 * math.pi * u * u * (3.0 - 2.0 * u)

    def legs_xy(self, t_s: float) -> np.ndarray:
        a = self.heading_rad(t_s)
        h = np.array([math.cos(a), math.sin(a)])
        side = np.array([-h[1], h[0]]) * 0.1
        head = h * self.stride_m * math.sin(2.0 * math.pi * 0.9 * t_s)
        c = np.array(self.xy(t_s))
        return np.stack([c + side + head, c - side - head])


@dataclass(frozen=True)
class SteppingWalker(CornerWalker):
    """A corner walker whose feet are planted, as a walking person's are: each lands on a
    footfall ``step_s`` after the other, half a stride beside the path alternately, and stands
    there until the other has landed; then it swings to its next footfall. So the first step
    of the turn lands across the old heading,
    a stride from the foot still planted on the old line. Both feet stand for ``double_s``
    after a landing; then the one behind lifts and is not seen until it lands (its circle is
    the planted one's)."""

    step_s: float = 0.55
    hip_m: float = 0.1
    double_s: float = 0.3

    def _footfall(self, k: int) -> np.ndarray:
        """Where step ``k`` lands: the path half a step ahead of its landing, beside it."""
        t = (k + 0.5) * self.step_s
        c = np.array(self.xy(t))
        ahead = np.array(self.xy(t + 0.05)) - c
        h = ahead / max(float(np.hypot(*ahead)), 1e-9)
        side = 1.0 if k % 2 == 0 else -1.0
        return c + side * self.hip_m * np.array([-h[1], h[0]])

    def legs_xy(self, t_s: float) -> np.ndarray:
        k = math.floor(t_s / self.step_s)  # the last step that has landed
        planted = self._footfall(k)
        behind = self._footfall(k - 1) if t_s - k * self.step_s < self.double_s else planted
        return np.stack([planted, behind])
