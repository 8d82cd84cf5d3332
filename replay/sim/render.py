"""Camera renderers for the simulator: replay's ``gl``, PyBullet's EGL plugin, its TinyRenderer.

All three draw the same scene (the same bodies, colours and pinhole) into the same 640x480 BGR
image, written as the same JPEG at the same quality. Measured here (``benchmarks/sim.py``, one
llvmpipe core), a frame costs about 100 ms with the TinyRenderer, 35-40 ms with the EGL plugin
(13 ms of it fixed per-pixel readback and copying inside PyBullet), and 7 ms with ``gl``
(replay.sim.glscene: the client's shapes drawn with moderngl on EGL, colour read back only).
``auto`` takes the first that works of gl, egl, tiny; the one used is named in the recording.

Facts about the EGL plugin (pybullet 3.2, Mesa 22), checked here:
Facts about the EGL plugin (pybullet 3.2, Mesa 22), checked here:

- It must be loaded right after ``connect``: bodies created before it are not drawn.
- Visual meshes given as in-memory vertices (``createVisualShape(GEOM_MESH, vertices=...)``)
  crash it (a segfault while "extracting mesh"); the same meshes written as Wavefront OBJ files
  and loaded with ``fileName`` work. :meth:`RenderBackend.mesh_body` does that for EGL.
- Every plain render also draws a 4096x4096 shadow map, whatever ``shadow`` says: about 20 ms of
  a 16-bit clear per frame on llvmpipe. The projective-texture mode (the camera's own view and
  projection as the projector) skips that pass and draws the same colours.
- Where EGL or its Mesa driver is missing, loading the plugin may end the process. So
  :func:`egl_available` asks a child process once (per process tree: the answer is kept in the
  environment, which spawned workers inherit).
- The plugin is unloaded before the client disconnects.

Install (Debian/Ubuntu): ``apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri``, and
``pip install moderngl`` (in the ``sim`` extra) for ``gl``. Without them, ``auto`` falls back to
the TinyRenderer.
"""

from __future__ import annotations

import contextlib
import enum
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from replay.errors import ScenarioError

#: Environment variable caching the EGL probe ("1" works, "0" does not) for child processes.
EGL_PROBE_ENV = "REPLAY_EGL_OK"
GL_PROBE_ENV = "REPLAY_GL_OK"
PROBE_TIMEOUT_S = 60.0
#: TinyRenderer lighting, also ``gl``'s (EGL uses the plugin's own light; the test keeps them
#: comparable).
TINY_LIGHT = {"lightDirection": (0.4, -0.3, 1.0), "lightAmbientCoeff": 0.55,
              "lightDiffuseCoeff": 0.5, "lightSpecularCoeff": 0.02}


class Renderer(enum.StrEnum):
    """Which renderer draws the camera: ``auto`` picks ``gl`` (replay.sim.glscene) where it
    works, else PyBullet's EGL plugin, else its TinyRenderer."""

    AUTO = "auto"
    GL = "gl"
    EGL = "egl"
    TINY = "tiny"


def _egl_plugin_file() -> str | None:
    import importlib.util

    spec = importlib.util.find_spec("eglRenderer")
    return spec.origin if spec is not None else None


def _probe(which: str = "egl") -> None:
    """Child-process body of :func:`egl_available` and :func:`gl_available`: set the renderer
    up on a fresh client and draw one small frame of one triangle."""
    from replay.sim.world import import_pybullet

    p = import_pybullet()
    cid = p.connect(p.DIRECT)
    backend = RenderBackend.attach(Renderer(which), p, cid)
    backend.mesh_body([[-1, -1, 0], [1, -1, 0], [0, 1, 0]], [0, 1, 2], None, (1, 0, 0, 1),
                      (0, 0, 1))
    view = p.computeViewMatrix((0, 0, 3), (0, 0, 0), (0, 1, 0))
    proj = p.computeProjectionMatrixFOV(60, 1.0, 0.05, 10)
    img = backend.image(8, 8, view, proj)
    backend.close()
    p.disconnect(physicsClientId=cid)
    red = img.shape == (8, 8, 3) and int(img[4, 4, 2]) > 100 and int(img[4, 4, 0]) < 100
    print(f"{which}-ok" if red else f"{which}-blank")


