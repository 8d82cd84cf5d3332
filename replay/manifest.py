"""Provenance: recording hashes and the manifest every output carries.

A manifest names the recording hash, the config, the replay version and the seed.
"""

from __future__ import annotations

import datetime as dt
import hashlib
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
    "numpy",
    "pyarrow",
    "pandas",
    "typer",
)

_CHUNK = 1 << 20


def recording_files(path: str | Path) -> list[Path]:
    """The files that make up a recording: the file itself, or a bag folder's files, sorted."""
    p = Path(path)
    if p.is_dir():
        return sorted(f for f in p.rglob("*") if f.is_file())
    if p.is_file():
        return [p]
    raise SourceError("no such file or folder", path=p)


def recording_hash(path: str | Path) -> str:
    """SHA-256 over a recording's bytes; for a folder, over each file's relative name and bytes."""
    p = Path(path)
    h = hashlib.sha256()
    files = recording_files(p)
    for f in files:
        if p.is_dir():
            h.update(f.relative_to(p).as_posix().encode() + b"\0")
        with open(f, "rb") as fh:
            while chunk := fh.read(_CHUNK):
                h.update(chunk)
    return h.hexdigest()


def dependency_versions() -> dict[str, str]:
    out: dict[str, str] = {}
    for name in DEPENDENCIES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            continue
    return out


def manifest(*, recording_sha256: str | None, config: Any, seed: int) -> dict[str, Any]:
    """The manifest block of DESIGN 11. ``created`` is the only field that varies between runs."""
    from replay.config import config_hash, to_dict

    return {
        "replay_version": __version__,
        "dependencies": dependency_versions(),
        "seed": seed,
        "recording_sha256": recording_sha256,
        "config": to_dict(config),
        "config_sha256": config_hash(config),
        "created": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
    }
