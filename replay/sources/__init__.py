"""Opening recordings: one reader protocol (``Source``) and a registry by suffix or layout.

Add a format by adding a module with a ``Source`` subclass and one ``register_format`` call.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from replay.errors import ReplayError, SourceError
from replay.sources.base import Conn, Source, normalize_msgtype, normalize_name
from replay.sources.mcap import McapSource
from replay.sources.rosbag1 import Ros1Source
from replay.sources.rosbag2 import Ros2Source

RECORDING_HINT = "expected a ROS 1 .bag, a ROS 2 bag folder with metadata.yaml, a .db3 or a .mcap"


@dataclass(frozen=True)
class Format:
    """A recording layout: how to recognise it and which source reads it."""

    name: str
    matches: Callable[[Path], bool]
    source: Callable[[Path], Source]


FORMATS: list[Format] = []


def register_format(fmt: Format) -> None:
    FORMATS.append(fmt)


def _is_file(suffix: str) -> Callable[[Path], bool]:
    return lambda p: p.is_file() and p.suffix.lower() == suffix


def _folder_source(path: Path) -> Source:
    return _FolderSource(path)


class _FolderSource(Ros2Source):
    """A ROS 2 folder; a single MCAP whose summary is gone is read as a stream instead."""

    def __enter__(self) -> Source:
        try:
            return super().__enter__()
        except ReplayError:
            files = sorted(self.path.glob("*.mcap"))
            if len(files) != 1:
                raise
        fallback = McapSource(files[0], fmt="ros2-mcap")
        fallback.__enter__()
        fallback.path = self.path
        self._fallback = fallback  # closed with this source
        return fallback

    def close(self) -> None:
        super().close()
        fallback = getattr(self, "_fallback", None)
        if fallback is not None:
            fallback.close()


register_format(Format("ros1", _is_file(".bag"), Ros1Source))
register_format(Format("ros2", lambda p: p.is_dir() and (p / "metadata.yaml").is_file(),
                       _folder_source))
register_format(Format("db3", _is_file(".db3"), Ros2Source))
register_format(Format("mcap", _is_file(".mcap"), McapSource))


#: File magic for recordings whose name has an unexpected suffix.
MAGICS: dict[bytes, Callable[[Path], Source]] = {b"#ROSBAG": Ros1Source, b"\x89MCAP": McapSource}


#: What a file of each named format starts with, so a wrong file fails with a clear reason.
EXPECTED_MAGIC: dict[str, tuple[bytes, str]] = {
    "ros1": (b"#ROSBAG", "a ROS 1 bag ('#ROSBAG V2.0' header)"),
    "mcap": (b"\x89MCAP", "an MCAP file (MCAP magic)"),
    "db3": (b"SQLite format 3", "a ROS 2 sqlite3 storage file (SQLite header)"),
}


def _check_magic(p: Path, fmt: str) -> None:
    if fmt not in EXPECTED_MAGIC or not p.is_file():
        return
    magic, what = EXPECTED_MAGIC[fmt]
    with p.open("rb") as f:
        head = f.read(len(magic))
    if not head:
        raise SourceError("empty file", path=p)
    if head != magic:
        raise SourceError(f"not a recording: the file does not start like {what}", path=p)


def source_for(path: str | Path) -> Source:
    """The (unopened) source for ``path``; use it as a context manager to open it."""
    p = Path(path)
    if not p.exists():
        raise SourceError("no such file or folder", path=p)
    for fmt in FORMATS:
        if fmt.matches(p):
            _check_magic(p, fmt.name)
            return fmt.source(p)
    if p.is_file():
        with p.open("rb") as f:
            head = f.read(8)
        for magic, source in MAGICS.items():
            if head.startswith(magic):
                return source(p)
    if p.is_dir():
        raise SourceError(f"not a recording: folder without metadata.yaml ({RECORDING_HINT})",
                          path=p)
    raise SourceError(f"not a recording ({RECORDING_HINT})", path=p)


def open_source(path: str | Path) -> Source:
    """Open ``path`` as a recording; close it with ``with`` or ``.close()``."""
    return source_for(path).__enter__()


__all__ = [
    "FORMATS", "Conn", "Format", "Source", "normalize_msgtype", "normalize_name", "open_source",
    "register_format", "source_for",
]
