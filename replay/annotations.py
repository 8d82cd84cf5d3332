"""Sidecar annotation files (DESIGN 8): load, validate, and safe read-modify-write.

A recording ``R`` (a bag file, or a bag folder) has its annotations in ``R.annotations.json``
beside it (for a folder ``bags/run1/`` that is ``bags/run1.annotations.json``; for a file
``x.mcap`` it is ``x.mcap.annotations.json``). Schema ``replay.annotations/1``::

    {
      "schema": "replay.annotations/1",
      "recording": {"path": "bags/run1", "sha256": "<replay.manifest.recording_hash>"},
      "events": [
        {"id": "3f2a9c1b7d4e", "tracker": "mil", "kind": "false_positive",
         "t_ns": 1700000012300000000, "t_end_ns": 1700000014000000000,
         "note": "jumped onto the table leg", "source": "cli",
         "created": "2026-01-01T12:00:00+00:00"}
      ]
    }

``t_ns`` / ``t_end_ns`` are absolute nanoseconds on the frame-stamp clock (the ``ros_time``
timeline in Rerun, ``stamp_ns`` in the per-frame tables). ``t_end_ns`` is null for a point event.
``tracker`` ``"*"`` applies to every tracker.

Safety: every change takes an exclusive ``fcntl.flock`` on the sidecar's folder (no lock file),
reads and validates the current file, applies the change, keeps the previous version as
``R.annotations.json.bak`` and writes the new one atomically (temp file, fsync, rename). So two
concurrent writers lose no event, a file that fails validation is never overwritten (the change
is refused with AnnotationError), and a sidecar whose recording hash differs from the recording's
is refused unless ``force=True`` (the new file then records the current hash).
"""

from __future__ import annotations

import contextlib
import datetime as dt
import enum
import fcntl
import json
import os
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from replay.atomic import atomic_write_bytes
from replay.errors import AnnotationError

SCHEMA = "replay.annotations/1"
SUFFIX = ".annotations.json"
SOURCES = ("cli", "notebook", "auto")


class Kind(enum.StrEnum):
    FALSE_POSITIVE = "false_positive"
    LOST = "lost"
    OK = "ok"
    NOTE = "note"
    CANDIDATE = "candidate"


@dataclass(frozen=True)
class AnnotationEvent:
    """One annotated moment or span of one tracker's run."""

    id: str
    tracker: str
    kind: Kind
    t_ns: int
    t_end_ns: int | None
    note: str
    source: str
    created: str

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["kind"] = str(self.kind)
        return d


_FIELDS: dict[str, tuple[type, ...]] = {
    "id": (str,), "tracker": (str,), "kind": (str,), "t_ns": (int,), "t_end_ns": (int, type(None)),
    "note": (str,), "source": (str,), "created": (str,),
}


def now_iso() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


def new_event(tracker: str, kind: Kind | str, t_ns: int, t_end_ns: int | None = None, *,
              note: str = "", source: str = "cli") -> AnnotationEvent:
    """A fresh event with a random id and the current UTC time; validated."""
    ev = AnnotationEvent(id=uuid.uuid4().hex[:12], tracker=tracker, kind=Kind.FALSE_POSITIVE,
                         t_ns=int(t_ns), t_end_ns=None if t_end_ns is None else int(t_end_ns),
                         note=note, source=source, created=now_iso())
    return _event_from_dict({**ev.to_dict(), "kind": str(kind)}, where="new event")


def sidecar_path(recording: Path) -> Path:
    """``<recording>.annotations.json``, beside the file or beside the bag folder."""
    p = Path(recording)
    return p.with_name(p.name + SUFFIX)


# --------------------------------------------------------------------------- validation


