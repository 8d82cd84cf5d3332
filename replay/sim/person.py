"""A walking person: the pybullet_data humanoid posed from the walk mocap, dressed per scenario.

Facts used (DESIGN 12): ``humanoid/humanoid.urdf`` is Y-up, so it is loaded rotated +90 deg about
x with ``URDF_MAINTAIN_LINK_ORDER`` (joint indices then follow the motion file); globalScaling
0.27 gives about 1.7 m. The root is moved kinematically along the route, heading along it; the
joints come from the mocap.

Clothing:
- ``trousers``: the legs are in the laser plane (two curves).
- ``skirt``: a long garment, an elliptic truncated cone from the hips down to 5 cm, follows the
  pelvis. The fabric drapes over the legs, so the legs under it leave the laser's collision
  group: a laser at 10 cm sees one curve.
"""

from __future__ import annotations

import math

import numpy as np

from replay.sim.mocap import MOCAP_SCALING, SCALING_PER_M, WalkCycle, slerp
from replay.sim.motion import Walk
from replay.sim.scenario import BODY_BACK_M, Clothing, Person
from replay.sim.world import GROUP_COVERED, SimWorld, quiet

#: Link indices (URDF_MAINTAIN_LINK_ORDER) by body part.
PELVIS, CHEST, HEAD = 0, 1, 2
LEGS = (3, 4, 9, 10)  # hips (thighs) and knees (shins)
FEET = (5, 11)
ARMS = (6, 7, 12, 13)
HANDS = (8, 14)
#: The skirt at 1.7 m: top radius at the hips, elliptic hem (along, across the walk) at 5 cm.
SKIRT_TOP_Z_M, SKIRT_HEM_Z_M = 0.92, 0.05
SKIRT_TOP_R_M, SKIRT_HEM_R_M = (0.19, 0.16), (BODY_BACK_M[Clothing.SKIRT], 0.28)
SKIRT_SEGMENTS = 24
HIDDEN_XYZ = (500.0, 500.0, -50.0)
RIGHT_LEG, LEFT_LEG = (3, 4, 5), (9, 10, 11)  # hip, knee, ankle
#: Seated joint values (motion frame, Y-up): hips flexed 90 deg forward about the lateral z
#: axis, knees bent 90 deg, ankles neutral. Checked on the humanoid: the thighs point forward
#: and the shins hang down, feet about 0.45 m in front of the pelvis.
SEATED = {3: (0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)), 9: (
    0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)), 4: (-math.pi / 2,),
    10: (-math.pi / 2,), 5: (0.0, 0.0, 0.0, 1.0), 11: (0.0, 0.0, 0.0, 1.0)}


def _flexion(values: tuple[float, ...]) -> tuple[float, ...]:
    """Only the bending about the lateral axis (z in the motion's frame) of a joint value: the
    twist of a quaternion (x, y, z, w) about z; a knee angle stays. The stance leg's sideways
    lean (its foot under the body's centre) is dropped, so two legs set this way stand apart."""
    if len(values) == 4:
        _, _, z, w = values
        n = math.hypot(z, w) or 1.0
        return (0.0, 0.0, z / n, w / n)
    return values


def _blend(a: tuple[float, ...], b: tuple[float, ...], k: float) -> tuple[float, ...]:
    if len(a) == 4:
        q0, q1 = np.asarray(a), np.asarray(b)
        q = slerp(np.array([q0[3], *q0[:3]]), np.array([q1[3], *q1[:3]]), k)
        return (float(q[1]), float(q[2]), float(q[3]), float(q[0]))
    return tuple(float(u + k * (v - u)) for u, v in zip(a, b, strict=True))


