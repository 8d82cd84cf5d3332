"""The PyBullet scene: a DIRECT-mode client with the static world (walls, doors, furniture).

Everything here is kinematic: bodies are placed with resetBasePositionAndOrientation and the
simulation is never stepped, because the sensors only need geometry (rayTestBatch for the laser,
replay.sim.render for the camera). pybullet is imported here and in the modules that use this
one, never by ``import replay``.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Iterator, Sequence
from typing import Any

from replay.sim.scenario import (
    RGBA,
    XY,
    Door,
    Furniture,
    FurnitureKind,
    Wall,
    World,
)

#: Collision groups. Rays test STATIC | PEOPLE; legs hidden under a skirt move to COVERED.
GROUP_PEOPLE, GROUP_STATIC, GROUP_COVERED = 1, 2, 4
RAY_MASK = GROUP_PEOPLE | GROUP_STATIC

WALL_RGBA_ALT: RGBA = (0.74, 0.77, 0.82, 1.0)
CEILING_RGBA: RGBA = (0.93, 0.93, 0.9, 1.0)

#: Box faces as (normal axis, sign): +x, -x, +y, -y, -z, +z (indices 0..5).
BOX_FACES = (0, 1, 2, 3, 4, 5)
_FACE_AXES = ((0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0), (2, -1.0), (2, 1.0))
#: Visual meshes are cut into tiles at most this big: the TinyRenderer's cost grows with each
#: triangle's screen bounding box, so long thin triangles of a corridor wall cost several
#: screens' worth of pixels; 2 m tiles made a corridor view about 3x cheaper.
TILE_M = 2.0


def tiled_box(half: tuple[float, float, float], faces: tuple[int, ...] = BOX_FACES,
              tile_m: float = TILE_M) -> tuple[list[list[float]], list[int], list[list[float]]]:
    """Vertices, triangle indices and normals of a box's faces as outward, one-sided tiles."""
    verts: list[list[float]] = []
    normals: list[list[float]] = []
    idx: list[int] = []
    for face in faces:
        axis, sign = _FACE_AXES[face]
        a, b = (axis + 1) % 3, (axis + 2) % 3  # a x b = +axis
        if sign < 0:
            a, b = b, a  # keep (a x b) along the outward normal
        na = max(1, math.ceil(2 * half[a] / tile_m))
        nb = max(1, math.ceil(2 * half[b] / tile_m))
        normal = [0.0, 0.0, 0.0]
        normal[axis] = sign
        for i in range(na):
            for j in range(nb):
                base = len(verts)
                for di, dj in ((0, 0), (1, 0), (1, 1), (0, 1)):
                    v = [0.0, 0.0, 0.0]
                    v[axis] = sign * half[axis]
                    v[a] = -half[a] + 2 * half[a] * (i + di) / na
                    v[b] = -half[b] + 2 * half[b] * (j + dj) / nb
                    verts.append(v)
                    normals.append(normal)
                idx += [base, base + 1, base + 2, base, base + 2, base + 3]
    return verts, idx, normals


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """Silence the C-level stdout/stderr chatter of pybullet (build banner, URDF warnings)."""
    saved = [os.dup(1), os.dup(2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


def import_pybullet() -> Any:
    with quiet():
        import pybullet

    return pybullet


Rect = tuple[XY, XY]


def _extent(world: World, margin_m: float, extra: Sequence[XY] = ()) -> Rect:
    """The floor rectangle for a world without preset: its walls, furniture and ``extra``
    points (the routes) plus a margin."""
    pts = [w.start for w in world.walls] + [w.end for w in world.walls] + list(extra)
    pts += [d.xy for d in world.doors] + [f.xy for f in world.furniture] + [(0.0, 0.0)]
    xs, ys = [q[0] for q in pts], [q[1] for q in pts]
    return (min(xs) - margin_m, min(ys) - margin_m), (max(xs) + margin_m, max(ys) + margin_m)


def fig1e_world(
    world: World,
) -> tuple[tuple[Wall, ...], tuple[Door, ...], tuple[Furniture, ...], tuple[Rect, ...]]:
    """The built-in world after the paper's Fig. 1e.

    A corridor 2.2 m wide along +x (inner faces at y = +-1.1, from x = -4 to 30) with a 1.2 m door
    in its left wall at x = 22 into a 12 m x 8 m laboratory, which holds a table with chairs and
    two cabinets away from the route. Two closed office doors along the corridor give the camera
    something to see.
    """
    if world.preset != "fig1e":
        return (), (), (), ()
    alt = WALL_RGBA_ALT
    walls = (
        Wall((-4.0, -1.15), (30.0, -1.15), rgba=alt, height_m=2.5),
        Wall((-4.0, 1.15), (21.4, 1.15), height_m=2.5),
        Wall((22.6, 1.15), (30.0, 1.15), height_m=2.5),
        Wall((-4.0, -1.2), (-4.0, 1.2), height_m=2.5),
        Wall((30.0, -1.2), (30.0, 9.25), rgba=alt, height_m=2.5),
        Wall((18.0, 1.2), (18.0, 9.25), rgba=alt, height_m=2.5),
        Wall((18.0, 9.2), (30.0, 9.2), height_m=2.5),
        # closed office doors: panels 1 cm proud of the walls
        Wall((5.5, -1.095), (6.4, -1.095), thickness_m=0.02, rgba=(0.45, 0.3, 0.18, 1.0)),
        Wall((13.0, 1.095), (13.9, 1.095), thickness_m=0.02, rgba=(0.45, 0.3, 0.18, 1.0)),
    )
    doors = (Door((22.0, 1.15), yaw_deg=0.0, width_m=1.2),)
    furniture = (
        Furniture(FurnitureKind.TABLE, (20.2, 6.0), yaw_deg=90.0),
        Furniture(FurnitureKind.CHAIR, (20.2, 4.8), yaw_deg=90.0),
        Furniture(FurnitureKind.CHAIR, (19.2, 6.2), yaw_deg=0.0),
        Furniture(FurnitureKind.BOX, (29.6, 5.5), size_m=(0.6, 1.2, 1.4),
                  rgba=(0.6, 0.62, 0.65, 1.0)),
        Furniture(FurnitureKind.BOX, (25.0, 8.9), size_m=(1.6, 0.5, 0.9),
                  rgba=(0.35, 0.25, 0.2, 1.0)),
    )
    rooms = (((-4.0, -1.2), (30.0, 1.2)), ((18.0, 1.1), (30.0, 9.2)))
    return walls, doors, furniture, rooms


class SimWorld:
    """A pybullet DIRECT client holding the static scene."""

    def __init__(self, world: World, *, routes: Sequence[XY] = (),
                 renderer: str = "tiny") -> None:
        from replay.sim.render import RenderBackend

        self.p = import_pybullet()
        with quiet():
            self.cid = self.p.connect(self.p.DIRECT)
            self.render = RenderBackend.attach(renderer, self.p, self.cid)
            import pybullet_data

            self.p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=self.cid)
        self.bodies: list[int] = []
        walls, doors, furniture, rooms = fig1e_world(world)
        for wall in (*walls, *world.walls):
            self.wall(wall)
        for door in (*doors, *world.doors):
            self.door(door)
        for item in (*furniture, *world.furniture):
            self.furniture(item)
        for lo, hi in rooms or (_extent(world, margin_m=3.0, extra=routes),):
            self.floor_and_ceiling(lo, hi, world.floor_rgba, ceiling=bool(rooms))

    def close(self) -> None:
        self.render.close()
        with contextlib.suppress(Exception):
            self.p.disconnect(physicsClientId=self.cid)

    # ---------------------------------------------------------------- primitives
    def box(self, half: tuple[float, float, float], pos: tuple[float, float, float],
            yaw: float, rgba: RGBA, *, collide: bool = True,
            faces: tuple[int, ...] = BOX_FACES) -> int:
        """A static box: a box collision shape and a tiled, one-sided visual mesh."""
        p = self.p
        col = (p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=self.cid)
               if collide else -1)
        verts, idx, normals = tiled_box(half, faces)
        body = self.render.mesh_body(verts, idx, normals, rgba, pos,
                                     p.getQuaternionFromEuler((0, 0, yaw)), collision=col)
        self.bodies.append(body)
        return body

    def cylinder(self, radius: float, height: float, xy: XY, rgba: RGBA, z0: float = 0.0) -> int:
        p = self.p
        col = p.createCollisionShape(p.GEOM_CYLINDER, radius=radius, height=height,
                                     physicsClientId=self.cid)
        vis = p.createVisualShape(p.GEOM_CYLINDER, radius=radius, length=height, rgbaColor=rgba,
                                  physicsClientId=self.cid)
        body = int(p.createMultiBody(0, col, vis, (xy[0], xy[1], z0 + height / 2),
                                     physicsClientId=self.cid))
        self.bodies.append(body)
        return body

    def floor_and_ceiling(self, lo: XY, hi: XY, rgba: RGBA, *, ceiling: bool) -> None:
        """Floor (and a ceiling at 2.5 m) over one room only: the TinyRenderer pays for every
        pixel a surface covers, hidden or not, so one floor under everything costs twice."""
        half = ((hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2, 0.01)
        centre = ((hi[0] + lo[0]) / 2, (hi[1] + lo[1]) / 2)
        self.box(half, (*centre, -0.01), 0.0, rgba, collide=False, faces=(5,))
        if ceiling:
            self.box(half, (*centre, 2.51), 0.0, CEILING_RGBA, collide=False, faces=(4,))

    def wall(self, w: Wall) -> None:
        (x0, y0), (x1, y1) = w.start, w.end
        length = math.hypot(x1 - x0, y1 - y0)
        self.box((length / 2, w.thickness_m / 2, w.height_m / 2),
                 ((x0 + x1) / 2, (y0 + y1) / 2, w.height_m / 2),
                 math.atan2(y1 - y0, x1 - x0), w.rgba)

    def door(self, d: Door) -> None:
        """Two jambs (and optional wall either side) around the opening; a lintel above."""
        yaw = math.radians(d.yaw_deg)
        c, s = math.cos(yaw), math.sin(yaw)
        half_open = d.width_m / 2
        for side in (-1.0, 1.0):
            off = side * (half_open + d.jamb_m / 2)
            self.box((d.jamb_m / 2, 0.08, d.height_m / 2),
                     (d.xy[0] + c * off, d.xy[1] + s * off, d.height_m / 2), yaw, d.rgba)
            if d.wall_m > 0:
                a = side * (half_open + d.jamb_m)
                b = side * (half_open + d.jamb_m + d.wall_m)
                self.wall(Wall((d.xy[0] + c * a, d.xy[1] + s * a),
                               (d.xy[0] + c * b, d.xy[1] + s * b), height_m=2.5))
        self.box((half_open + d.jamb_m, 0.08, 0.1), (d.xy[0], d.xy[1], d.height_m + 0.1), yaw,
                 d.rgba, collide=False)

    def furniture(self, f: Furniture) -> None:
        p = self.p
        yaw = math.radians(f.yaw_deg)
        if f.kind in (FurnitureKind.TABLE, FurnitureKind.TABLE_SQUARE):
            urdf = f"{f.kind.value}/{f.kind.value}.urdf"
            with quiet():
                body = int(p.loadURDF(urdf, (f.xy[0], f.xy[1], 0.0),
                                      p.getQuaternionFromEuler((0, 0, yaw)), useFixedBase=True,
                                      globalScaling=f.scale, physicsClientId=self.cid))
            if f.rgba is not None:
                for link in range(-1, p.getNumJoints(body, physicsClientId=self.cid)):
                    p.changeVisualShape(body, link, rgbaColor=f.rgba, physicsClientId=self.cid)
            self.bodies.append(body)
        elif f.kind is FurnitureKind.PILLAR:
            self.cylinder(f.radius_m, f.height_m, f.xy, f.rgba or (0.7, 0.7, 0.7, 1.0))
        elif f.kind is FurnitureKind.BOX:
            sx, sy, sz = f.size_m
            self.box((sx / 2, sy / 2, sz / 2), (f.xy[0], f.xy[1], sz / 2), yaw,
                     f.rgba or (0.5, 0.45, 0.4, 1.0))
        else:
            self.chair(f, yaw)

    def chair(self, f: Furniture, yaw: float) -> None:
        """Four 2.5 cm legs on a 0.4 m square, a seat at 0.45 m and a back."""
        k = f.scale
        rgba = f.rgba or (0.25, 0.28, 0.32, 1.0)
        c, s = math.cos(yaw), math.sin(yaw)
        for dx, dy in ((-1, -1), (-1, 1), (1, -1), (1, 1)):
            lx, ly = 0.19 * k * dx, 0.19 * k * dy
            self.cylinder(0.0125 * k, 0.44 * k, (f.xy[0] + c * lx - s * ly,
                                                 f.xy[1] + s * lx + c * ly), rgba)
        self.box((0.22 * k, 0.22 * k, 0.02 * k), (f.xy[0], f.xy[1], 0.46 * k), yaw, rgba)
        bx, by = -0.21 * k, 0.0
        self.box((0.015 * k, 0.22 * k, 0.2 * k),
                 (f.xy[0] + c * bx - s * by, f.xy[1] + s * bx + c * by, 0.7 * k), yaw, rgba)