def _event_from_dict(d: Any, *, where: str) -> AnnotationEvent:
    if not isinstance(d, Mapping):
        raise AnnotationError(f"{where}: an event must be an object")
    for key, types in _FIELDS.items():
        if key not in d:
            raise AnnotationError(f"{where}: missing {key!r}")
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, types):
            raise AnnotationError(f"{where}: {key!r} has the wrong type ({type(v).__name__})")
    try:
        kind = Kind(d["kind"])
    except ValueError as err:
        raise AnnotationError(
            f"{where}: unknown kind {d['kind']!r} (known: {', '.join(k.value for k in Kind)})"
        ) from err
    if d["source"] not in SOURCES:
        raise AnnotationError(
            f"{where}: unknown source {d['source']!r} (known: {', '.join(SOURCES)})")
    if not d["id"]:
        raise AnnotationError(f"{where}: empty id")
    if d["t_end_ns"] is not None and d["t_end_ns"] < d["t_ns"]:
        raise AnnotationError(f"{where}: t_end_ns is before t_ns")
    return AnnotationEvent(id=d["id"], tracker=d["tracker"], kind=kind, t_ns=d["t_ns"],
                           t_end_ns=d["t_end_ns"], note=d["note"], source=d["source"],
                           created=d["created"])


@dataclass(frozen=True)
class AnnotationFile:
    """A parsed, validated sidecar."""

    recording_path: str
    recording_sha256: str | None
    events: tuple[AnnotationEvent, ...]
    #: Imported ground truth (replay.truth_import), kept through every change; None: none.
    truth: Mapping[str, Any] | None = None

    def to_json(self) -> str:
        doc: dict[str, Any] = {
            "schema": SCHEMA,
            "recording": {"path": self.recording_path, "sha256": self.recording_sha256},
            "events": [e.to_dict() for e in sorted(self.events, key=lambda e: (e.t_ns, e.id))],
        }
        if self.truth is not None:
            doc["truth"] = self.truth
        return json.dumps(doc, indent=2, sort_keys=False) + "\n"


def parse_sidecar(raw: bytes, *, path: Path) -> AnnotationFile:
    """Validate a sidecar's bytes against ``replay.annotations/1`` (AnnotationError names it)."""
    try:
        doc = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise AnnotationError(f"not valid JSON ({err})", path=path) from err
    try:
        if not isinstance(doc, dict):
            raise AnnotationError("the top level must be an object")
        if doc.get("schema") != SCHEMA:
            raise AnnotationError(f"schema is {doc.get('schema')!r}, expected {SCHEMA!r}")
        rec = doc.get("recording")
        if not isinstance(rec, dict) or not isinstance(rec.get("path"), str):
            raise AnnotationError("'recording' must be an object with a string 'path'")
        sha = rec.get("sha256")
        if sha is not None and not isinstance(sha, str):
            raise AnnotationError("'recording.sha256' must be a string or null")
        items = doc.get("events")
        if not isinstance(items, list):
            raise AnnotationError("'events' must be a list")
        events = tuple(_event_from_dict(d, where=f"events[{i}]") for i, d in enumerate(items))
        ids = [e.id for e in events]
        if len(set(ids)) != len(ids):
            raise AnnotationError("duplicate event ids")
        truth = doc.get("truth")
        if truth is not None:
            from replay.truth_import import check_truth

            check_truth(truth)
    except AnnotationError as err:
        raise AnnotationError(err.reason, path=path) from err
    return AnnotationFile(rec["path"], sha, events, truth)


def read_sidecar(recording: Path) -> AnnotationFile | None:
    """The validated sidecar of ``recording``, or None when there is none."""
    side = sidecar_path(recording)
    try:
        raw = side.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as err:
        raise AnnotationError(f"cannot read ({err.strerror})", path=side) from err
    return parse_sidecar(raw, path=side)


def load_annotations(recording: Path) -> list[AnnotationEvent]:
    """All events of ``recording``'s sidecar sorted by time; [] when there is no sidecar."""
    f = read_sidecar(Path(recording))
    return [] if f is None else sorted(f.events, key=lambda e: (e.t_ns, e.id))


# --------------------------------------------------------------------------- safe updates


