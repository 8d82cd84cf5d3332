"""The simulator's camera renderers: choosing one, OBJ meshes, and EGL vs TinyRenderer frames."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from replay.errors import ScenarioError
from replay.sim.render import EGL_PROBE_ENV, Renderer, egl_available, obj_text, resolve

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
    with pytest.raises(ScenarioError, match="not one of auto, egl, tiny"):
        resolve("opengl")
    monkeypatch.setenv(EGL_PROBE_ENV, "0")  # the probe's cached answer: no EGL here
    assert resolve("auto") is Renderer.TINY
    with pytest.raises(ScenarioError, match="libegl1"):
        resolve("egl")
    monkeypatch.setenv(EGL_PROBE_ENV, "1")
    assert resolve("auto") is Renderer.EGL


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


def test_egl_and_tiny_frames_show_the_same_scene() -> None:
    import cv2

    if not egl_available():
        pytest.skip("PyBullet's EGL plugin does not work here (no libEGL / Mesa)")
    frames = {t_s: (_frame("tiny", t_s), _frame("egl", t_s)) for t_s in (2.0, 9.0)}
    for t_s, (tiny, egl) in frames.items():  # the person close in front; then further away
        assert tiny.shape == egl.shape == (480, 640, 3)
        corr = cv2.compareHist(_hs_hist(tiny), _hs_hist(egl), cv2.HISTCMP_CORREL)
        assert corr > 0.99, (t_s, corr)
        assert _edge_agreement(tiny, egl) > 0.75, t_s
        assert _edge_agreement(egl, tiny) > 0.75, t_s
        # the mean colour differs by the lighting only: EGL's own light is a little brighter
        assert np.abs(tiny.mean(axis=(0, 1)) - egl.mean(axis=(0, 1))).max() < 25
    # the edge check tells scenes apart: two different moments agree far less (about 0.3)
    assert _edge_agreement(frames[2.0][0], frames[9.0][1]) < 0.6
