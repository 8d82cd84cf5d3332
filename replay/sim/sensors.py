"""The simulated laser (rayTestBatch) and camera (replay.sim.render), both placed through the rig.

Laser: one ray per beam from the laser origin out to ``range_max_m``; the first hit gives the
range. Gaussian range noise is added and a small share of beams drop out; beams with no return
and dropouts are written as inf. The sweep is taken as instantaneous (``time_increment = 0``).

Camera: a pinhole with the rig's K, looking along the optical frame's +z; images come from the
gl renderer, the EGL plugin or the TinyRenderer (replay.sim.render).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from replay.errors import ScenarioError
from replay.rig import Rig, Transform
from replay.sim.scenario import Laser
from replay.sim.world import RAY_MASK, SimWorld
from replay.types import FloatArray, ImageArray


def base_in_odom(x: float, y: float, yaw: float) -> Transform:
    return Transform.from_rpy((x, y, 0.0), (0.0, 0.0, yaw))


@dataclass(frozen=True, eq=False)
class LaserModel:
    """Beam geometry of the laser in base_footprint."""

    cfg: Laser
    origin_base: FloatArray  # (3,)
    dirs_base: FloatArray  # (N, 3) unit directions

    @staticmethod
    def of(cfg: Laser, rig: Rig) -> LaserModel:
        half = math.radians(cfg.fov_deg) / 2
        angles = np.linspace(-half, half, cfg.beams)
        local = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)
        return LaserModel(cfg, rig.laser_in_base.translation.copy(),
                          local @ rig.laser_in_base.rotation.T)

    @property
    def angle_min(self) -> float:
        return -math.radians(self.cfg.fov_deg) / 2

    @property
    def angle_increment(self) -> float:
        return math.radians(self.cfg.fov_deg) / (self.cfg.beams - 1)

    def true_ranges(self, world: SimWorld, pose: Transform) -> FloatArray:
        """Noise-free ranges (inf for no return) from the base pose ``pose`` in odom."""
        start = pose.apply(self.origin_base[None, :])[0]
        ends = start + (self.dirs_base @ pose.rotation.T) * self.cfg.range_max_m
        starts = [start.tolist()] * len(ends)  # one origin for every beam
        hits = world.p.rayTestBatch(starts, ends.tolist(), collisionFilterMask=RAY_MASK,
                                    physicsClientId=world.cid)
        frac = np.array([h[2] if h[0] >= 0 else np.inf for h in hits], dtype=np.float64)
        return frac * self.cfg.range_max_m

    def measure(self, world: SimWorld, pose: Transform, rng: np.random.Generator) -> FloatArray:
        """Ranges as the sensor reports them: noisy, with dropouts and no-returns as inf."""
        r = self.true_ranges(world, pose)
        noise = rng.normal(0.0, self.cfg.noise_sigma_m, r.size)
        drop = rng.random(r.size) < self.cfg.dropout_rate
        out = r + noise
        bad = drop | ~np.isfinite(r) | (out < self.cfg.range_min_m) | (out > self.cfg.range_max_m)
        out[bad] = np.inf
        return out


class CameraSensor:
    """Renders the rig's camera from a base pose (with the world's renderer)."""

    NEAR_M, FAR_M = 0.05, 40.0

    def __init__(self, world: SimWorld, rig: Rig) -> None:
        cam = rig.camera
        fx, fy, cx, cy = cam.K[0, 0], cam.K[1, 1], cam.K[0, 2], cam.K[1, 2]
        if abs(fx - fy) > 1e-6 * fx or abs(cx - cam.width / 2) > 0.5 or abs(
                cy - cam.height / 2) > 0.5 or np.any(cam.D != 0):
            raise ScenarioError(f"the simulator renders only a centred pinhole with fx = fy and no "
                                f"distortion (rig {rig.source})")
        self.world = world
        self.rig = rig
        self.width, self.height = cam.width, cam.height
        vfov_deg = math.degrees(2 * math.atan2(cam.height / 2, fy))
        self.projection = world.p.computeProjectionMatrixFOV(
            vfov_deg, cam.width / cam.height, self.NEAR_M, self.FAR_M)

    def render(self, pose: Transform) -> ImageArray:
        """A BGR uint8 image seen from the base pose ``pose`` in odom."""
        p = self.world.p
        optical = pose.compose(self.rig.camera_in_base)
        eye = optical.translation
        forward, down = optical.rotation[:, 2], optical.rotation[:, 1]
        view = p.computeViewMatrix(eye.tolist(), (eye + forward).tolist(), (-down).tolist())
        return self.world.render.image(self.width, self.height, view, self.projection)