@contextlib.contextmanager
def _locked(side: Path) -> Iterator[None]:
    """An exclusive lock on the sidecar's folder: it serialises every change to the sidecars
    there and leaves no lock file behind."""
    side.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(side.parent, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def _update(recording: Path, change: Callable[[list[AnnotationEvent]], list[AnnotationEvent]], *,
            force: bool, truth: Callable[[Any], Any] | None = None) -> list[AnnotationEvent]:
    """Locked read-validate-change-write of ``recording``'s sidecar; returns the new event list."""
    from replay.manifest import recording_hash

    recording = Path(recording)
    side = sidecar_path(recording)
    current = recording_hash(recording)
    with _locked(side):
        raw: bytes | None
        try:
            raw = side.read_bytes()
        except FileNotFoundError:
            raw = None
        events: list[AnnotationEvent] = []
        old_truth = None
        if raw is not None:
            old = parse_sidecar(raw, path=side)  # invalid -> raises, file untouched
            if old.recording_sha256 not in (None, current) and not force:
                raise AnnotationError(
                    f"recorded sha256 {old.recording_sha256[:12]}... does not match the recording "
                    f"({current[:12]}...); pass --force to write anyway", path=side)
            events = list(old.events)
            old_truth = old.truth
        new_events = change(events)
        doc = AnnotationFile(str(recording), current, tuple(new_events),
                             truth(old_truth) if truth is not None else old_truth)
        if raw is not None:
            atomic_write_bytes(side.with_name(side.name + ".bak"), raw)
        atomic_write_bytes(side, doc.to_json().encode("utf-8"))
        return sorted(new_events, key=lambda e: (e.t_ns, e.id))


def add_annotations(recording: Path, events: Sequence[AnnotationEvent], *,
                    force: bool = False, skip_existing: bool = False) -> list[AnnotationEvent]:
    """Append ``events`` to ``recording``'s sidecar (created if absent); returns all events.

    With ``skip_existing`` an event whose id is already there is left out (derived ids, as
    suggestions have, make adding idempotent); otherwise a colliding id is replaced.
    """

    def change(cur: list[AnnotationEvent]) -> list[AnnotationEvent]:
        ids = {e.id for e in cur}
        added = []
        for ev in events:
            if skip_existing and ev.id in ids:
                continue
            while ev.id in ids:  # only on a collision of random ids
                ev = replace(ev, id=uuid.uuid4().hex[:12])
            ids.add(ev.id)
            added.append(ev)
        return cur + added

    return _update(recording, change, force=force)


def remove_annotation(recording: Path, event_id: str, *, force: bool = False) -> AnnotationEvent:
    """Remove one event by id (a unique id prefix is accepted); returns the removed event."""
    removed: list[AnnotationEvent] = []

    def change(cur: list[AnnotationEvent]) -> list[AnnotationEvent]:
        hits = [e for e in cur if e.id == event_id] or [e for e in cur if e.id.startswith(event_id)]
        if len(hits) != 1:
            why = "no event" if not hits else f"{len(hits)} events"
            raise AnnotationError(f"{why} with id {event_id!r}", path=sidecar_path(recording))
        removed.append(hits[0])
        return [e for e in cur if e is not hits[0]]

    if read_sidecar(Path(recording)) is None:
        raise AnnotationError("no annotation file", path=sidecar_path(recording))
    _update(recording, change, force=force)
    return removed[0]


def set_truth(recording: Path, truth: Mapping[str, Any] | None, *, force: bool = False) -> None:
    """Replace the imported truth of ``recording``'s sidecar (same safety rules as events)."""
    _update(recording, lambda cur: cur, force=force, truth=lambda _old: truth)


# --------------------------------------------------------------------------- time helpers


def is_absolute_time(text: str) -> bool:
    """Whether ``text`` is an absolute time (``<int>ns`` or 16+ digits), needing no start."""
    s = text.strip()
    return s.endswith("ns") or (s.isdigit() and len(s) >= 16)


def parse_time_ns(text: str, start_ns: int) -> int:
    """``"12.3"`` (seconds from the recording start) or ``"1700000012300000000ns"`` / a bare
    integer of at least 16 digits (absolute nanoseconds) -> absolute ns."""
    s = text.strip()
    try:
        if s.endswith("ns"):
            return int(s[:-2])
        if s.isdigit() and len(s) >= 16:
            return int(s)
        return start_ns + round(float(s) * 1e9)
    except (ValueError, OverflowError) as err:
        raise AnnotationError(f"bad time {text!r}: use seconds from the start or <int>ns") from err


@dataclass
class ViewerCursor:
    """The time cursor and selection of a Rerun notebook viewer, fed by ``Viewer.on_event``.

    ``rerun.notebook.TimeUpdateEvent`` carries only ``time``; the timeline comes from the last
    ``TimelineChangeEvent``. On the ``ros_time`` timeline ``time`` is ns since the epoch (a
    float, so exact to about 0.3 us); on the ``frame`` timeline it is the frame index, mapped to
    a stamp through ``frame_stamps_ns`` (a run table's ``stamp_ns`` column).
    """

    timeline: str = "ros_time"
    time: float | None = None
    frame_stamps_ns: Sequence[int] = ()
    selection: tuple[str, ...] = ()

    def update(self, event: Any) -> None:
        """Take in one viewer event (an ``rerun.notebook`` event object or a plain mapping)."""
        get = _getter(event)
        kind = get("type", None)
        if get("timeline", None) is not None:
            self.timeline = str(get("timeline", None))
        if get("time", None) is not None and kind in (None, "time_update", "timeline_change"):
            self.time = float(get("time", None))
        if kind == "selection_change":
            self.selection = tuple(
                str(_getter(it)("entity_path", "")) for it in (get("items", None) or ())
                if _getter(it)("entity_path", None))

    def t_ns(self) -> int:
        """The cursor as an absolute stamp in ns; AnnotationError when it cannot be known."""
        if self.time is None:
            raise AnnotationError("the viewer has not reported a time cursor yet")
        if self.timeline == "frame":
            i = round(self.time)
            if not 0 <= i < len(self.frame_stamps_ns):
                raise AnnotationError(f"frame {i} is outside the run's {len(self.frame_stamps_ns)}"
                                      " frames")
            return int(self.frame_stamps_ns[i])
        if self.timeline != "ros_time":
            raise AnnotationError(f"the time cursor is on timeline {self.timeline!r}; "
                                  "switch to ros_time or frame")
        return round(self.time)

    def selected_tracker(self, trackers: Sequence[str]) -> str | None:
        """A tracker named in the selected entity paths (``world/<t>/...``, ``lrf/<t>/...``)."""
        for path in self.selection:
            for part in path.strip("/").split("/"):
                if part in trackers:
                    return part
        return None

    def mark(self, recording: Path, *, tracker: str, kind: Kind | str = Kind.FALSE_POSITIVE,
             note: str = "", force: bool = False) -> AnnotationEvent:
        """Save an annotation at the cursor through :func:`add_annotations`."""
        ev = new_event(tracker, kind, self.t_ns(), note=note, source="notebook")
        add_annotations(Path(recording), [ev], force=force)
        return ev


def _getter(obj: Any) -> Callable[[str, Any], Any]:
    def get(key: str, default: Any = None) -> Any:
        if isinstance(obj, Mapping):
            return obj.get(key, default)
        return getattr(obj, key, default)

    return get


def mark_from_viewer_event(recording: Path, event: Any, *, tracker: str,
                           kind: Kind | str = Kind.FALSE_POSITIVE, note: str = "",
                           timeline: str = "ros_time", force: bool = False) -> AnnotationEvent:
    """Save an annotation at the time carried by one Rerun notebook viewer event.

    ``event`` is what ``rerun.notebook.Viewer.on_event`` hands its callback (a
    ``TimeUpdateEvent`` or ``TimelineChangeEvent``), or a mapping with ``time`` and optionally
    ``timeline``; ``timeline`` says which timeline the time is on when the event does not.
    """
    cursor = ViewerCursor(timeline=timeline)
    cursor.update(event)
    if cursor.time is None:
        raise AnnotationError("the viewer event carries no time cursor")
    return cursor.mark(recording, tracker=tracker, kind=kind, note=note, force=force)