def _available(which: Renderer, env_name: str, present: bool, refresh: bool) -> bool:
    """Whether ``which`` sets up and draws here, asked once in a child process (loading an EGL
    driver that is missing may end the process); the answer is kept in ``env_name``."""
    cached = os.environ.get(env_name)
    if cached in ("0", "1") and not refresh:
        return cached == "1"
    ok = False
    if present:
        env = dict(os.environ)
        env.setdefault("LP_NUM_THREADS", "1")
        try:
            done = subprocess.run(
                [sys.executable, "-c",
                 f"from replay.sim.render import _probe; _probe({which.value!r})"],
                capture_output=True, text=True, timeout=PROBE_TIMEOUT_S, env=env,
                cwd=os.getcwd())
            ok = done.returncode == 0 and f"{which.value}-ok" in done.stdout
        except (OSError, subprocess.SubprocessError):
            ok = False
    os.environ[env_name] = "1" if ok else "0"
    return ok


def egl_available(*, refresh: bool = False) -> bool:
    """Whether PyBullet's EGL plugin loads and draws here."""
    return _available(Renderer.EGL, EGL_PROBE_ENV, _egl_plugin_file() is not None, refresh)


def gl_available(*, refresh: bool = False) -> bool:
    """Whether moderngl gets an EGL context here and draws (the ``gl`` renderer)."""
    import importlib.util

    present = importlib.util.find_spec("moderngl") is not None
    return _available(Renderer.GL, GL_PROBE_ENV, present, refresh)


def resolve(renderer: Renderer | str) -> Renderer:
    """``auto`` -> ``gl``, else ``egl``, else ``tiny``, whichever works first; ``gl`` or
    ``egl`` where it does not work is an error."""
    try:
        which = Renderer(renderer)
    except ValueError:
        raise ScenarioError(f"renderer {renderer!r} is not one of "
                            f"{', '.join(r.value for r in Renderer)}") from None
    if which is Renderer.AUTO:
        if gl_available():
            return Renderer.GL
        return Renderer.EGL if egl_available() else Renderer.TINY
    if which is Renderer.GL and not gl_available():
        raise ScenarioError("renderer gl: moderngl with an EGL context does not work here "
                            "(pip install moderngl; apt-get install libegl1 libegl-mesa0 "
                            "libgl1-mesa-dri; or use --renderer tiny)")
    if which is Renderer.EGL and not egl_available():
        raise ScenarioError("renderer egl: PyBullet's EGL plugin does not work here (install "
                            "libegl1 libegl-mesa0 libgl1-mesa-dri, or use --renderer tiny)")
    return which


