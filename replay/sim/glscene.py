"""The ``gl`` camera renderer: the PyBullet scene drawn with OpenGL (moderngl) on EGL.

PyBullet's own renderers cost 35 ms (EGL plugin) to 90 ms (TinyRenderer) a 640x480 frame on one
llvmpipe core, and about 13 ms of the plugin's share is fixed per-pixel work outside drawing
(reading back colour, depth and segmentation, converting and copying them twice). This renderer
reads the same bodies, shapes, colours and poses from the PyBullet client and draws them itself:

- static bodies (walls, floors, furniture) go into one vertex buffer once, in world coordinates;
- moving bodies (people, skirts) are one buffer rewritten per frame from their link poses;
- lighting is TinyRenderer's (ambient + diffuse of one directional light, ``TINY_LIGHT``),
  evaluated per vertex, so the fragment shader only writes a colour; back faces are culled;
- only the colour is read back, already top-down and in BGR order (the projection flips y and
  the shader swaps the channels), so a frame costs a few milliseconds: about 3.5 ms of
  llvmpipe filling 640x480 pixels, 0.6 ms of geometry, 0.8 ms moving the people's vertices,
  0.2 ms reading back.

Shapes: boxes, spheres, capsules and cylinders are tessellated here; meshes come from their
Wavefront OBJ file (a textured mesh is drawn in its texture's mean colour times its RGBA), or
from the vertices the simulator registered (:meth:`GLScene.add_mesh`). A visual frame is taken
relative to its link's URDF frame (``getLinkState`` [4:6]; the base's from its inertial frame).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from replay.errors import ScenarioError

#: Background where no surface is hit: TinyRenderer's clear colour (RGB, 0..1).
CLEAR_RGB = (1.0, 1.0, 1.0)
SEGMENTS = 16  # around spheres, capsules and cylinders
RINGS = 8  # pole to pole on a sphere (half on each capsule cap)

VERTEX_SHADER = """
#version 330
uniform mat4 view_proj;
uniform vec3 light_dir;
uniform float ambient;
uniform float diffuse;
in vec3 in_pos;
in vec3 in_normal;
in vec3 in_rgb;
out vec3 v_bgr;
void main() {
    float lit = ambient + diffuse * max(dot(normalize(in_normal), light_dir), 0.0);
    v_bgr = min(in_rgb * lit, vec3(1.0)).bgr;
    gl_Position = view_proj * vec4(in_pos, 1.0);
}
"""
FRAGMENT_SHADER = """
#version 330
in vec3 v_bgr;
out vec4 f_color;
void main() { f_color = vec4(v_bgr, 1.0); }
"""


def quat_matrices(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) of quaternions (N, 4) given as (x, y, z, w)."""
    x, y, z, w = (q[:, k] for k in range(4))
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=1),
    ], axis=1)


@dataclass(frozen=True, eq=False)
class Mesh:
    """An indexed triangle mesh: positions (V, 3), normals (V, 3) and triangles (T, 3),
    counter-clockwise seen from the side the normals point to."""

    pos: np.ndarray
    normal: np.ndarray
    tri: np.ndarray

    def moved(self, rotation: np.ndarray, translation: np.ndarray) -> Mesh:
        return Mesh(self.pos @ rotation.T + translation, self.normal @ rotation.T, self.tri)

    @staticmethod
    def join(meshes: Sequence[Mesh]) -> Mesh:
        starts = np.cumsum([0] + [len(m.pos) for m in meshes[:-1]])
        return Mesh(np.concatenate([m.pos for m in meshes]),
                    np.concatenate([m.normal for m in meshes]),
                    np.concatenate([m.tri + k for m, k in zip(meshes, starts, strict=True)]))


