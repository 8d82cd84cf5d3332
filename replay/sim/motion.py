"""Where everyone is at time t: routes, walking timelines with stops, and the oracle follower.

Pure numpy (no pybullet): the whole trajectory of every person and of the robot is computed up
front, then the sensors sample it at their own stamps. People are kinematic: their pelvis moves
along a piecewise-linear route at the scenario speed; the legs come from the mocap (see
``replay.sim.mocap``).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from replay.sim.scenario import SIT_S, Person, Posture, Robot
from replay.types import FloatArray

#: Heading is the direction of the route over +-this many metres, so corners turn smoothly.
HEADING_WINDOW_M = 0.3


def wrap_angle(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _speed_at(changes: Sequence[tuple[float, float]], speed_mps: float, at_m: float) -> float:
    """The speed at ``at_m`` metres of a route: the last change at or before it, else the base."""
    return next((v for m, v in reversed(changes) if m <= at_m), speed_mps)


def _ease(x: float) -> float:
    """0 -> 1 smoothly (smoothstep) for x in [0, 1], clamped outside."""
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


@dataclass(frozen=True)
class Posing:
    """What a person does during one stop: turn on the spot, maybe sit (see scenario.Stop)."""

    start_s: float
    end_s: float
    turn_rad: float
    turn_s: float
    sit: bool

    def at(self, t_s: float) -> tuple[float, float]:
        """(heading offset in rad, sitting in [0, 1]) at ``t_s``."""
        if not self.start_s < t_s < self.end_s:
            return 0.0, 0.0
        a, b, d = self.start_s, self.end_s, max(self.turn_s, 1e-9)
        turn = self.turn_rad * min(_ease((t_s - a) / d), _ease((b - t_s) / d))
        sit = 0.0
        if self.sit:
            down, up = t_s - a - self.turn_s, b - self.turn_s - t_s
            sit = min(_ease(down / SIT_S), _ease(up / SIT_S))
        return turn, sit


@dataclass(frozen=True, eq=False)
class Polyline:
    """A piecewise-linear path parametrised by arc length s (metres)."""

    points: FloatArray  # (N, 2)
    cum_m: FloatArray  # (N,) arc length at each vertex

    @staticmethod
    def of(points: object) -> Polyline:
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        keep = np.concatenate([[True], seg > 1e-9])  # drop repeated waypoints
        pts = pts[keep]
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        return Polyline(pts, np.concatenate([[0.0], np.cumsum(seg)]))

    @property
    def length_m(self) -> float:
        return float(self.cum_m[-1])

    def at(self, s_m: FloatArray | float) -> FloatArray:
        """Points at arc lengths ``s_m`` (clamped to the path); (2,) for a scalar, else (N, 2)."""
        s = np.clip(np.asarray(s_m, dtype=np.float64), 0.0, self.length_m)
        x = np.interp(s, self.cum_m, self.points[:, 0])
        y = np.interp(s, self.cum_m, self.points[:, 1])
        return np.stack([x, y], axis=-1)

    def heading(self, s_m: FloatArray | float) -> FloatArray:
        """Walking direction at ``s_m``, smoothed over +-HEADING_WINDOW_M around corners."""
        s = np.asarray(s_m, dtype=np.float64)
        d = self.at(s + HEADING_WINDOW_M) - self.at(s - HEADING_WINDOW_M)
        return np.arctan2(d[..., 1], d[..., 0])


@dataclass(frozen=True, eq=False)
class Walk:
    """One person's arc length along their route as a function of time (walk, stop, walk)."""

    route: Polyline
    knots_t: FloatArray  # times of the piecewise-linear s(t)
    knots_s: FloatArray
    hide_after_s: float  # time after which the person has left the scene (inf: never)
    speed_mps: float = 1.0
    stands: tuple[tuple[float, float, float], ...] = ()  # (from_s, to_s, at_m) after walking
    speeds: tuple[tuple[float, float], ...] = ()  # (from_m, speed) changes along the route
    posings: tuple[Posing, ...] = ()  # turns and sitting during stops
    show_from_s: float = -math.inf  # time before which the person is not in the scene

    @staticmethod
    def of(person: Person, route: Polyline | None = None, *,
           start_s: float | None = None) -> Walk:
        """The walk of ``person``; ``start_s`` overrides the person's own (may be negative: the
        person is then already walking at t = 0)."""
        path = route if route is not None else Polyline.of(person.route)
        length = path.length_m
        start = person.start_s if start_s is None else start_s
        t, s = ([0.0, start], [0.0, 0.0]) if start >= 0 else ([start], [0.0])
        changes = tuple((c.at_m, c.speed_mps) for c in person.speeds)
        stands, posings = [], []

        def walk_to(to_m: float) -> None:
            for m, _ in changes:
                if s[-1] < m < to_m:
                    t.append(t[-1] + (m - s[-1]) / _speed_at(changes, person.speed_mps, s[-1]))
                    s.append(m)
            t.append(t[-1] + (to_m - s[-1]) / _speed_at(changes, person.speed_mps, s[-1]))
            s.append(to_m)

        for stop in sorted(person.stops, key=lambda st: st.at_m):
            at = min(stop.at_m, length)
            if at < s[-1]:
                continue
            walk_to(at)
            stands.append((t[-1], t[-1] + stop.duration_s, at))
            if stop.turn_deg or stop.posture is Posture.SIT:
                posings.append(Posing(t[-1], t[-1] + stop.duration_s, math.radians(stop.turn_deg),
                                      stop.turn_s, stop.posture is Posture.SIT))
            t.append(t[-1] + stop.duration_s)
            s.append(at)
        walk_to(length)
        stands.append((t[-1], math.inf, length))
        end = t[-1] if person.hide_at_end else math.inf
        show = start if person.hide_before_start else -math.inf
        return Walk(path, np.asarray(t), np.asarray(s), end, person.speed_mps, tuple(stands),
                    changes, tuple(posings), show)

    def speed_at(self, at_m: float) -> float:
        """The walking speed at ``at_m`` metres of the route."""
        return _speed_at(self.speeds, self.speed_mps, at_m)

    def t_at(self, s_m: float) -> float:
        """The first time the person is ``s_m`` metres along the route (clamped to the walk)."""
        ks, kt = self.knots_s, self.knots_t
        i = int(np.searchsorted(ks, s_m, side="left"))
        if i <= 0:
            return float(kt[0])
        if i >= len(ks):
            return float(kt[-1])
        a = (s_m - ks[i - 1]) / (ks[i] - ks[i - 1])
        return float(kt[i - 1] + a * (kt[i] - kt[i - 1]))

    def posing_at(self, t_s: float) -> tuple[float, float]:
        """(heading offset, sitting) at ``t_s``: nonzero only while turning or seated."""
        for p in self.posings:
            if p.start_s < t_s < p.end_s:
                return p.at(t_s)
        return 0.0, 0.0

    def gait_at(self, t_s: float, stride_m: float,
                feet_together: Sequence[float]) -> tuple[float, float]:
        """(phase, stand) at ``t_s``.

        ``phase`` is the walk cycle's phase in cycles: one cycle per stride walked; when the
        person stops, a closing step at walking cadence carries it on to the next phase in
        ``feet_together`` (fractions of a cycle, where the ankles pass each other), so nobody
        stands mid-stride. ``stand`` in [0, 1] says how far the swing leg is set down beside the
        standing one: it rises with the closing step and falls back over as long once walking
        resumes.
        """
        extra, stand = 0.0, 0.0
        for start, stop, at_m in self.stands:
            if t_s <= start:
                break
            phi0 = at_m / stride_m + extra
            delta = min((m - phi0) % 1.0 for m in feet_together) if feet_together else 0.0
            closing_s = max(delta * stride_m / self.speed_at(at_m), 0.2)
            done = min((min(t_s, stop) - start) / closing_s, 1.0)
            if t_s < stop:
                return phi0 + delta * done, done
            extra += delta * done
            stand = max(done - (t_s - stop) / closing_s, 0.0)
        return float(self.s_at(t_s)) / stride_m + extra, stand

    def s_at(self, t_s: FloatArray | float) -> FloatArray:
        return np.interp(np.asarray(t_s, dtype=np.float64), self.knots_t, self.knots_s)

    def visible(self, t_s: float) -> bool:
        return self.show_from_s <= t_s <= self.hide_after_s

    def pose(self, t_s: float) -> tuple[float, float, float]:
        """(x, y, heading) of the route point the pelvis walks over at ``t_s`` (the heading
        turns with the person during a stop)."""
        s = float(self.s_at(t_s))
        xy = self.route.at(s)
        heading = float(self.route.heading(s))
        if self.posings:
            heading = wrap_angle(heading + self.posing_at(t_s)[0])
        return float(xy[0]), float(xy[1]), heading


