"""The one reader protocol every recording format sits behind (rosbags style).

A source lists its connections, yields raw ``(connection, log_ns, rawdata)`` tuples, and
deserialises on request with a typestore built from the definitions the recording carries.
Decoding into numbers is a separate step (``replay.decode``).
"""

from __future__ import annotations

import logging
from collections.abc import Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from replay.errors import ReplayError, SourceError, plain

log = logging.getLogger("replay.sources")

NS = 1_000_000_000

#: Noetic's typestore lacks the tf messages; a fallback keeps bags without definitions readable.
_TF_MSG = "geometry_msgs/TransformStamped[] transforms"


def normalize_msgtype(name: str) -> str:
    """``pkg/Type`` -> ``pkg/msg/Type`` (ROS 1 and some ROS 2 writers omit the ``msg`` part)."""
    parts = name.strip().split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return name.strip()


def normalize_name(name: str) -> str:
    """Topic names and frame ids compared without regard to a leading slash (DESIGN 3)."""
    return name.strip().lstrip("/")


@dataclass(frozen=True, eq=False)
class Conn:
    """One connection (channel) of a recording; several may share a topic."""

    id: int
    topic: str
    msgtype: str  # normalised, e.g. "sensor_msgs/msg/LaserScan"
    count: int
    ros1: bool  # ROS 1 serialisation (else CDR)
    native: Any = field(repr=False, default=None)  # the library's own connection object
    msgdef: str = field(repr=False, default="")
    msgdef_format: str = "msg"  # "msg", "idl" or "" when the recording carries none

    @property
    def name(self) -> str:
        return normalize_name(self.topic)


@dataclass
class ReadStats:
    """What a read of the messages saw; filled in while iterating."""

    messages: int = 0
    last_log_ns: int | None = None
    stopped: str | None = None  # why reading stopped early, when it did


def guarded(
    path: Path, it: Iterator[tuple[Conn, int, bytes]], stats: ReadStats, start_ns: int,
    *, quiet: bool = False,
) -> Iterator[tuple[Conn, int, bytes]]:
    """Yield from a library iterator; a failure mid-way is a truncation, never a traceback.

    A recording that breaks after some messages yields what was read plus one warning saying
    where it stopped (DESIGN 14); one that breaks before any message raises SourceError.
    """
    try:
        for item in it:
            stats.messages += 1
            stats.last_log_ns = item[1]
            yield item
    except ReplayError:
        raise
    except Exception as err:  # any library failure here means damaged bytes
        if stats.messages == 0:
            raise SourceError(f"cannot read messages ({_describe(err)})", path=path) from err
        stats.stopped = _describe(err)
        after_s = ((stats.last_log_ns or start_ns) - start_ns) / NS
        if not quiet:  # the reader already warned when it opened the file
                log.warning("%s: truncated after %.1f s (%d messages); read what was there (%s)",
                        path, after_s, stats.messages, stats.stopped)


def _describe(err: BaseException) -> str:
    text = plain(err)
    return text if len(text) < 120 else text[:117] + "..."


