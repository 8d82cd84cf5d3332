"""ROS 1 ``.bag`` files (chunks uncompressed, bz2 or lz4) through rosbags' rosbag1 reader.

Two additions to rosbags' reader, both built on its own record parser:

- A bag whose index is missing or damaged (a recording that stopped early, a truncated copy) is
  re-indexed in memory by walking its chunks, so the messages before the damage are still read.
- The per-message index (rosbags keeps one tuple of ~150 bytes per message) is held as int64
  rows (24 bytes per message) merged with numpy, so a long bag costs little memory (DESIGN 13).
"""

from __future__ import annotations

import os
from array import array
from collections import defaultdict
from collections.abc import Collection, Generator, Iterator
from io import BytesIO
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.interfaces import Connection
from rosbags.rosbag1 import Reader as Reader1
from rosbags.rosbag1.reader import (
    Chunk,
    Header,
    IndexData,
    ReaderError,
    RecordType,
    decompressors,
    read_bytes,
    read_uint32,
)
from rosbags.typesys import Stores

from replay.errors import plain
from replay.sources.base import NS, Conn, Source, log, normalize_msgtype


class RecoveringReader1(Reader1):
    """rosbags' Reader that rebuilds the index by a linear scan when the bag's index is unusable."""

    recovered: str | None = None
    #: connection id -> (N, 3) int64 rows (time, chunk_pos, offset) sorted like rosbags' index
    compact: dict[int, np.ndarray]

    def open(self) -> None:
        self._rows: dict[int, array[int]] = {}
        self.compact = {}
        try:
            super().open()
        except ReaderError as err:
            text = plain(err)
            if "index" not in text.lower():
                raise
            self.recovered = text
            self._scan()
        for cid, entries in self.indexes.items():  # the recovery scan fills rosbags' form
            rows = self._rows.setdefault(cid, array("q"))
            for e in entries:
                rows.extend((e.time, e.chunk_pos, e.offset))
        self.indexes = {}
        for c in self.connections:
            a = np.frombuffer(self._rows.pop(c.id, array("q")), dtype=np.int64).reshape(-1, 3)
            self.compact[c.id] = a[np.lexsort((a[:, 2], a[:, 1], a[:, 0]))]
        self.connections = [Connection(*c[0:5], len(self.compact[c.id]), *c[6:])
                            for c in self.connections]

    def read_index_data(self, pos: int, indexes: dict[int, list[IndexData]]) -> None:
        """rosbags' parser for one index record, stored as int64 rows instead of tuples."""
        one: dict[int, list[IndexData]] = defaultdict(list)
        super().read_index_data(pos, one)
        for cid, entries in one.items():
            rows = self._rows.setdefault(cid, array("q"))
            for e in entries:
                rows.extend((e.time, e.chunk_pos, e.offset))

    def close(self) -> None:
        super().close()
        self.compact = {}

    def messages(
        self, connections: Any = (), start: int | None = None, stop: int | None = None,
    ) -> Generator[tuple[Connection, int, bytes], None, None]:
        """rosbags' message loop over the compact index: the same order, records and errors."""
        self._check_open()
        assert self.bio is not None
        conns = list(connections) or self.connections
        connmap = {x.id: x for x in self.connections}

        parts = [self.compact[c.id] for c in conns]
        merged = np.concatenate(parts) if parts else np.zeros((0, 3), dtype=np.int64)
        if len(parts) > 1:
            merged = merged[np.lexsort((merged[:, 2], merged[:, 1], merged[:, 0]))]
        for i in range(0, len(merged), 4096):
            for time, chunk_pos, offset in merged[i:i + 4096].tolist():
                if start is not None and time < start:
                    continue
                if stop is not None and time >= stop:
                    return
                if self.current_chunk[0] != chunk_pos:
                    self.current_chunk[1].close()
                    info = self.chunks[chunk_pos]
                    self.bio.seek(info.datapos)
                    raw = info.decompressor(read_bytes(self.bio, info.datasize))
                    self.current_chunk = (chunk_pos, BytesIO(raw))
                chunk = self.current_chunk[1]
                chunk.seek(offset)
                while True:
                    header = Header.read(chunk)
                    have = header.get_uint8("op")
                    if have != RecordType.CONNECTION:
                        break
                    chunk.seek(read_uint32(chunk), os.SEEK_CUR)
                if have != RecordType.MSGDATA:
                    raise ReaderError("Expected to find message data.")
                data = read_bytes(chunk, read_uint32(chunk))
                yield connmap[header.get_uint32("conn")], time, data

    def _scan(self) -> None:
        self.bio = bio = self.path.open("rb")
        bio.readline()
        Header.read(bio, RecordType.BAGHEADER)
        bio.seek(read_uint32(bio), os.SEEK_CUR)
        conns: dict[int, Connection] = {}
        indexes: dict[int, list[IndexData]] = defaultdict(list)
        self.chunks = {}
        size = os.fstat(bio.fileno()).st_size
        while bio.tell() < size:
            pos = bio.tell()
            try:
                header = Header.read(bio)
                op = header.get_uint8("op")
                datasize = read_uint32(bio)
            except ReaderError:
                break
            datapos = bio.tell()
            if op != RecordType.CHUNK:
                bio.seek(datasize, os.SEEK_CUR)
                continue
            raw = bio.read(datasize)
            if len(raw) < datasize:
                break
            try:
                decompress = decompressors[header.get_string("compression")]
                found = self._walk_chunk(BytesIO(decompress(raw)), pos, conns, indexes)
            except Exception:  # a damaged chunk ends the readable part
                break
            if found:
                self.chunks[pos] = Chunk(datasize, datapos, decompress)
        self.indexes = {cid: sorted(indexes[cid]) for cid in conns}
        self.connections = [
            Connection(*c[0:5], len(self.indexes[c.id]), *c[6:]) for c in conns.values()
        ]

    def _walk_chunk(
        self, chunk: BytesIO, pos: int, conns: dict[int, Connection],
        indexes: dict[int, list[IndexData]],
    ) -> bool:
        """Index one decompressed chunk; returns whether it held any record."""
        end = len(chunk.getbuffer())
        pending: list[tuple[int, IndexData]] = []
        new: dict[int, Connection] = {}
        outer = self.bio
        while chunk.tell() < end:
            offset = chunk.tell()
            header = Header.read(chunk)
            op = header.get_uint8("op")
            if op == RecordType.CONNECTION:
                chunk.seek(offset)
                self.bio = chunk
                try:
                    conn = self.read_connection()
                finally:
                    self.bio = outer
                new[conn.id] = conn
                continue
            datasize = read_uint32(chunk)
            if op == RecordType.MSGDATA:
                pending.append((header.get_uint32("conn"),
                                IndexData(header.get_time("time"), pos, offset)))
            chunk.seek(datasize, os.SEEK_CUR)
        conns.update(new)
        for cid, entry in pending:
            if cid in conns:
                indexes[cid].append(entry)
        return bool(pending or new)