class RenderBackend:
    """The renderer bound to one PyBullet client: meshes it can draw, and camera images."""

    def __init__(self, renderer: Renderer, p: Any, cid: int, plugin: int | None) -> None:
        self.renderer = renderer
        self.p, self.cid, self.plugin = p, cid, plugin
        self._mesh_dir: Path | None = None
        self._meshes = 0
        self.scene: Any = None
        if renderer is Renderer.GL:
            from replay.sim.glscene import GLScene

            self.scene = GLScene(p, cid, TINY_LIGHT)

    @staticmethod
    def attach(renderer: Renderer | str, p: Any, cid: int) -> RenderBackend:
        """Set up ``renderer`` (``gl``, ``egl`` or ``tiny``, already resolved) on a fresh
        client."""
        which = Renderer(renderer)
        if which is Renderer.AUTO:
            raise ValueError("resolve() the renderer before attaching it")
        plugin = None
        if which is Renderer.EGL:
            path = _egl_plugin_file()
            if path is None:
                raise ScenarioError("renderer egl: pybullet has no eglRenderer plugin")
            plugin = int(p.loadPlugin(path, "_eglRendererPlugin", physicsClientId=cid))
            if plugin < 0:
                raise ScenarioError("renderer egl: PyBullet could not load its EGL plugin")
        return RenderBackend(which, p, cid, plugin)

    def mesh_body(self, vertices: Sequence[Sequence[float]], indices: Sequence[int],
                  normals: Sequence[Sequence[float]] | None, rgba: Sequence[float],
                  pos: Sequence[float], orn: Sequence[float] = (0.0, 0.0, 0.0, 1.0), *,
                  collision: int = -1, mass: float = 0.0) -> int:
        """A body drawn as one triangle mesh: an OBJ file under EGL, in memory for the
        TinyRenderer, and kept by the ``gl`` scene itself (PyBullet then holds no visual)."""
        p = self.p
        if self.scene is not None:
            body = int(p.createMultiBody(mass, collision, -1, pos, orn, physicsClientId=self.cid))
            self.scene.add_mesh(body, vertices, indices, normals, rgba)
            return body
        if self.renderer is Renderer.TINY:
            kw: dict[str, Any] = {"normals": normals} if normals is not None else {}
            vis = int(p.createVisualShape(p.GEOM_MESH, vertices=vertices, indices=indices,
                                          rgbaColor=rgba, physicsClientId=self.cid, **kw))
        else:
            if self._mesh_dir is None:
                self._mesh_dir = Path(tempfile.mkdtemp(prefix="replay-sim-meshes-"))
            self._meshes += 1
            path = self._mesh_dir / f"mesh{self._meshes}.obj"
            path.write_text(obj_text(vertices, indices, normals))
            vis = int(p.createVisualShape(p.GEOM_MESH, fileName=str(path), rgbaColor=rgba,
                                          physicsClientId=self.cid))
        return int(p.createMultiBody(mass, collision, vis, pos, orn, physicsClientId=self.cid))

    def moving(self, body: int) -> None:
        """Say that ``body`` moves during the run (the ``gl`` scene redraws it each frame)."""
        if self.scene is not None:
            self.scene.moving.add(body)

    def image(self, width: int, height: int, view: Sequence[float],
              projection: Sequence[float]) -> np.ndarray:
        """A BGR uint8 image (``height`` x ``width`` x 3) of the scene."""
        p = self.p
        if self.scene is not None:
            return np.asarray(self.scene.image(width, height, view, projection))
        if self.renderer is Renderer.EGL:
            out: Any = p.getCameraImage(
                width, height, view, projection, renderer=p.ER_BULLET_HARDWARE_OPENGL,
                flags=p.ER_NO_SEGMENTATION_MASK | p.ER_USE_PROJECTIVE_TEXTURE,
                projectiveTextureView=view, projectiveTextureProj=projection,
                physicsClientId=self.cid)
        else:
            out = p.getCameraImage(width, height, view, projection,
                                   renderer=p.ER_TINY_RENDERER, shadow=0,
                                   flags=p.ER_NO_SEGMENTATION_MASK, physicsClientId=self.cid,
                                   **TINY_LIGHT)
        import cv2

        rgba = np.asarray(out[2], dtype=np.uint8).reshape(height, width, 4)
        return np.asarray(cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGR))  # 10x a numpy channel flip

    def close(self) -> None:
        """Release the GL context, unload the plugin (before the client disconnects), and
        remove the mesh files."""
        if self.scene is not None:
            self.scene.close()
            self.scene = None
        if self.plugin is not None:
            from replay.sim.world import quiet

            with contextlib.suppress(Exception), quiet():  # it says goodbye on stdout
                self.p.unloadPlugin(self.plugin, physicsClientId=self.cid)
            self.plugin = None
        if self._mesh_dir is not None:
            shutil.rmtree(self._mesh_dir, ignore_errors=True)
            self._mesh_dir = None


def obj_text(vertices: Sequence[Sequence[float]], indices: Sequence[int],
             normals: Sequence[Sequence[float]] | None) -> str:
    """A Wavefront OBJ of one triangle mesh (1-based indices; per-vertex normals if given)."""
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    if normals is not None:
        lines += [f"vn {x:.6f} {y:.6f} {z:.6f}" for x, y, z in normals]
    for k in range(0, len(indices) - 2, 3):
        a, b, c = (int(i) + 1 for i in indices[k:k + 3])
        lines.append(f"f {a}//{a} {b}//{b} {c}//{c}" if normals is not None
                     else f"f {a} {b} {c}")
    return "\n".join(lines) + "\n"
