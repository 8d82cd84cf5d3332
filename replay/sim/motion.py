"""Where everyone is at time t: routes, walking timelines with stops, and the oracle follower.

Pure numpy (no pybullet): the whole trajectory of every person and of the robot is computed up
front, then the sensors sample it at their own stamps. People are kinematic: their pelvis moves
along a piecewise-linear route at the scenario speed; the legs come from the mocap (see
``replay.sim.mocap``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from replay.sim.scenario import Person, Robot
from replay.types import FloatArray

#: Heading is the direction of the route over +-this many metres, so corners turn smoothly.
HEADING_WINDOW_M = 0.3


def wrap_angle(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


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

    @staticmethod
    def of(person: Person, route: Polyline | None = None) -> Walk:
        path = route if route is not None else Polyline.of(person.route)
        length = path.length_m
        t, s = [0.0, person.start_s], [0.0, 0.0]
        for stop in sorted(person.stops, key=lambda st: st.at_m):
            at = min(stop.at_m, length)
            if at < s[-1]:
                continue
            t.append(t[-1] + (at - s[-1]) / person.speed_mps)
            s.append(at)
            t.append(t[-1] + stop.duration_s)
            s.append(at)
        t.append(t[-1] + (length - s[-1]) / person.speed_mps)
        s.append(length)
        end = t[-1] if person.hide_at_end else math.inf
        return Walk(path, np.asarray(t), np.asarray(s), end)

    def s_at(self, t_s: FloatArray | float) -> FloatArray:
        return np.interp(np.asarray(t_s, dtype=np.float64), self.knots_t, self.knots_s)

    def speed_at(self, t_s: float) -> float:
        dt = 1e-3
        return float(self.s_at(t_s + dt) - self.s_at(t_s)) / dt

    def visible(self, t_s: float) -> bool:
        return t_s <= self.hide_after_s

    def pose(self, t_s: float) -> tuple[float, float, float]:
        """(x, y, heading) of the route point the pelvis walks over at ``t_s``."""
        s = float(self.s_at(t_s))
        xy = self.route.at(s)
        return float(xy[0]), float(xy[1]), float(self.route.heading(s))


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


def follow(target: Walk, robot: Robot, duration_s: float, *, dt_s: float = 0.005) -> RobotTrack:
    """Drive a differential-drive base from truth so it keeps ``follow_distance_m`` behind.

    The follow distance (like the start gap) is measured from the robot's front edge to the
    ground point under the pelvis, so at 1 m a camera at the front sees the legs and the hips.
    The robot steers at the point of the target's own path half the centre distance behind the
    target (so it turns corners where the person did instead of cutting them), and sets its speed
    from the straight-line gap minus the follow distance plus the target's own speed. It never
    reverses. Speeds and accelerations respect the TIAGo Base limits.
    """
    x, y, yaw = robot_start(target.route, robot)
    keep_m = robot.radius_m + robot.follow_distance_m  # centre to pelvis
    trail = Polyline.of(np.vstack([[x, y], target.route.points]))
    offset = trail.length_m - target.route.length_m
    n = math.ceil(duration_s / dt_s) + 2
    xs, ys, yaws, vs, ws = (np.empty(n) for _ in range(5))
    v = w = 0.0
    k_v, k_w, w_accel = 1.2, 3.0, 6.0
    for i in range(n):
        xs[i], ys[i], yaws[i], vs[i], ws[i] = x, y, yaw, v, w
        t = i * dt_s
        s_t = float(target.s_at(t)) + offset
        px, py = trail.at(s_t)
        gx, gy = trail.at(s_t - 0.5 * keep_m)
        gap = math.hypot(px - x, py - y)
        alpha = wrap_angle(math.atan2(gy - y, gx - x) - yaw)
        if math.hypot(gx - x, gy - y) < 0.05:
            alpha = wrap_angle(math.atan2(py - y, px - x) - yaw)
        v_cmd = (k_v * (gap - keep_m) + target.speed_at(t)) * max(
            math.cos(alpha), 0.0)
        v_cmd = min(max(v_cmd, 0.0), robot.max_v_mps)
        if gap < keep_m * 0.8:
            v_cmd = 0.0
        w_cmd = min(max(k_w * alpha, -robot.max_w_radps), robot.max_w_radps)
        v += min(max(v_cmd - v, -robot.max_accel_mps2 * dt_s), robot.max_accel_mps2 * dt_s)
        w += min(max(w_cmd - w, -w_accel * dt_s), w_accel * dt_s)
        yaw = wrap_angle(yaw + w * dt_s)
        x += v * math.cos(yaw) * dt_s
        y += v * math.sin(yaw) * dt_s
    return RobotTrack(dt_s, xs, ys, yaws, vs, ws)