def _unit(v: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.asarray(v / np.where(length > 0, length, 1.0))


def triangles(vertices: np.ndarray, indices: Sequence[int] | np.ndarray,
              normals: np.ndarray | None = None) -> Mesh:
    """The mesh of ``vertices`` and triangle ``indices``. A triangle whose winding disagrees
    with the normals is turned round (so back-face culling keeps the side they show).

    Without normals, a vertex's normal is the mean of its triangles' faces (counting a triangle
    given in both windings once), turned to each triangle's own side: smooth shading, as
    PyBullet's renderers draw such meshes."""
    idx = np.asarray(indices, dtype=np.int64).reshape(-1, 3)
    v = np.asarray(vertices, dtype=np.float64)
    face = np.cross(v[idx[:, 1]] - v[idx[:, 0]], v[idx[:, 2]] - v[idx[:, 0]])
    if normals is not None:
        n = np.asarray(normals, dtype=np.float64)
        flip = np.einsum("ij,ij->i", face, n[idx].sum(axis=1)) < 0
        idx[flip] = idx[flip][:, ::-1]
        return Mesh(v, n, idx.astype(np.int32))
    _, first = np.unique(np.sort(idx, axis=1), axis=0, return_index=True)
    smooth = np.zeros_like(v)
    for k in range(3):
        np.add.at(smooth, idx[first, k], _unit(face[first]))
    corners = _unit(smooth)[idx]  # (T, 3, 3)
    sign = np.where(np.einsum("tkj,tj->tk", corners, face) < 0, -1.0, 1.0)
    return Mesh(v[idx].reshape(-1, 3), (corners * sign[:, :, None]).reshape(-1, 3),
                np.arange(3 * len(idx), dtype=np.int32).reshape(-1, 3))


def box_mesh(extents: Sequence[float]) -> Mesh:
    hx, hy, hz = (float(e) / 2 for e in extents)
    verts: list[list[float]] = []
    normals: list[list[float]] = []
    idx: list[int] = []
    for axis in range(3):
        for sign in (1.0, -1.0):
            a, b = (axis + 1) % 3, (axis + 2) % 3
            half = (hx, hy, hz)
            n = [0.0, 0.0, 0.0]
            n[axis] = sign
            base = len(verts)
            for da, db in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = [0.0, 0.0, 0.0]
                p[axis], p[a], p[b] = sign * half[axis], da * half[a], db * half[b]
                verts.append(p)
                normals.append(n)
            idx += [base, base + 1, base + 2, base, base + 2, base + 3]
    return triangles(np.array(verts), idx, np.array(normals))


def _lathe(profile: Sequence[tuple[float, float, float, float]]) -> Mesh:
    """A surface of revolution about z from (radius, z, normal_r, normal_z) rows, top first."""
    ang = np.linspace(0.0, 2 * math.pi, SEGMENTS + 1)
    c, s = np.cos(ang), np.sin(ang)
    verts, normals, idx = [], [], []
    for r, z, nr, nz in profile:
        for k in range(SEGMENTS + 1):
            verts.append((r * c[k], r * s[k], z))
            normals.append((nr * c[k], nr * s[k], nz))
    row = SEGMENTS + 1
    for i in range(len(profile) - 1):
        for k in range(SEGMENTS):
            a, b = i * row + k, i * row + k + 1
            idx += [a, a + row, b, b, a + row, b + row]
    return triangles(np.array(verts), idx, np.array(normals))


def sphere_profile(radius: float, z0: float, lo: float, hi: float, rings: int
                   ) -> list[tuple[float, float, float, float]]:
    """Rows of a sphere of ``radius`` centred at z0 from polar angle ``lo`` to ``hi``."""
    out = []
    for k in range(rings + 1):
        t = lo + (hi - lo) * k / rings
        out.append((radius * math.sin(t), z0 + radius * math.cos(t), math.sin(t), math.cos(t)))
    return out


def sphere_mesh(radius: float) -> Mesh:
    return _lathe(sphere_profile(radius, 0.0, 0.0, math.pi, RINGS))


def capsule_mesh(length: float, radius: float) -> Mesh:
    top = sphere_profile(radius, length / 2, 0.0, math.pi / 2, RINGS // 2)
    bottom = sphere_profile(radius, -length / 2, math.pi / 2, math.pi, RINGS // 2)
    return _lathe(top + bottom)


def cylinder_mesh(length: float, radius: float) -> Mesh:
    h = length / 2
    return Mesh.join([_lathe([(radius, h, 1.0, 0.0), (radius, -h, 1.0, 0.0)]),
                      _lathe([(0.0, h, 0.0, 1.0), (radius, h, 0.0, 1.0)]),
                      _lathe([(radius, -h, 0.0, -1.0), (0.0, -h, 0.0, -1.0)])])


@cache
def obj_mesh(path: str) -> tuple[Mesh, tuple[float, float, float]]:
    """A Wavefront OBJ's triangles and its colour factor (the mean of its diffuse texture, or
    its material's Kd, else white)."""
    file = Path(path)
    try:
        text = file.read_text(errors="replace")
    except OSError as e:
        raise ScenarioError(f"{file}: cannot read the mesh ({e.strerror})") from None
    vs: list[list[float]] = []
    vns: list[list[float]] = []
    pos: list[list[float]] = []
    nrm: list[list[float] | None] = []
    mtl: str | None = None
    for line in text.splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            vs.append([float(u) for u in parts[1:4]])
        elif parts[0] == "vn":
            vns.append([float(u) for u in parts[1:4]])
        elif parts[0] == "mtllib" and len(parts) > 1:
            mtl = parts[1]
        elif parts[0] == "f":
            corners = []
            for ref in parts[1:]:
                fields = ref.split("/")
                vi = int(fields[0])
                ni = int(fields[2]) if len(fields) > 2 and fields[2] else 0
                corners.append((vs[vi - 1 if vi > 0 else vi],
                                vns[ni - 1 if ni > 0 else ni] if ni else None))
            for k in range(1, len(corners) - 1):
                for v, n in (corners[0], corners[k], corners[k + 1]):
                    pos.append(v)
                    nrm.append(n)
    if not pos:
        raise ScenarioError(f"{file}: no triangles in the mesh")
    count = len(pos)
    if any(n is None for n in nrm):
        mesh = triangles(np.array(pos), np.arange(count))
    else:
        mesh = triangles(np.array(pos), np.arange(count), np.array(nrm))
    return mesh, _material_rgb(file, mtl)


def _material_rgb(obj: Path, mtl: str | None) -> tuple[float, float, float]:
    if mtl is None or not (obj.parent / mtl).is_file():
        return (1.0, 1.0, 1.0)
    kd = (1.0, 1.0, 1.0)
    for line in (obj.parent / mtl).read_text(errors="replace").splitlines():
        parts = line.split()
        if len(parts) >= 4 and parts[0] == "Kd":
            kd = (float(parts[1]), float(parts[2]), float(parts[3]))
        elif len(parts) >= 2 and parts[0] == "map_Kd" and (obj.parent / parts[-1]).is_file():
            import cv2

            img = cv2.imread(str(obj.parent / parts[-1]), cv2.IMREAD_COLOR)
            if img is not None:
                b, g, r = (float(u) / 255 for u in img.reshape(-1, 3).mean(axis=0))
                return (r, g, b)
    return kd


def shape_mesh(p: Any, geom: int, dims: Sequence[float], file: bytes
               ) -> tuple[Mesh, tuple[float, float, float]]:
    """The mesh of one ``getVisualShapeData`` entry in its visual frame, and its colour
    factor."""
    white = (1.0, 1.0, 1.0)
    if geom == p.GEOM_BOX:
        return box_mesh(dims), white
    if geom == p.GEOM_SPHERE:
        return sphere_mesh(dims[0]), white
    if geom == p.GEOM_CAPSULE:
        return capsule_mesh(dims[0], dims[1]), white
    if geom == p.GEOM_CYLINDER:
        return cylinder_mesh(dims[0], dims[1]), white
    if geom == p.GEOM_MESH and file:
        mesh, rgb = obj_mesh(file.decode())
        scale = np.asarray(dims[:3], dtype=np.float64)
        return Mesh(mesh.pos * scale, _unit(mesh.normal / scale), mesh.tri), rgb
    raise ScenarioError(f"renderer gl: cannot draw PyBullet shape type {geom}")


@dataclass(eq=False)
class _Part:
    """One moving visual shape: its mesh in its link's frame, and where it goes in the buffer."""

    link: int
    mesh: Mesh
    start: int


def _frame(pos: Sequence[float], orn: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    return quat_matrices(np.array([orn], dtype=np.float64))[0], np.asarray(pos, np.float64)


class GLScene:
    """The bodies of one PyBullet client, drawn by OpenGL into a ``width`` x ``height`` BGR
    image. Built at the first frame, when the scene is complete."""

    def __init__(self, p: Any, cid: int, light: dict[str, Any]) -> None:
        import moderngl

        self.p, self.cid = p, cid
        create: Any = moderngl.create_context  # its stubs type ``backend`` wrongly
        self.ctx = create(standalone=True, backend="egl")
        self.prog: Any = self.ctx.program(vertex_shader=VERTEX_SHADER,
                                     fragment_shader=FRAGMENT_SHADER)
        d = np.asarray(light["lightDirection"], dtype=np.float64)
        self.prog["light_dir"].value = tuple(float(u) for u in d / np.linalg.norm(d))
        self.prog["ambient"].value = float(light["lightAmbientCoeff"])
        self.prog["diffuse"].value = float(light["lightDiffuseCoeff"])
        self.meshes: dict[int, tuple[Mesh, tuple[float, float, float]]] = {}
        self.moving: set[int] = set()
        self.built = False
        self.fbo: Any = None
        self.size = (0, 0)
        self.static_vao: Any = None
        self.dynamic: list[tuple[int, list[_Part]]] = []
        self.dyn_data = np.zeros((0, 9), dtype="f4")
        self.dyn_vbo: Any = None
        self.dyn_vao: Any = None

    def add_mesh(self, body: int, vertices: Sequence[Sequence[float]], indices: Sequence[int],
                 normals: Sequence[Sequence[float]] | None, rgba: Sequence[float]) -> None:
        """The visual mesh of ``body`` (its base frame), kept here rather than in PyBullet."""
        self.meshes[body] = (triangles(np.asarray(vertices), indices,
                                       None if normals is None else np.asarray(normals)),
                             (float(rgba[0]), float(rgba[1]), float(rgba[2])))

    def _base_frame(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        """The base's URDF frame: its inertial frame (what PyBullet reports) less the
        inertial offset."""
        p, cid = self.p, self.cid
        pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=cid)
        ipos, iorn = p.getDynamicsInfo(body, -1, physicsClientId=cid)[3:5]
        inv_pos, inv_orn = p.invertTransform(ipos, iorn)
        pos, orn = p.multiplyTransforms(pos, orn, inv_pos, inv_orn)
        return _frame(pos, orn)

    def _link_frames(self, body: int) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        p, cid = self.p, self.cid
        frames = {-1: self._base_frame(body)}
        n = p.getNumJoints(body, physicsClientId=cid)
        if n:
            states = p.getLinkStates(body, list(range(n)), computeForwardKinematics=True,
                                     physicsClientId=cid)
            pos = np.array([s[4] for s in states], dtype=np.float64)
            rot = quat_matrices(np.array([s[5] for s in states], dtype=np.float64))
            frames.update({k: (rot[k], pos[k]) for k in range(n)})
        return frames

    def _parts(self, body: int) -> list[tuple[int, Mesh, tuple[float, float, float]]]:
        """(link, mesh in the link's frame, RGB) of every visual shape of ``body``."""
        if body in self.meshes:
            mesh, rgb = self.meshes[body]
            return [(-1, mesh, rgb)]
        p, out = self.p, []
        for entry in p.getVisualShapeData(body, physicsClientId=self.cid):
            _, link, geom, dims, file, lpos, lorn, rgba = entry[:8]
            mesh, factor = shape_mesh(p, geom, dims, file)
            rot, pos = _frame(lpos, lorn)
            out.append((int(link), mesh.moved(rot, pos),
                        (rgba[0] * factor[0], rgba[1] * factor[1], rgba[2] * factor[2])))
        return out

    def _vao(self, mesh: Mesh, rgb: np.ndarray, dynamic: bool = False) -> tuple[Any, Any]:
        data = np.hstack([mesh.pos, mesh.normal, rgb]).astype("f4")
        vbo = self.ctx.buffer(data.tobytes(), dynamic=dynamic)
        ibo = self.ctx.buffer(mesh.tri.astype("i4").tobytes())
        vao = self.ctx.vertex_array(self.prog, [(vbo, "3f 3f 3f", "in_pos", "in_normal",
                                                 "in_rgb")], index_buffer=ibo,
                                    index_element_size=4)
        return vbo, vao

    def build(self) -> None:
        p, cid = self.p, self.cid
        still: list[Mesh] = []
        still_rgb: list[np.ndarray] = []
        moving_meshes: list[Mesh] = []
        moving_rgb: list[np.ndarray] = []
        start = 0
        for i in range(p.getNumBodies(physicsClientId=cid)):
            body = int(p.getBodyUniqueId(i, physicsClientId=cid))
            parts = self._parts(body)
            if body in self.moving:
                moving = []
                for link, mesh, rgb in parts:
                    moving.append(_Part(link, mesh, start))
                    start += len(mesh.pos)
                    moving_meshes.append(mesh)
                    moving_rgb.append(np.tile(rgb, (len(mesh.pos), 1)))
                self.dynamic.append((body, moving))
            elif parts:
                frames = self._link_frames(body)
                for link, mesh, rgb in parts:
                    still.append(mesh.moved(*frames[link]))
                    still_rgb.append(np.tile(rgb, (len(mesh.pos), 1)))
        if still:
            _, self.static_vao = self._vao(Mesh.join(still), np.concatenate(still_rgb))
        if moving_meshes:
            joined = Mesh.join(moving_meshes)
            self.dyn_data = np.hstack([joined.pos, joined.normal, np.concatenate(moving_rgb)]
                                      ).astype("f4")
            self.dyn_vbo, self.dyn_vao = self._vao(joined, self.dyn_data[:, 6:], dynamic=True)
        self.built = True

    def _update_moving(self) -> None:
        """Move the moving bodies' vertices and normals to their links' poses now."""
        if self.dyn_vbo is None:
            return
        data = self.dyn_data
        for body, parts in self.dynamic:
            frames = self._link_frames(body)
            for part in parts:
                rot, t = frames[part.link]
                end = part.start + len(part.mesh.pos)
                data[part.start:end, 0:3] = part.mesh.pos @ rot.T + t
                data[part.start:end, 3:6] = part.mesh.normal @ rot.T
        self.dyn_vbo.write(data.tobytes())

    def image(self, width: int, height: int, view: Sequence[float],
              projection: Sequence[float]) -> np.ndarray:
        """A BGR uint8 image of the scene (pybullet's column-major view and projection)."""
        import moderngl

        if not self.built:
            self.build()
        if self.size != (width, height):
            if self.fbo is not None:
                self.fbo.release()
            self.fbo = self.ctx.framebuffer(
                color_attachments=[self.ctx.renderbuffer((width, height), 4)],
                depth_attachment=self.ctx.depth_renderbuffer((width, height)))
            self.size = (width, height)
        self._update_moving()
        v = np.asarray(view, dtype=np.float64).reshape(4, 4).T
        proj = np.asarray(projection, dtype=np.float64).reshape(4, 4).T
        flip = np.diag([1.0, -1.0, 1.0, 1.0])  # row 0 of the image first, as PyBullet gives it
        self.prog["view_proj"].write((flip @ proj @ v).T.astype("f4").tobytes())
        self.fbo.use()
        self.ctx.enable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        self.ctx.front_face = "cw"  # the flip turns counter-clockwise faces round
        self.fbo.clear(*CLEAR_RGB[::-1], 1.0)
        for vao in (self.static_vao, self.dyn_vao):
            if vao is not None:
                vao.render(moderngl.TRIANGLES)
        import cv2

        # four bytes a pixel read back plainly; three cost llvmpipe a repacking pass (3x slower)
        bgra = np.frombuffer(self.fbo.read(components=4), dtype=np.uint8)
        return np.asarray(cv2.cvtColor(bgra.reshape(height, width, 4), cv2.COLOR_BGRA2BGR))

    def close(self) -> None:
        self.ctx.release()