class Source:
    """Base of every reader: connections, a typestore, raw messages, deserialisation.

    Subclasses fill ``connections``, ``start_ns``, ``end_ns``, ``format`` in ``open`` and
    implement ``_iter(conns)``.
    """

    format: str = ""
    ros1: bool = False

    def __init__(self, path: Path) -> None:
        self.path = path
        self.connections: list[Conn] = []
        self.start_ns = 0
        self.end_ns = 0
        self.skipped: dict[str, str] = {}  # topic -> why it cannot be decoded
        self.store: Typestore = get_typestore(Stores.EMPTY)
        self.fallback: Typestore | None = None  # the distro typestore, for broken definitions
        self._stores: dict[str, Typestore] = {}  # msgtype -> the store that decodes it
        self.stats = ReadStats()
        self.truncated: str | None = None  # set by readers that know it at open time

    # -- lifecycle
    def open(self) -> None:
        raise NotImplementedError

    def close(self) -> None:
        """Release files; safe to call twice."""

    def __enter__(self) -> Source:
        try:
            self.open()
        except ReplayError:
            self.close()
            raise
        except Exception as err:
            self.close()
            raise SourceError(f"cannot open recording ({_describe(err)})", path=self.path) from err
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- metadata
    @property
    def message_count(self) -> int:
        return sum(c.count for c in self.connections)

    @property
    def duration_s(self) -> float:
        return max(self.end_ns - self.start_ns, 0) / NS

    def keep_only(self, conns: Collection[Conn]) -> None:
        """A hint that only ``conns`` will be read from now on (readers may free indexes)."""

    def readable(self) -> list[Conn]:
        """Connections whose types have a definition."""
        return [c for c in self.connections if c.topic not in self.skipped]

    # -- messages
    def messages(self, conns: Collection[Conn] | None = None) -> Iterator[tuple[Conn, int, bytes]]:
        """Raw ``(conn, log_ns, rawdata)`` in log-time order, streamed."""
        chosen = list(self.readable() if conns is None else conns)
        if not chosen:
            return iter(())
        self.stats = ReadStats()
        return guarded(self.path, self._iter(chosen), self.stats, self.start_ns,
                       quiet=self.truncated is not None)

    def _iter(self, conns: list[Conn]) -> Iterator[tuple[Conn, int, bytes]]:
        raise NotImplementedError

    def deserialize(self, rawdata: bytes, conn: Conn) -> Any:
        """The message object (rosbags' typestore; ROS 1 or CDR as the connection says).

        When the recording's own definition does not fit its messages (some recorders wrote
        truncated definitions) but the distro's typestore does, that one is used from then on,
        with one warning.
        """
        store = self._stores.get(conn.msgtype, self.store)
        try:
            if conn.ros1:
                return store.deserialize_ros1(rawdata, conn.msgtype)
            return store.deserialize_cdr(rawdata, conn.msgtype)
        except Exception:
            other = self.fallback if store is self.store else self.store
            if other is None or conn.msgtype not in other.types:
                raise
            if conn.ros1:
                msg = other.deserialize_ros1(rawdata, conn.msgtype)
            else:
                msg = other.deserialize_cdr(rawdata, conn.msgtype)
            if conn.msgtype not in self._stores:
                log.warning("%s: the recorded definition of %s does not match its messages; "
                            "using the %s typestore's", self.path, conn.msgtype,
                            "ROS 1" if conn.ros1 else "ROS 2")
            self._stores[conn.msgtype] = other
            return msg

    # -- typestore
    def build_typestore(self, default: Stores | None) -> None:
        """Register each connection's definitions; skip (one warning each) topics that fail.

        ROS 1 messages carry their definitions; ROS 2 bags may carry them in metadata or
        MCAP schemas. Without a definition the ``default`` typestore is used.
        """
        store = get_typestore(Stores.EMPTY)
        fallback = get_typestore(default) if default is not None else None
        self.fallback = fallback
        parsed: dict[int, dict[str, Any]] = {}
        for conn in self.connections:
            try:
                typs = _parse_definition(conn)
                if typs is None:
                    typs = _from_fallback(conn.msgtype, fallback)
                parsed[conn.id] = typs
            except Exception as err:  # rosbags' parser raises many kinds on odd definitions
                self._unusable(conn, err)
        merged: dict[str, Any] = {}
        for typs in parsed.values():
            merged.update(typs)
        try:  # one code generation for all types; per connection only when they conflict
            store.register(merged)
        except Exception:  # two connections define one type differently
            for conn in self.connections:
                if conn.id in parsed:
                    try:
                        store.register({k: v for k, v in parsed[conn.id].items()
                                        if k not in store.fielddefs or k == conn.msgtype})
                    except Exception as err:  # conflicting definitions of one type
                        self._unusable(conn, err)
        for conn in self.connections:
            if conn.id in parsed and conn.msgtype not in store.types:
                self._unusable(conn, KeyError(f"no definition of {conn.msgtype}"))
        self.store = store

    def _unusable(self, conn: Conn, err: BaseException) -> None:
        why = _describe(err).split(":")[0]
        self.skip(conn.topic, f"type {conn.msgtype} has no usable definition ({why})")

    def skip(self, topic: str, reason: str) -> None:
        if topic not in self.skipped:
            self.skipped[topic] = reason
            log.warning("%s: skipping topic %s: %s", self.path, topic, reason)


def _parse_definition(conn: Conn) -> dict[str, Any] | None:
    text = conn.msgdef
    if not text.strip() or not conn.msgdef_format:
        return None
    if conn.msgdef_format == "idl":
        sep = "=" * 80 + "\n"
        typs: dict[str, Any] = {}
        parts = text.split(sep)[1:] if text.startswith(sep + "IDL: ") else [text]
        for part in parts:
            idl = part.split("\n", 1)[1] if part.startswith("IDL: ") else part
            typs.update(get_types_from_idl(idl))
        return typs
    return dict(get_types_from_msg(text, conn.msgtype))


def _from_fallback(msgtype: str, fallback: Typestore | None) -> dict[str, Any]:
    """The type and everything it uses from the default typestore."""
    if fallback is None or msgtype not in fallback.fielddefs:
        if msgtype in {"tf2_msgs/msg/TFMessage", "tf/msg/tfMessage"}:
            return dict(get_types_from_msg(_TF_MSG, msgtype))
        from replay.truth_types import DEFINITIONS

        if msgtype in DEFINITIONS and fallback is not None:  # person types (replay.truth)
            return _known_person_type(msgtype, DEFINITIONS, fallback)
        raise KeyError(f"no definition of {msgtype} in the recording or the default typestore")
    out: dict[str, Any] = {}
    todo = [msgtype]
    while todo:
        name = todo.pop()
        if name in out or name not in fallback.fielddefs:
            continue
        out[name] = fallback.fielddefs[name]
        todo.extend(_referenced(out[name]))
    return out


def _known_person_type(msgtype: str, texts: dict[str, str], fallback: Typestore
                       ) -> dict[str, Any]:
    """A person type from replay.truth_types with the types it uses (theirs or the distro's)."""
    out: dict[str, Any] = {}
    todo = [msgtype]
    while todo:
        name = todo.pop()
        if name in out:
            continue
        if name in texts:
            out.update(get_types_from_msg(texts[name], name))
            todo.extend(_referenced(out[name]))
        else:
            out.update(_from_fallback(name, fallback))
    return out


def _referenced(fielddef: Any) -> list[str]:
    """Message type names a rosbags field definition refers to."""
    names: list[str] = []

    def walk(node: Any) -> None:
        if isinstance(node, str) and "/" in node:
            names.append(node)
        elif isinstance(node, tuple | list):
            for item in node:
                walk(item)
    walk(fielddef)
    return names

