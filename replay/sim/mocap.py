"""The bundled walk motion capture, sampled by phase.

The motion is pybullet_data's ``data/motions/humanoid3d_walk.txt``, a JSON file (read directly:
importing pybullet_envs would pull in gym). ``Frames`` holds 39 rows of 44 numbers (DESIGN 12):
frame duration; root position (x, y, z, Y-up, metres at globalScaling 0.25) and root rotation
(w, x, y, z); then chest, neck, right hip, right knee (1 angle), right ankle, right shoulder,
right elbow (1), left hip, left knee (1), left ankle, left shoulder, left elbow (1). The last
row repeats the first one stride further on, so one cycle is 38 frames and the root advances
``stride_m`` over it.

Cadence is tied to speed by advancing the phase with the distance walked: one cycle per stride.
The feet therefore do not skate at any speed (cadence proportional to speed).
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from replay.types import FloatArray

#: (joint index with URDF_MAINTAIN_LINK_ORDER, number of values) in the motion file's order.
JOINTS: tuple[tuple[int, int], ...] = (
    (1, 4), (2, 4),  # chest, neck
    (3, 4), (4, 1), (5, 4), (6, 4), (7, 1),  # right hip, knee, ankle, shoulder, elbow
    (9, 4), (10, 1), (11, 4), (12, 4), (13, 1),  # left hip, knee, ankle, shoulder, elbow
)
#: globalScaling the motion's root positions are expressed at.
MOCAP_SCALING = 0.25
#: globalScaling per metre of body height (0.27 gives about 1.7 m; DESIGN 12).
SCALING_PER_M = 0.27 / 1.7


@dataclass(frozen=True)
class Pose:
    """One body pose: root height and lateral sway (metres, at the person's scale), the root
    rotation in the motion's Y-up frame (x, y, z, w), and the joint values for
    ``resetJointStateMultiDof`` (spherical joints as x, y, z, w)."""

    root_height_m: float
    root_lateral_m: float
    root_xyzw: tuple[float, float, float, float]
    joints: tuple[tuple[int, tuple[float, ...]], ...]


def slerp(q0: FloatArray, q1: FloatArray, a: float) -> FloatArray:
    dot = float(np.dot(q0, q1))
    if dot < 0.0:
        q1, dot = -q1, -dot
    if dot > 0.9995:
        q = q0 + a * (q1 - q0)
    else:
        theta = np.arccos(dot)
        q = (np.sin((1 - a) * theta) * q0 + np.sin(a * theta) * q1) / np.sin(theta)
    return np.asarray(q / np.linalg.norm(q))


def _wxyz_to_xyzw(q: FloatArray) -> tuple[float, float, float, float]:
    return (float(q[1]), float(q[2]), float(q[3]), float(q[0]))


@dataclass(frozen=True, eq=False)
class WalkCycle:
    """The motion's frames as an array, sampled at a phase in [0, 1) of one stride."""

    frames: FloatArray  # (38, 44): one cycle without the repeated last row
    stride_m: float  # root advance over one cycle at MOCAP_SCALING

    @staticmethod
    @functools.cache
    def load(path: str | None = None) -> WalkCycle:
        if path is None:
            import pybullet_data

            path = str(Path(pybullet_data.getDataPath()) / "data/motions/humanoid3d_walk.txt")
        doc = json.loads(Path(path).read_text())
        frames = np.asarray(doc["Frames"], dtype=np.float64)
        return WalkCycle(frames[:-1], float(frames[-1, 1] - frames[0, 1]))

    def pose(self, phase: float, scale: float) -> Pose:
        """The pose at ``phase`` (cycles; only the fraction matters), for a body ``scale`` times
        the motion's size."""
        n = len(self.frames)
        f = (phase % 1.0) * n
        k = int(f) % n
        a = f - int(f)
        r0, r1 = self.frames[k], self.frames[(k + 1) % n]
        root = slerp(r0[4:8], r1[4:8], a)
        joints: list[tuple[int, tuple[float, ...]]] = []
        i = 8
        for joint, size in JOINTS:
            if size == 4:
                joints.append((joint, _wxyz_to_xyzw(slerp(r0[i:i + 4], r1[i:i + 4], a))))
            else:
                joints.append((joint, (float(r0[i] + a * (r1[i] - r0[i])),)))
            i += size
        height = (r0[2] + a * (r1[2] - r0[2])) * scale
        lateral = (r0[3] + a * (r1[3] - r0[3])) * scale
        return Pose(float(height), float(lateral), _wxyz_to_xyzw(root), tuple(joints))