class Ros1Source(Source):
    """A ROS 1 bag: definitions come from the bag; ROS 1 serialisation."""

    format = "ros1"
    ros1 = True

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self.reader: RecoveringReader1 | None = None

    def open(self) -> None:
        self.reader = reader = RecoveringReader1(self.path)
        reader.open()
        self.connections = [
            Conn(i, c.topic, normalize_msgtype(c.msgtype), c.msgcount, True, c, c.msgdef.data,
                 "msg")
            for i, c in enumerate(reader.connections)
        ]
        firsts = [int(a[0, 0]) for a in reader.compact.values() if len(a)]
        lasts = [int(a[-1, 0]) for a in reader.compact.values() if len(a)]
        self.start_ns, self.end_ns = (min(firsts), max(lasts)) if firsts else (0, 0)
        if reader.recovered:
            count = sum(len(a) for a in reader.compact.values())
            self.truncated = (f"truncated after {(self.end_ns - self.start_ns) / NS:.1f} s "
                              f"({count} messages); read what was there")
            log.warning("%s: %s (%s)", self.path, self.truncated, reader.recovered)
        self.build_typestore(Stores.ROS1_NOETIC)

    def keep_only(self, conns: Collection[Conn]) -> None:
        """Free the message index of every other connection (it grows with the bag)."""
        if self.reader is None:
            return
        keep = {c.native.id for c in conns}
        for cid in self.reader.compact:
            if cid not in keep:
                self.reader.compact[cid] = np.zeros((0, 3), dtype=np.int64)

    def close(self) -> None:
        if self.reader is not None and self.reader.bio is not None:
            self.reader.close()
        self.reader = None

    def _iter(self, conns: list[Conn]) -> Iterator[tuple[Conn, int, bytes]]:
        assert self.reader is not None
        by_id: dict[int, Conn] = {c.native.id: c for c in conns}
        natives: list[Any] = [c.native for c in conns]
        for native, log_ns, raw in self.reader.messages(natives):
            yield by_id[native.id], log_ns, raw
