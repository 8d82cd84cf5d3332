"""Provenance: recording hashes and the manifest every output carries.

A manifest names the recording hash, the config, the replay version, the code and the seed.
"""

from __future__ import annotations

import datetime as dt
import functools
import hashlib
import json
import platform
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from replay import __version__
from replay.errors import SourceError

DEPENDENCIES = (
    "rosbags",
    "mcap",
    "mcap-ros2-support",
    "rerun-sdk",
    "opencv-python-headless",
    "opencv-python",
    "opencv-contrib-python",
    "opencv-contrib-python-headless",
    "pybullet",
    "numpy",
    "pyarrow",
    "pandas",
    "typer",
)
#: Every manifest names these, ``null`` when not installed: the figures depend on them.
REQUIRED = ("python", "opencv", "pybullet", "numpy", "rerun-sdk", "rosbags", "mcap", "pyarrow",
            "pandas")
#: Key of the manifest in a Parquet file's key-value metadata.
PARQUET_KEY = b"replay.manifest"

_CHUNK = 1 << 20


def recording_files(path: str | Path) -> list[Path]:
    """The files that make up a recording: the file itself, or a bag folder's files, sorted."""
    p = Path(path)
    if p.is_dir():
        return sorted(f for f in p.rglob("*") if f.is_file())
    if p.is_file():
        return [p]
    raise SourceError("no such file or folder", path=p)


def _files_sha256(files: list[Path], root: Path | None) -> str:
    """SHA-256 over ``files`` in order: each one's name relative to ``root`` (when given) and
    its bytes, read in chunks."""
    h = hashlib.sha256()
    for f in files:
        if root is not None:
            h.update(f.relative_to(root).as_posix().encode() + b"\0")
        with open(f, "rb") as fh:
            while chunk := fh.read(_CHUNK):
                h.update(chunk)
    return h.hexdigest()


def recording_hash(path: str | Path) -> str:
    """SHA-256 over a recording's bytes; for a folder, over each file's relative name and bytes."""
    p = Path(path)
    return _files_sha256(recording_files(p), p if p.is_dir() else None)


def tree_sha256(root: Path) -> str:
    """SHA-256 over the files under ``root`` as :func:`recording_hash` hashes a folder, compiled
    Python left out: it differs between machines for the same sources."""
    files = [f for f in sorted(root.rglob("*")) if f.is_file() and "__pycache__" not in f.parts
             and f.suffix not in (".pyc", ".pyo")]
    return _files_sha256(files, root)


@functools.cache
def code_sha256() -> str:
    """The replay package's :func:`tree_sha256`. The version stays 0.1.0 from commit to
    commit; this names the code that made an output, so a cache never hands back another
    code's result as this code's."""
    return tree_sha256(Path(__file__).resolve().parent)


def dependency_versions() -> dict[str, str | None]:
    """Installed versions: python, ``opencv`` (whichever OpenCV wheel is installed) and the
    packages of DEPENDENCIES; each of REQUIRED is present, ``None`` when not installed."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in DEPENDENCIES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            continue
    out["opencv"] = next((out[n] for n in DEPENDENCIES if n.startswith("opencv") and n in out),
                         None)
    for name in REQUIRED:
        out.setdefault(name, None)
    return dict(sorted(out.items()))


def parquet_metadata(man: dict[str, Any]) -> dict[bytes, bytes]:
    """The manifest as Parquet key-value metadata, without ``created``: identical runs keep
    byte-identical tables."""
    from replay.jsonable import jsonable

    stable = jsonable({k: v for k, v in man.items() if k != "created"})
    return {PARQUET_KEY: json.dumps(stable, sort_keys=True, separators=(",", ":"),
                                    default=str).encode()}


def read_parquet_manifest(path: str | Path) -> dict[str, Any] | None:
    """The manifest stored in a Parquet file's metadata, or None."""
    import pyarrow.parquet as pq

    meta = pq.read_schema(path).metadata or {}
    raw = meta.get(PARQUET_KEY)
    return None if raw is None else dict(json.loads(raw))


def manifest(*, recording_sha256: str | None, config: Any, seed: int) -> dict[str, Any]:
    """The manifest block of DESIGN 11. ``created`` is the only field that varies between runs."""
    from replay.config import config_hash, to_dict

    return {
        "replay_version": __version__,
        "code_sha256": code_sha256(),
        "dependencies": dependency_versions(),
        "seed": seed,
        "recording_sha256": recording_sha256,
        "config": to_dict(config),
        "config_sha256": config_hash(config),
        "created": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
    }