def distractor_walks(people: Sequence[Person], target: Walk) -> tuple[Walk, ...]:
    """The distractors' walks; one with ``meet`` starts so that it is ``meet.at_m`` along its
    route when the target is ``meet.target_m`` along the target's (plus ``meet.offset_s``)."""
    walks = []
    for p in people:
        if p.meet is None:
            walks.append(Walk.of(p))
            continue
        own = Walk.of(p, start_s=0.0)
        start = target.t_at(p.meet.target_m) + p.meet.offset_s - own.t_at(p.meet.at_m)
        walks.append(Walk.of(p, start_s=start))
    return tuple(walks)


@dataclass(frozen=True, eq=False)
class RobotTrack:
    """The robot's odom pose and twist sampled every ``dt_s`` from t = 0."""

    dt_s: float
    x: FloatArray
    y: FloatArray
    yaw: FloatArray
    v: FloatArray
    w: FloatArray

    def pose(self, t_s: float) -> tuple[float, float, float]:
        """(x, y, yaw) at ``t_s``, linearly interpolated between samples."""
        f = min(max(t_s / self.dt_s, 0.0), len(self.x) - 1.0)
        i = min(int(f), len(self.x) - 2)
        a = f - i
        yaw = self.yaw[i] + a * wrap_angle(float(self.yaw[i + 1] - self.yaw[i]))
        return (float(self.x[i] + a * (self.x[i + 1] - self.x[i])),
                float(self.y[i] + a * (self.y[i + 1] - self.y[i])), wrap_angle(float(yaw)))

    def twist(self, t_s: float) -> tuple[float, float]:
        i = min(max(round(t_s / self.dt_s), 0), len(self.v) - 1)
        return float(self.v[i]), float(self.w[i])


