"""The tracker cores are pure (STYLE 1): no Rerun, no file I/O, no printing, no logging."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest
from person_frames import Scene, make_frames

import replay.trackers
from replay.config import ReplayConfig
from replay.rig import load_profile

CORE = [Path(replay.trackers.__file__).parent / n for n in
        ("__init__.py", "base.py", "alg1.py", "mil.py", "features.py", "camera.py", "clusters.py")]
CORE.append(Path(replay.trackers.__file__).parents[1] / "lrf_image.py")


def test_importing_trackers_does_not_import_rerun() -> None:
    code = "import replay.trackers, sys; assert 'rerun' not in sys.modules, 'rerun imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_both_trackers_are_registered() -> None:
    assert {"alg1", "mil"} <= set(replay.trackers.names())


@pytest.mark.parametrize("path", CORE, ids=lambda p: p.name)
def test_core_sources_do_no_io(path: Path) -> None:
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            assert node.func.id not in {"print", "open", "input"}, f"{path.name}: {node.func.id}()"
        if isinstance(node, ast.Import | ast.ImportFrom):
            mods = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module]
            for m in mods:
                root = (m or "").split(".")[0]
                assert root not in {"rerun", "logging", "pathlib", "shutil", "os"}, (
                    f"{path.name} imports {m}")


def test_steps_print_nothing(capfd: pytest.CaptureFixture[str]) -> None:
    rig = load_profile("tiago-webcam")
    frames = make_frames(Scene(n_frames=3))
    for name in ("alg1", "mil"):
        t = replay.trackers.create(name)
        t.reset(rig, ReplayConfig().tracker(name))
        for f in frames:
            t.step(f)
    out, err = capfd.readouterr()
    assert out == ""
    assert err == ""
