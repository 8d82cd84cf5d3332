"""The bundled sample recordings in ``recordings/``: the default input of ``replay run``.

The folder is looked up beside the package's source checkout first (an editable install or a
plain checkout), then in the current directory.
"""

from __future__ import annotations

from pathlib import Path

from replay.errors import SourceError

FOLDER = "recordings"
#: File suffixes that are recordings by themselves; folders count when they hold a bag.
SUFFIXES = (".mcap", ".bag", ".db3")


def recordings_dirs() -> list[Path]:
    """Candidate ``recordings/`` folders, in the order they are searched."""
    checkout = Path(__file__).resolve().parent.parent / FOLDER
    cwd = Path.cwd() / FOLDER
    return list(dict.fromkeys([checkout, cwd]))


def _is_recording(p: Path) -> bool:
    if p.name.startswith("."):
        return False
    if p.is_file():
        return p.suffix.lower() in SUFFIXES
    return p.is_dir() and (p / "metadata.yaml").is_file()


def sample_recordings(folder: Path | None = None) -> list[Path]:
    """The recordings in ``folder`` (default: the first ``recordings/`` found), sorted by name."""
    folders = [folder] if folder is not None else recordings_dirs()
    for f in folders:
        if f.is_dir():
            found = sorted((p for p in f.iterdir() if _is_recording(p)), key=lambda p: p.name)
            if found:
                return found
    return []


def default_sample() -> Path:
    """The first sample recording by name; SourceError when there is none."""
    found = sample_recordings()
    if not found:
        where = " or ".join(str(f) for f in recordings_dirs())
        raise SourceError(f"no sample recording found in {where}; give a recording PATH")
    return found[0]