def robot_start(route: Polyline, robot: Robot) -> tuple[float, float, float]:
    """The robot's start pose: on the route's line, ``start_gap_m`` behind the target, facing it."""
    heading = float(math.atan2(*(route.points[1] - route.points[0])[::-1]))
    back = robot.radius_m + robot.start_gap_m
    x0, y0 = route.points[0]
    return float(x0 - back * math.cos(heading)), float(y0 - back * math.sin(heading)), heading


class Follower:
    """The follower's control law, stepped in time; it only knows what it was shown.

    It keeps the trail of target positions it was shown (truth for the oracle, a tracker's
    estimates in closed loop), steers at the trail point half the centre distance behind the
    latest one (so it turns corners where the person did instead of cutting them), and sets its
    speed from the straight-line gap minus the follow distance, plus the target's speed along the
    trail over the last ``SPEED_WINDOW_S``. It never reverses. Speeds and accelerations respect
    the TIAGo Base limits. Without a target it brakes to a stop.

    The follow distance (like the start gap) is measured from the robot's front edge to the
    ground point under the pelvis; at the default 1.2 m a camera at the front sees legs and hips.
    """

    SPEED_WINDOW_S = 0.5
    K_V, K_W, W_ACCEL = 1.2, 3.0, 6.0

    def __init__(self, robot: Robot, start: tuple[float, float, float]) -> None:
        self.robot = robot
        self.keep_m = robot.radius_m + robot.follow_distance_m  # centre to pelvis
        self.x, self.y, self.yaw = start
        self.v = self.w = 0.0
        self._xy: list[tuple[float, float]] = [(self.x, self.y)]
        self._s: list[float] = [0.0]
        self._t: list[float] = [0.0]

    def see(self, t_s: float, xy: tuple[float, float]) -> None:
        """Add a target position to the trail."""
        step = math.dist(xy, self._xy[-1])
        if step > 0.005:
            self._xy.append((float(xy[0]), float(xy[1])))
            self._s.append(self._s[-1] + step)
            self._t.append(t_s)

    def _trail_at(self, s_m: float) -> tuple[float, float]:
        s = min(max(s_m, 0.0), self._s[-1])
        i = max(bisect.bisect_right(self._s, s) - 1, 0)
        if i >= len(self._s) - 1:
            return self._xy[-1]
        a = (s - self._s[i]) / (self._s[i + 1] - self._s[i])
        (x0, y0), (x1, y1) = self._xy[i], self._xy[i + 1]
        return x0 + a * (x1 - x0), y0 + a * (y1 - y0)

    def _target_speed(self, t_s: float) -> float:
        i = bisect.bisect_left(self._t, t_s - self.SPEED_WINDOW_S)
        if i >= len(self._t) - 1:
            return 0.0
        return (self._s[-1] - self._s[i]) / max(t_s - self._t[i], self.SPEED_WINDOW_S)

    def step(self, t_s: float, dt_s: float, *, has_target: bool = True) -> None:
        """Advance by ``dt_s`` from ``t_s``."""
        robot, x, y = self.robot, self.x, self.y
        v_cmd = w_cmd = 0.0
        if has_target and len(self._xy) > 1:
            px, py = self._xy[-1]
            gx, gy = self._trail_at(self._s[-1] - 0.5 * self.keep_m)
            gap = math.hypot(px - x, py - y)
            alpha = wrap_angle(math.atan2(gy - y, gx - x) - self.yaw)
            if math.hypot(gx - x, gy - y) < 0.05:
                alpha = wrap_angle(math.atan2(py - y, px - x) - self.yaw)
            v_cmd = (self.K_V * (gap - self.keep_m) + self._target_speed(t_s)) * max(
                math.cos(alpha), 0.0)
            v_cmd = 0.0 if gap < 0.8 * self.keep_m else min(max(v_cmd, 0.0), robot.max_v_mps)
            w_cmd = min(max(self.K_W * alpha, -robot.max_w_radps), robot.max_w_radps)
        a_v, a_w = robot.max_accel_mps2 * dt_s, self.W_ACCEL * dt_s
        self.v += min(max(v_cmd - self.v, -a_v), a_v)
        self.w += min(max(w_cmd - self.w, -a_w), a_w)
        self.yaw = wrap_angle(self.yaw + self.w * dt_s)
        self.x += self.v * math.cos(self.yaw) * dt_s
        self.y += self.v * math.sin(self.yaw) * dt_s


