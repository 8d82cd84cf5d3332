"""The simulator's camera renderers: choosing one, OBJ meshes, and EGL vs TinyRenderer frames."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from replay.errors import ScenarioError
from replay.sim.render import (
    EGL_PROBE_ENV,
    GL_PROBE_ENV,
    Renderer,
    egl_available,
    gl_available,
    obj_text,
    resolve,
)

pytest.importorskip("pybullet")


def test_obj_text_is_one_based_with_normals() -> None:
    text = obj_text([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [0, 1, 2], [[0, 0, 1]] * 3)
    assert text.splitlines() == [
        "v 0.000000 0.000000 0.000000", "v 1.000000 0.000000 0.000000",
        "v 0.000000 1.000000 0.000000", "vn 0.000000 0.000000 1.000000",
        "vn 0.000000 0.000000 1.000000", "vn 0.000000 0.000000 1.000000", "f 1//1 2//2 3//3"]
    assert obj_text([[0, 0, 0]] * 4, [0, 1, 2, 2, 3, 0], None).splitlines()[-2:] == [
        "f 1 2 3", "f 3 4 1"]


def test_resolve_names_and_fallback(monkeypatch: pytest.MonkeyPatch) -> None:
    assert resolve("tiny") is Renderer.TINY
    with pytest.raises(ScenarioError, match="not one of auto, gl, egl, tiny"):
        resolve("opengl")
    monkeypatch.setenv(GL_PROBE_ENV, "0")  # the probes' cached answers: neither works here
    monkeypatch.setenv(EGL_PROBE_ENV, "0")
    assert resolve("auto") is Renderer.TINY
    with pytest.raises(ScenarioError, match="libegl1"):
        resolve("egl")
    with pytest.raises(ScenarioError, match="moderngl"):
        resolve("gl")
    monkeypatch.setenv(EGL_PROBE_ENV, "1")
    assert resolve("auto") is Renderer.EGL
    monkeypatch.setenv(GL_PROBE_ENV, "1")
    assert resolve("auto") is Renderer.GL
    assert resolve("egl") is Renderer.EGL


def test_simulate_names_the_renderer_in_the_bag(tmp_path: Path) -> None:
    from replay.sim.record import simulate
    from replay.sim.scenario import builtin_scenario

    sc = dataclasses.replace(builtin_scenario("paper"), name="tiny_run")
    result = simulate(sc, tmp_path, duration_s=0.2, renderer="tiny")
    assert result.renderer == "tiny"
    assert result.images == 3
    assert "replay.renderer: tiny" in (result.path / "metadata.yaml").read_text()


def _frame(renderer: str, t_s: float) -> np.ndarray:
    from replay.sim.record import Simulation
    from replay.sim.suites import suite

    sc = next(s for s in suite("paper", runs=1) if "skirt_v0.5" in s.name)
    with Simulation(sc, renderer=renderer) as sim:
        return sim.image(t_s)


def _hs_hist(bgr: np.ndarray) -> np.ndarray:
    import cv2

    hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
    h = cv2.calcHist([hsv], [0, 1], None, [30, 32], [0, 180, 0, 256])
    return np.asarray(h / h.sum(), dtype=np.float32)


def _edge_agreement(a: np.ndarray, b: np.ndarray, tol_px: int = 3) -> float:
    """Share of a's edge pixels that lie within ``tol_px`` of an edge of b."""
    import cv2

    ea = cv2.Canny(cv2.cvtColor(a, cv2.COLOR_BGR2GRAY), 30, 90) > 0
    eb = cv2.Canny(cv2.cvtColor(b, cv2.COLOR_BGR2GRAY), 30, 90) > 0
    near_b = cv2.dilate(eb.astype(np.uint8), np.ones((2 * tol_px + 1,) * 2, np.uint8)) > 0
    return float((ea & near_b).sum() / max(1, ea.sum()))


def _same_scene(tiny: np.ndarray, other: np.ndarray, t_s: float) -> None:
    import cv2

    assert tiny.shape == other.shape == (480, 640, 3)
    corr = cv2.compareHist(_hs_hist(tiny), _hs_hist(other), cv2.HISTCMP_CORREL)
    assert corr > 0.99, (t_s, corr)
    assert _edge_agreement(tiny, other) > 0.75, t_s
    assert _edge_agreement(other, tiny) > 0.75, t_s
    # the mean colour differs by the lighting only (EGL's own light is a little brighter)
    assert np.abs(tiny.mean(axis=(0, 1)) - other.mean(axis=(0, 1))).max() < 25


