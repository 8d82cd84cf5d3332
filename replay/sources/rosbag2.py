"""ROS 2 bag folders (sqlite3 or mcap storage, split files, zstd file or message compression)
and bare ``.db3`` files, through rosbags' rosbag2 reader."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from backports import zstd
from rosbags.interfaces import MessageDefinitionFormat
from rosbags.rosbag2 import Reader as Reader2
from rosbags.typesys import Stores

from replay.sources.base import Conn, Source, normalize_msgtype

DEFINITION_FORMATS = {
    MessageDefinitionFormat.MSG: "msg",
    MessageDefinitionFormat.IDL: "idl",
    MessageDefinitionFormat.NONE: "",
}


def storage_of(path: Path) -> str:
    """``"ros2-mcap"``, ``"ros2-sqlite3"`` or ``"db3"`` from the files a recording has."""
    if path.is_file():
        return "db3"
    return "ros2-mcap" if any(".mcap" in p.name for p in path.iterdir()) else "ros2-sqlite3"


class Ros2Source(Source):
    """A ROS 2 bag folder or bare ``.db3``; definitions from the bag, else ROS 2 Humble's."""

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self.reader: Reader2 | None = None
        self.format = storage_of(path)

    def open(self) -> None:
        self.reader = reader = Reader2(self.path)
        reader.open()
        self.connections = [
            Conn(i, c.topic, normalize_msgtype(c.msgtype), c.msgcount, False, c, c.msgdef.data,
                 DEFINITION_FORMATS.get(c.msgdef.format, ""))
            for i, c in enumerate(reader.connections)
        ]
        if reader.message_count:
            self.start_ns, self.end_ns = reader.start_time, reader.end_time
        for conn in self.connections:
            fmt = getattr(conn.native.ext, "serialization_format", "cdr")
            if fmt != "cdr":
                self.skip(conn.topic, f"serialization format {fmt!r} is not CDR")
        self.build_typestore(Stores.ROS2_HUMBLE)

    def close(self) -> None:
        if self.reader is not None and self.reader.is_open:
            self.reader.close()
        self.reader = None

    def _iter(self, conns: list[Conn]) -> Iterator[tuple[Conn, int, bytes]]:
        assert self.reader is not None
        files = getattr(self.reader.storage, "storages", None)
        if files is not None:
            yield from self._iter_files(files, conns)
            return
        by_id: dict[int, Conn] = {c.native.id: c for c in conns}
        natives: list[Any] = [c.native for c in conns]
        for native, log_ns, raw in self.reader.messages(natives):
            yield by_id[native.id], log_ns, raw

    def _iter_files(self, files: list[Any], conns: list[Conn]) -> Iterator[tuple[Conn, int, bytes]]:
        """Split files in order, matching connections by topic and type only.

        rosbags' folder reader also compares QoS profiles, and older rosbag2 versions wrote
        different QoS text into metadata.yaml and the database, which hides every message.
        """
        assert self.reader is not None
        wanted = {(c.native.topic, c.native.msgtype): c for c in conns}
        per_message = self.reader.compression_mode == "message"
        for storage in files:
            found = {x.id: wanted[(x.topic, x.msgtype)] for x in storage.connections
                     if (x.topic, x.msgtype) in wanted}
            if not found:
                continue
            chosen = [x for x in storage.connections if x.id in found]
            for native, log_ns, raw in storage.messages(chosen):
                yield found[native.id], log_ns, zstd.decompress(raw) if per_message else raw