def _skirt_mesh(scale: float) -> tuple[list[list[float]], list[int]]:
    """Vertices (top ring, then hem ring) and triangles of the skirt's side and top."""
    verts: list[list[float]] = []
    for z, (rx, ry) in ((SKIRT_TOP_Z_M, SKIRT_TOP_R_M), (SKIRT_HEM_Z_M, SKIRT_HEM_R_M)):
        for k in range(SKIRT_SEGMENTS):
            a = 2 * math.pi * k / SKIRT_SEGMENTS
            verts.append([rx * scale * math.cos(a), ry * scale * math.sin(a), z * scale])
    n = SKIRT_SEGMENTS
    idx: list[int] = []
    for k in range(n):
        a, b, c, d = k, (k + 1) % n, n + k, n + (k + 1) % n
        idx += [a, c, b, b, c, d]  # outward
        idx += [a, b, c, b, d, c]  # and inward, so either side renders
    for k in range(1, n - 1):
        idx += [0, k, k + 1, 0, k + 1, k]
    return verts, idx


class SimPerson:
    """One humanoid in a SimWorld; ``place`` poses it at a route point and walk phase."""

    def __init__(self, world: SimWorld, person: Person, cycle: WalkCycle) -> None:
        self.world = world
        self.p = p = world.p
        self.cid = world.cid
        self.cycle = cycle
        self.person = person
        self.body_scale = person.height_m * SCALING_PER_M / MOCAP_SCALING
        with quiet():
            self.body = int(p.loadURDF(
                "humanoid/humanoid.urdf", HIDDEN_XYZ, useFixedBase=True,
                globalScaling=person.height_m * SCALING_PER_M,
                flags=p.URDF_MAINTAIN_LINK_ORDER, physicsClientId=self.cid))
        world.render.moving(self.body)
        self.stride_m = cycle.stride_m * self.body_scale
        colors = person.colors
        skirt = person.clothing is Clothing.SKIRT
        parts = {PELVIS: colors.bottom, CHEST: colors.top, HEAD: colors.skin}
        parts.update(dict.fromkeys(ARMS, colors.top))
        parts.update(dict.fromkeys(HANDS, colors.skin))
        parts.update(dict.fromkeys(FEET, colors.shoes))
        parts.update(dict.fromkeys(LEGS, colors.skin if skirt else colors.bottom))
        for link, rgba in parts.items():
            p.changeVisualShape(self.body, link, rgbaColor=rgba, physicsClientId=self.cid)
        self.skirt: int | None = None
        if skirt:
            for link in (*LEGS, *FEET):
                p.setCollisionFilterGroupMask(self.body, link, GROUP_COVERED, 0,
                                              physicsClientId=self.cid)
            verts, idx = _skirt_mesh(self.person.height_m / 1.7)
            col = p.createCollisionShape(p.GEOM_MESH, vertices=verts, physicsClientId=self.cid)
            self.skirt = world.render.mesh_body(verts, idx, None, colors.bottom, HIDDEN_XYZ,
                                                collision=col, mass=1.0)
            world.render.moving(self.skirt)
        self._upright = p.getQuaternionFromEuler((math.pi / 2, 0.0, 0.0))
        self._swing: dict[float, tuple[tuple[int, ...], tuple[int, ...]]] = {}
        self.feet_together = self._feet_together()
        self.sit_drop_m = 0.0
        self.sit_drop_m = self._sit_drop()

    def _feet_together(self) -> tuple[float, ...]:
        """Phases (fractions of a cycle) where the ankles pass each other: where a person who
        stops ends up standing."""
        n = len(self.cycle.frames)
        gaps, right_up = [], []
        for k in range(n):
            self.place(0.0, 0.0, 0.0, k / n)
            right, left = (self.p.getLinkState(self.body, link, physicsClientId=self.cid)[0]
                           for link in FEET)
            gaps.append(abs(right[0] - left[0]))
            right_up.append(right[2] > left[2])
        self.hide()
        phases = [k for k in range(n) if gaps[k] <= gaps[k - 1] and gaps[k] < gaps[(k + 1) % n]]
        self._swing = {k / n: (RIGHT_LEG, LEFT_LEG) if right_up[k] else (LEFT_LEG, RIGHT_LEG)
                       for k in phases}
        return tuple(k / n for k in phases)

    def _sit_drop(self) -> float:
        """How far the pelvis goes down when seated: the feet (lifted by the bent legs) back on
        the floor."""
        heights = []
        for sit in (0.0, 1.0):
            self.place(0.0, 0.0, 0.0, self.feet_together[0], 1.0, sit)
            heights.append(min(self.p.getLinkState(self.body, link, physicsClientId=self.cid)[0][2]
                               for link in FEET))
        self.hide()
        return max(heights[1] - heights[0], 0.0)

    def place(self, x: float, y: float, heading: float, phase: float,
              stand: float = 0.0, sit: float = 0.0) -> tuple[float, float]:
        """Pose the body with the pelvis over route point (x, y) at walk ``phase`` (cycles).

        ``stand`` > 0 blends both legs towards the standing leg's bend (without its sideways
        lean), so a person who stopped stands on both feet. ``sit`` > 0 blends on towards the
        seated pose: legs at 90 deg, pelvis lowered by ``sit_drop_m``, upright.

        Returns the ground point under the pelvis (the truth), which includes the mocap's
        lateral sway.
        """
        p = self.p
        pose = self.cycle.pose(phase, self.body_scale)
        joints = dict(pose.joints)
        if stand > 0.0:
            frac = phase % 1.0
            nearest = min(self.feet_together, key=lambda m: abs((frac - m + 0.5) % 1.0 - 0.5))
            swing, stance = self._swing[nearest]
            for a, b in zip(swing, stance, strict=True):
                upright = _flexion(joints[b])
                joints[a] = _blend(joints[a], upright, stand)
                joints[b] = _blend(joints[b], upright, stand)
        root_z, root_q = pose.root_height_m, pose.root_xyzw
        if sit > 0.0:
            for joint, seated in SEATED.items():
                joints[joint] = _blend(joints[joint], seated, sit)
            root_z -= sit * self.sit_drop_m
            root_q = _blend(root_q, (0.0, 0.0, 0.0, 1.0), sit)  # type: ignore[assignment]
        for joint, values in joints.items():
            p.resetJointStateMultiDof(self.body, joint, values, physicsClientId=self.cid)
        c, s = math.cos(heading), math.sin(heading)
        # the motion's lateral axis (z, Y-up) becomes -y after the +90 deg turn about x
        gx, gy = x + s * pose.root_lateral_m, y - c * pose.root_lateral_m
        yaw_q = p.getQuaternionFromEuler((0.0, 0.0, heading))
        _, q = p.multiplyTransforms((0, 0, 0), yaw_q, (0, 0, 0), self._upright)
        _, q = p.multiplyTransforms((0, 0, 0), q, (0, 0, 0), root_q)
        p.resetBasePositionAndOrientation(self.body, (gx, gy, root_z), q,
                                          physicsClientId=self.cid)
        if self.skirt is not None:
            p.resetBasePositionAndOrientation(self.skirt, (gx, gy, 0.0), yaw_q,
                                              physicsClientId=self.cid)
        return gx, gy

    def gait(self, walk: Walk, t_s: float) -> tuple[float, float]:
        """This body's (phase, stand) at ``t_s`` (its own stride and standing phases)."""
        return walk.gait_at(t_s, self.stride_m, self.feet_together)

    def pose_at(self, walk: Walk, t_s: float) -> tuple[float, float, float]:
        """Place the body as ``walk`` has it at ``t_s`` (walking, turning, seated); returns the
        truth: the ground point under the pelvis and the heading."""
        x, y, h = walk.pose(t_s)
        sit = walk.posing_at(t_s)[1] if walk.posings else 0.0
        gx, gy = self.place(x, y, h, *self.gait(walk, t_s), sit=sit)
        return gx, gy, h

    def hide(self) -> None:
        for body in (self.body, self.skirt):
            if body is not None:
                self.p.resetBasePositionAndOrientation(body, HIDDEN_XYZ, (0, 0, 0, 1),
                                                       physicsClientId=self.cid)