@pytest.mark.parametrize("renderer", ["egl", "gl"])
def test_frames_show_the_same_scene_as_the_tiny_renderer(renderer: str) -> None:
    if not {"egl": egl_available, "gl": gl_available}[renderer]():
        pytest.skip(f"renderer {renderer} does not work here (no libEGL / Mesa / moderngl)")
    frames = {t_s: (_frame("tiny", t_s), _frame(renderer, t_s)) for t_s in (2.0, 9.0)}
    for t_s, (tiny, other) in frames.items():  # the person close in front; then further away
        _same_scene(tiny, other, t_s)
    # the edge check tells scenes apart: two different moments agree far less (about 0.3)
    assert _edge_agreement(frames[2.0][0], frames[9.0][1]) < 0.6


def test_gl_draws_what_the_scene_holds() -> None:
    """One red box 1 m in front of the camera, lit from straight ahead: the centre pixel is
    the box's colour times ambient + diffuse (0.55 + 0.5, clipped to 1); the corners show the
    clear colour; the box moved away leaves only the clear colour."""
    from replay.sim.glscene import GLScene, box_mesh
    from replay.sim.world import import_pybullet

    if not gl_available():
        pytest.skip("renderer gl does not work here")
    p = import_pybullet()
    cid = p.connect(p.DIRECT)
    try:
        light = {"lightDirection": (0.0, 0.0, 1.0), "lightAmbientCoeff": 0.3,
                 "lightDiffuseCoeff": 0.4}
        scene = GLScene(p, cid, light)
        box = box_mesh((0.5, 0.5, 0.5))
        body = int(p.createMultiBody(0, -1, -1, (0, 0, 0), physicsClientId=cid))
        scene.add_mesh(body, box.pos.tolist(), box.tri.reshape(-1).tolist(),
                       box.normal.tolist(), (0.8, 0.4, 0.2, 1.0))
        scene.moving.add(body)
        view = p.computeViewMatrix((0, 0, 1.25), (0, 0, 0), (0, 1, 0))
        proj = p.computeProjectionMatrixFOV(60, 4 / 3, 0.05, 10)
        img = scene.image(64, 48, view, proj)
        assert img.shape == (48, 64, 3)
        # top face (normal +z, facing the light): lit = 0.3 + 0.4 = 0.7; BGR order
        assert np.abs(img[24, 32].astype(float) - [0.2 * 0.7 * 255, 0.4 * 0.7 * 255,
                                                  0.8 * 0.7 * 255]).max() <= 2
        assert img[0, 0].tolist() == [255, 255, 255]
        # red sits on the right of the image for a box moved along +x (image not mirrored)
        p.resetBasePositionAndOrientation(body, (0.3, 0.0, 0.0), (0, 0, 0, 1),
                                          physicsClientId=cid)
        img = scene.image(64, 48, view, proj)
        red = np.nonzero(img[24, :, 2] < 250)[0]
        assert red.min() > 32
        # +y in the world is up in the image (the view's up vector): top rows
        p.resetBasePositionAndOrientation(body, (0.0, 0.5, 0.0), (0, 0, 0, 1),
                                          physicsClientId=cid)
        img = scene.image(64, 48, view, proj)
        rows = np.nonzero(img[:, 32, 2] < 250)[0]
        assert rows.max() < 24
        p.resetBasePositionAndOrientation(body, (0.0, 0.0, 50.0), (0, 0, 0, 1),
                                          physicsClientId=cid)
        assert int(scene.image(64, 48, view, proj).min()) == 255
        scene.close()
    finally:
        p.disconnect(physicsClientId=cid)


def test_primitive_meshes_face_outwards() -> None:
    """Every triangle of the tessellated shapes winds counter-clockwise seen from outside (back
    faces are culled), and the shapes have their PyBullet sizes."""
    from replay.sim.glscene import box_mesh, capsule_mesh, cylinder_mesh, sphere_mesh

    for mesh, top in ((box_mesh((0.4, 0.6, 1.0)), 0.5), (sphere_mesh(0.3), 0.3),
                      (capsule_mesh(1.0, 0.2), 0.7), (cylinder_mesh(1.0, 0.2), 0.5)):
        tri = mesh.pos[mesh.tri]
        centre = tri.mean(axis=1)
        face = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        area = np.linalg.norm(face, axis=1)
        outward = np.einsum("ij,ij->i", face, centre)
        assert np.all(outward[area > 1e-12] > 0)
        assert mesh.pos[:, 2].max() == pytest.approx(top)
