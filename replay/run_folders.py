"""Where a run goes: ``<out>/<recording file name>/``, never shared by two recordings.

A file recording keeps its suffix (``x.bag`` -> ``runs/x.bag/``, ``x.mcap`` -> ``runs/x.mcap/``)
and a bag folder keeps its name, so recordings side by side cannot share a folder. Recordings of
one name in different places still could: a folder whose ``summary.json`` names another recording
(another path and other bytes) is refused rather than overwritten.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from replay.errors import OutputError

#: Suffixes of file recordings, stripped where a run folder's recording name is wanted.
RECORDING_SUFFIXES = (".bag", ".mcap", ".db3")


def folder_name(recording: str | Path) -> str:
    """The run folder's name for ``recording``: its file or folder name."""
    p = Path(recording)
    return p.name or p.resolve().name


def recording_stem(name: str) -> str:
    """A run folder's name without a recording suffix (for names that carry a scenario)."""
    for suffix in RECORDING_SUFFIXES:
        if name.lower().endswith(suffix):
            return name[: -len(suffix)]
    return name


def read_summary(run_dir: Path) -> dict[str, Any] | None:
    """``run_dir/summary.json`` as a dict, or None when missing or unreadable."""
    try:
        data = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    return data if isinstance(data, dict) else None


def check_folder(run_dir: Path, recording: Path, sha256: Callable[[], str]) -> None:
    """OutputError when ``run_dir`` holds the run of another recording (other path and bytes).

    ``sha256`` is called only when the paths differ, so the common case hashes nothing extra.
    A run folder that would be the recording itself (``--out`` is the recording's own folder) or
    any other file is refused too.
    """
    if run_dir.exists() and (not run_dir.is_dir() or run_dir.resolve() == recording.resolve()):
        what = "the recording itself" if run_dir.resolve() == recording.resolve() else "a file"
        raise OutputError(f"is {what}, not a run folder: pass --out to choose another root for "
                          f"the run of {recording}", path=run_dir)
    summary = read_summary(run_dir)
    if summary is None:
        return
    rec = summary.get("recording", {})
    if not isinstance(rec, dict) or str(rec.get("path")) == str(recording.resolve()):
        return
    if rec.get("sha256") == sha256():
        return
    raise OutputError(f"holds the run of another recording ({rec.get('path')}); not overwriting "
                      f"it: pass --out to choose another root for {recording}", path=run_dir)


def matching_run(run_dir: Path, *, sha256: str, config_sha256: str,
                 trackers: Sequence[str]) -> bool:
    """Whether ``run_dir`` already holds a whole-recording run of these bytes, config and
    trackers (the tables all there): ``replay score RECORDING`` then reuses it."""
    summary = read_summary(run_dir)
    if summary is None:
        return False
    man = summary.get("manifest", {})
    if not isinstance(man, dict):
        return False
    window = man.get("window_s") or {}
    whole = not any(window.get(k) is not None for k in ("start", "end"))
    return (summary.get("recording", {}).get("sha256") == sha256
            and man.get("config_sha256") == config_sha256 and whole
            and all((run_dir / f"{t}.parquet").is_file() for t in trackers)
            and set(trackers) <= set(man.get("trackers") or ()))