def follow(target: Walk, robot: Robot, duration_s: float, *, dt_s: float = 0.005) -> RobotTrack:
    """The oracle follower: a Follower shown the truth every ``dt_s``, sampled into a track."""
    f = Follower(robot, robot_start(target.route, robot))
    n = math.ceil(duration_s / dt_s) + 2
    xs, ys, yaws, vs, ws = (np.empty(n) for _ in range(5))
    times = [i * dt_s for i in range(n)]
    # the truth at every step in one call: np.interp gives each element what a scalar call does
    truth = target.route.at(target.s_at(np.array(times))).tolist()
    for i, (t, xy) in enumerate(zip(times, truth, strict=True)):
        xs[i], ys[i], yaws[i], vs[i], ws[i] = f.x, f.y, f.yaw, f.v, f.w
        f.see(t, (xy[0], xy[1]))
        f.step(t, dt_s)
    return RobotTrack(dt_s, xs, ys, yaws, vs, ws)


class LiveTrack:
    """The robot driven online (closed loop): same interface as RobotTrack, integrated forward
    as sensors ask for later times; ``see``/``lose`` feed it a tracker's output."""

    def __init__(self, robot: Robot, start: tuple[float, float, float], *,
                 dt_s: float = 0.005) -> None:
        self.follower = Follower(robot, start)
        self.dt_s = dt_s
        self.t_s = 0.0
        self.has_target = False

    def _advance(self, t_s: float) -> None:
        while self.t_s + self.dt_s <= t_s + 1e-12:
            self.follower.step(self.t_s, self.dt_s, has_target=self.has_target)
            self.t_s += self.dt_s

    def pose(self, t_s: float) -> tuple[float, float, float]:
        self._advance(t_s)
        f, extra = self.follower, max(t_s - self.t_s, 0.0)
        yaw = f.yaw + f.w * extra
        return (f.x + f.v * math.cos(yaw) * extra, f.y + f.v * math.sin(yaw) * extra,
                wrap_angle(yaw))

    def twist(self, t_s: float) -> tuple[float, float]:
        self._advance(t_s)
        return self.follower.v, self.follower.w

    def see(self, t_s: float, xy: tuple[float, float] | None) -> None:
        """The tracker's target at ``t_s`` in odom, or None when it has lost the person."""
        self._advance(t_s)
        self.has_target = xy is not None
        if xy is not None:
            self.follower.see(t_s, xy)
