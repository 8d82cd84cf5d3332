"""Every manifest names the versions the figures depend on; every table carries the manifest
in its Parquet metadata, and identical runs still give byte-identical tables."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from replay.config import ReplayConfig, config_hash
from replay.manifest import (
    PARQUET_KEY,
    REQUIRED,
    code_sha256,
    dependency_versions,
    read_parquet_manifest,
    tree_sha256,
)
from replay.runner import run_replay
from replay.writers import BagFormat
from tests.bags import BagSpec, tiago_bag


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    rec = tiago_bag(tmp_path_factory.mktemp("rec") / "walk.mcap", BagFormat.MCAP,
                    BagSpec(duration_s=1.0))
    dirs = []
    for k in ("a", "b"):
        result = run_replay(rec, ["alg1"], ReplayConfig(), out_dir=tmp_path_factory.mktemp(k),
                            isolate=False)
        dirs.append(result.out_dir)
    return dirs[0], dirs[1]


def test_versions_named_in_every_manifest(two_runs: tuple[Path, Path]) -> None:
    deps = json.loads((two_runs[0] / "summary.json").read_text())["manifest"]["dependencies"]
    for name in REQUIRED:
        assert name in deps
    import cv2
    import numpy

    assert deps["numpy"] == numpy.__version__
    assert deps["opencv"] is not None
    assert cv2.__version__.startswith(deps["opencv"][:3])
    assert deps["python"].count(".") == 2
    assert set(REQUIRED) <= set(dependency_versions())


def test_tables_carry_the_manifest_and_stay_byte_identical(
        two_runs: tuple[Path, Path]) -> None:
    a, b = (d / "alg1.parquet" for d in two_runs)
    assert a.read_bytes() == b.read_bytes()
    man = read_parquet_manifest(a)
    assert man is not None
    assert "created" not in man
    summary = json.loads((two_runs[0] / "summary.json").read_text())
    assert man["recording_sha256"] == summary["recording"]["sha256"]
    assert man["config_sha256"] == config_hash(ReplayConfig())
    assert man["dependencies"] == summary["manifest"]["dependencies"]
    assert man["trackers"] == ["alg1"]
    assert PARQUET_KEY in (pq.read_schema(a).metadata or {})


def test_every_manifest_names_the_code(two_runs: tuple[Path, Path]) -> None:
    man = json.loads((two_runs[0] / "summary.json").read_text())["manifest"]
    assert man["code_sha256"] == code_sha256()
    assert len(code_sha256()) == 64


def test_the_code_hash_follows_the_sources_but_not_compiled_files(tmp_path: Path) -> None:
    (tmp_path / "pkg" / "sub").mkdir(parents=True)
    (tmp_path / "pkg" / "a.py").write_text("x = 1\n")
    (tmp_path / "pkg" / "sub" / "b.toml").write_text("k = 2\n")
    before = tree_sha256(tmp_path / "pkg")
    (tmp_path / "pkg" / "__pycache__").mkdir()
    (tmp_path / "pkg" / "__pycache__" / "a.cpython-311.pyc").write_bytes(b"\0\1")
    assert tree_sha256(tmp_path / "pkg") == before
    (tmp_path / "pkg" / "a.py").write_text("x = 2\n")
    changed = tree_sha256(tmp_path / "pkg")
    assert changed != before
    (tmp_path / "pkg" / "a.py").rename(tmp_path / "pkg" / "c.py")  # same bytes, another name
    assert tree_sha256(tmp_path / "pkg") not in (before, changed)
