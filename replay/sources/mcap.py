"""Bare ``.mcap`` files holding ROS 2 CDR (``ros2msg``/``ros2idl`` schemas) or ROS 1 messages.

Read through the ``mcap`` package; messages are deserialised by rosbags' typestore built from the
file's schemas. A file without a usable summary (it stopped early, or was cut) is read as a stream
up to where it breaks.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.typesys import Stores

from replay.sources.base import NS, Conn, Source, log, normalize_msgtype

#: MCAP schema encoding -> the definition format rosbags parses.
SCHEMA_FORMATS = {"ros1msg": "msg", "ros2msg": "msg", "ros2idl": "idl", "omgidl": "idl", "": ""}
MESSAGE_ENCODINGS = {"ros1": True, "cdr": False}


class McapSource(Source):
    """A bare MCAP file (or the single file of an MCAP bag folder whose summary is gone)."""

    def __init__(self, path: Path, *, fmt: str | None = None) -> None:
        super().__init__(path)
        self.file: IO[bytes] | None = None
        self.indexed = False
        self._fmt = fmt

    def open(self) -> None:
        self.file = f = self.path.open("rb")
        reader = SeekingReader(f, validate_crcs=False)
        reader.get_header()
        broken: BaseException | None = None
        try:
            summary = reader.get_summary()
        except Exception as err:  # no footer: the file stopped early
            summary, broken = None, err
        self.indexed = summary is not None and bool(summary.chunk_indexes)
        if summary is not None and summary.statistics is not None and self.indexed:
            stats = summary.statistics
            counts = dict(stats.channel_message_counts)
            schemas, channels = summary.schemas, summary.channels
            self.start_ns, self.end_ns = stats.message_start_time, stats.message_end_time
        else:
            schemas, channels, counts = self._scan(broken)
        self._add_connections(schemas, channels, counts)
        self.ros1 = any(c.ros1 for c in self.connections)
        self.format = self._fmt or ("mcap-ros1" if self.ros1 else "mcap-ros2")
        self.build_typestore(Stores.ROS1_NOETIC if self.ros1 else Stores.ROS2_HUMBLE)

    def _scan(self, broken: BaseException | None) -> tuple[dict[int, Schema], dict[int, Channel],
                                                            dict[int, int]]:
        """One streaming pass for schemas, channels, counts and times (no summary to read)."""
        assert self.file is not None
        self.file.seek(0)
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        counts: dict[int, int] = {}
        first, last = None, None
        try:
            for record in StreamReader(self.file, skip_magic=False).records:
                if isinstance(record, Message):
                    counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
                    t = record.log_time
                    first = t if first is None else min(first, t)
                    last = t if last is None else max(last, t)
                elif isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
        except Exception as err:  # where the stream breaks, the recording ends
            broken = broken or err
        self.start_ns, self.end_ns = first or 0, last or 0
        if broken is not None:
            n = sum(counts.values())
            self.truncated = (f"truncated after {(self.end_ns - self.start_ns) / NS:.1f} s "
                              f"({n} messages); read what was there")
            log.warning("%s: %s", self.path, self.truncated)
        return schemas, channels, counts

    def _add_connections(self, schemas: dict[int, Schema], channels: dict[int, Channel],
                         counts: dict[int, int]) -> None:
        for i, ch in enumerate(sorted(channels.values(), key=lambda c: c.id)):
            schema = schemas.get(ch.schema_id)
            name = normalize_msgtype(schema.name) if schema is not None else ""
            conn = Conn(
                i, ch.topic, name, counts.get(ch.id, 0), MESSAGE_ENCODINGS.get(ch.message_encoding,
                                                                               False),
                ch.id, schema.data.decode("utf-8", "replace") if schema is not None else "",
                SCHEMA_FORMATS.get(schema.encoding, "") if schema is not None else "",
            )
            self.connections.append(conn)
            if ch.message_encoding not in MESSAGE_ENCODINGS:
                self.skip(ch.topic, f"message encoding {ch.message_encoding!r} is not ROS")
            elif schema is None:
                self.skip(ch.topic, "channel has no schema")

    def close(self) -> None:
        if self.file is not None:
            self.file.close()
        self.file = None

    def _iter(self, conns: list[Conn]) -> Iterator[tuple[Conn, int, bytes]]:
        assert self.file is not None
        by_channel = {c.native: c for c in conns}
        topics = sorted({c.topic for c in conns})
        self.file.seek(0)
        it: Iterator[tuple[Any, Channel, Message]]
        if self.indexed:
            it = SeekingReader(self.file, validate_crcs=False).iter_messages(
                topics=topics, log_time_order=True)
        else:  # in file order: time order would need the whole file in memory
            it = NonSeekingReader(self.file).iter_messages(topics=topics, log_time_order=False)
        for _schema, channel, message in it:
            conn = by_channel.get(channel.id)
            if conn is not None:
                yield conn, message.log_time, message.data
