"""Ground truth from the messages people record: which topics, which person, which frame.

Truth may come in any message type that carries a position (DESIGN 15): geometry_msgs
PoseStamped, PointStamped, Pose, Point and PoseArray, people_msgs People and
PositionMeasurementArray, spencer_tracking_msgs TrackedPersons, and any message with a
``pose``/``position``/``point``/``pos`` field and an optional ``id``/``track_id``/``object_id``/
``name`` -- one person per message, or a list of them in a list field. The layout is read from
the type definitions the recording carries (rosbags' typestore); positions are then read by
walking the rosbags-deserialised objects, never by hand-written deserialisation.

Choices, fixed here:

* **Roles.** A topic is a truth candidate when its name contains ``ground_truth``,
  ``people_tracked``, ``person`` or ``annotation`` and its type carries a position.
  ``/ground_truth/others`` is the others topic when present; among the rest, one candidate is
  taken; with several, the best-ranked name word decides (``ground_truth``, ``annotation``,
  ``person``, ``people_tracked``) when exactly one candidate has it, else none is taken and
  ``replay info`` lists them. ``--topic truth_target=TOPIC#ID`` picks a topic and one id;
  every other id of that topic then counts as another person (``truth_others``).
* **Imported truth** (``replay annotate import``, kept in the annotation sidecar) replaces the
  truth topics, unless ``--topic truth_target`` names a topic; ``truth_target=sidecar#ID`` picks
  one of its ids.
* **The target id.** When every message has the same id (or none), that is the target. With
  several ids and no ``#ID``, the id seen most often is the target (ties: the smallest), and the
  others are the other people; ``replay info`` lists the ids and says which was chosen.
* **Stamps** come from the element's header, else the message's header, else the log time (and
  always the log time under ``--clock log``). **Frames** come from the same headers, else the
  scan's frame.
* **Into odom.** Truth in the scan's frame (or base_footprint/base_link) goes through the rig
  into the robot's base frame and then into odom through the frame's pose (odometry, or tf
  odom->base_footprint) when there is one. Without a pose it stays in the robot's base frame,
  which the scoring compares in the laser frame (odom taken to coincide with base_footprint).
  Truth already in ``odom`` is used as is; without a pose, odom is taken to coincide with
  base_footprint (as for the simulator's truth). Any other frame is taken as the scan's frame,
  and ``replay info`` says so.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from replay.errors import RoleError
from replay.frames import HOLD_NS, MAX_GAP_NS, NS, Track
from replay.rig import Rig
from replay.sources import Conn, Source, normalize_name
from replay.types import Pose2D, Truth

#: Name words that make a position-carrying topic a truth candidate, best first.
ROLE_WORDS = ("ground_truth", "annotation", "person", "people_tracked")
#: Fields that hold a position (or something holding one), in order of preference.
POSITION_FIELDS = ("pose", "position", "point", "pos")
#: Fields that hold a person's identity, in order of preference.
ID_FIELDS = ("id", "track_id", "object_id", "name")
POINT_TYPES = frozenset({"geometry_msgs/msg/Point", "geometry_msgs/msg/Point32"})
HEADER_TYPE = "std_msgs/msg/Header"
#: Types of the other roles that carry a position but are never truth.
NOT_TRUTH = frozenset({"nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseWithCovarianceStamped"})
PREFERRED_TARGET = "ground_truth/target"
PREFERRED_OTHERS = "ground_truth/others"
BASE_FRAMES = ("base_footprint", "base_link")
ODOM_FRAME = "odom"
#: ``--topic truth_target=sidecar#ID`` picks an id of the truth imported into the sidecar.
SIDECAR = "sidecar"
#: How long a burst of one-person messages of one scan may take.
BURST_NS = 50_000_000
#: Id-less people of a list message are told apart by their index, written like this.
INDEX_ID = "#{}"

FieldDefs = Mapping[str, Any]


# --------------------------------------------------------------------------- layouts


@dataclass(frozen=True)
class Layout:
    """Where a message type keeps its people: a list field (or none), position path, id field."""

    msgtype: str
    list_field: str | None
    position: tuple[str, ...]
    id_field: str | None
    header: bool  # the message has a std_msgs/Header
    element_header: bool  # each listed element has one (people_msgs/PositionMeasurement)

    def describe(self) -> str:
        where = f"{self.list_field}[]." if self.list_field else ""
        ident = f", id {self.id_field}" if self.id_field else ""
        return f"{where}{'.'.join(self.position) or '(itself)'}{ident}"


def _fields(msgtype: str, defs: FieldDefs) -> dict[str, Any]:
    entry = defs.get(msgtype)
    return dict(entry[1]) if entry else {}


def _named(node: Any) -> str | None:
    """The message type a field definition names, or None for base types and lists."""
    kind, rest = node
    return rest if getattr(kind, "name", "") == "NAME" else None


def _listed(node: Any) -> str | None:
    """The element type of a list (sequence or fixed array) of messages, or None."""
    kind, rest = node
    if getattr(kind, "name", "") in ("SEQUENCE", "ARRAY"):
        return _named(rest[0])
    return None


def _position_path(msgtype: str, defs: FieldDefs, depth: int = 0) -> tuple[str, ...] | None:
    if msgtype in POINT_TYPES:
        return ()
    if depth > 4:
        return None
    fields = _fields(msgtype, defs)
    for name in POSITION_FIELDS:
        sub = _named(fields[name]) if name in fields else None
        if sub is not None:
            rest = _position_path(sub, defs, depth + 1)
            if rest is not None:
                return (name, *rest)
    return None


def _id_field(fields: Mapping[str, Any]) -> str | None:
    for name in ID_FIELDS:
        if name in fields and getattr(fields[name][0], "name", "") == "BASE":
            return name
    return None


def layout_of(msgtype: str, defs: FieldDefs) -> Layout | None:
    """How ``msgtype`` carries people, from its definition; None when it carries no position."""
    if msgtype in NOT_TRUTH or (msgtype not in defs and msgtype not in POINT_TYPES):
        return None
    fields = _fields(msgtype, defs)
    header = HEADER_TYPE in (_named(f) for f in fields.values())
    pos = _position_path(msgtype, defs)
    if pos is not None:
        return Layout(msgtype, None, pos, _id_field(fields), header, False)
    for name, node in fields.items():
        elem = _listed(node)
        if elem is None:
            continue
        pos = _position_path(elem, defs)
        if pos is not None:
            efields = _fields(elem, defs)
            return Layout(msgtype, name, pos, _id_field(efields), header,
                          _named(efields["header"]) == HEADER_TYPE if "header" in efields
                          else False)
    return None


# --------------------------------------------------------------------------- reading people


@dataclass(frozen=True)
class Person:
    """One person in one truth message: id (None when the type has none), position, frame."""

    id: str | None
    x_m: float
    y_m: float
    stamp_ns: int
    frame_id: str


def _stamp(header: Any) -> int:
    return int(header.stamp.sec) * NS + int(getattr(header.stamp, "nanosec", 0))


def _walk(obj: Any, path: Sequence[str]) -> Any:
    for name in path:
        obj = getattr(obj, name)
    return obj


def _ident(value: Any) -> str:
    return str(value).strip() if isinstance(value, str) else str(int(value))


def people(msg: Any, layout: Layout, log_ns: int, *, use_header: bool) -> list[Person]:
    """The people of one deserialised message, with stamps and frames (module docstring)."""
    stamp, frame = log_ns, ""
    if layout.header:
        frame = normalize_name(str(msg.header.frame_id))
        if use_header:
            stamp = _stamp(msg.header)
    elements = [msg] if layout.list_field is None else list(getattr(msg, layout.list_field))
    out = []
    for k, el in enumerate(elements):
        p = _walk(el, layout.position)
        x, y = float(p.x), float(p.y)
        if not (math.isfinite(x) and math.isfinite(y)):
            continue
        if layout.id_field is not None:
            ident: str | None = _ident(getattr(el, layout.id_field))
        elif layout.list_field is not None:
            ident = INDEX_ID.format(k)
        else:
            ident = None
        s, f = stamp, frame
        if layout.element_header:
            f = normalize_name(str(el.header.frame_id)) or frame
            if use_header and (el.header.stamp.sec or el.header.stamp.nanosec):
                s = _stamp(el.header)
        out.append(Person(ident, x, y, s, f))
    return out


# --------------------------------------------------------------------------- roles


@dataclass(frozen=True)
class Candidate:
    topic: str
    msgtype: str
    layout: Layout


def split_spec(spec: str | None) -> tuple[str | None, str | None]:
    """``TOPIC#ID`` -> (topic, id); the id is None without ``#``."""
    if not spec:
        return None, None
    topic, sep, ident = spec.rpartition("#")
    if not sep:
        return spec.strip(), None
    return topic.strip(), ident.strip() or None


def candidates(conns: Sequence[Conn], defs: FieldDefs) -> list[Candidate]:
    """Truth candidates by name and type, sorted by name."""
    out: dict[str, Candidate] = {}
    for c in conns:
        name = c.name.lower()
        if c.name in out or not any(w in name for w in ROLE_WORDS):
            continue
        lay = layout_of(c.msgtype, defs)
        if lay is not None:
            out[c.name] = Candidate(c.topic, c.msgtype, lay)
    return [out[k] for k in sorted(out)]


def choose_roles(conns: Sequence[Conn], target_spec: str | None, others_spec: str | None,
                 defs: FieldDefs, *, path: Path | None = None
                 ) -> tuple[str | None, str | None, dict[str, RoleError]]:
    """(target topic, others topic, errors) by the rules of the module docstring."""
    errors: dict[str, RoleError] = {}
    by_name = {c.name: c for c in conns}
    cands = candidates(conns, defs)
    chosen: dict[str, str | None] = {}
    for role, spec in (("truth_target", target_spec), ("truth_others", others_spec)):
        topic, _ = split_spec(spec) if role == "truth_target" else (spec, None)
        if not topic:
            continue
        if role == "truth_target" and topic == SIDECAR:  # imported truth (replay.truth_import)
            chosen[role] = None
            continue
        hit = by_name.get(normalize_name(topic))
        if hit is None:
            errors[role] = RoleError(f"{role} topic {topic} is not in the recording", path=path)
        elif layout_of(hit.msgtype, defs) is None:
            errors[role] = RoleError(f"{role} topic {topic} has type {hit.msgtype}, which carries "
                                     "no pose or position", path=path)
        chosen[role] = hit.topic if hit else None
    if "truth_others" not in chosen:
        others = next((c for c in cands if normalize_name(c.topic) == PREFERRED_OTHERS), None)
        chosen["truth_others"] = others.topic if others else None
    if "truth_target" not in chosen:
        rest = [c for c in cands if c.topic != chosen["truth_others"]]
        pick = _pick_target(rest)
        if pick is None and len(rest) > 1:
            listed = ", ".join(f"/{normalize_name(c.topic)} ({c.msgtype})" for c in rest)
            errors["truth_target"] = RoleError(
                f"ambiguous truth_target topic: candidates {listed}; choose one with "
                "--topic truth_target=TOPIC[#ID]", path=path)
        chosen["truth_target"] = pick.topic if pick else None
    return chosen.get("truth_target"), chosen.get("truth_others"), errors


def _pick_target(cands: Sequence[Candidate]) -> Candidate | None:
    if len(cands) == 1:
        return cands[0]
    for c in cands:
        if normalize_name(c.topic) == PREFERRED_TARGET:
            return c
    for word in ROLE_WORDS:
        hits = [c for c in cands if word in normalize_name(c.topic).lower()]
        if len(hits) == 1:
            return hits[0]
        if hits:
            return None
    return None


# --------------------------------------------------------------------------- the plan


@dataclass(frozen=True)
class TruthPlan:
    """Which topics and ids are the truth of a recording, and why (``replay info`` shows it)."""

    target_topic: str | None = None
    target_layout: Layout | None = None
    target_id: str | None = None
    others_topic: str | None = None
    others_layout: Layout | None = None
    #: Id -> messages seen on the target topic (empty when its type has no id).
    ids: dict[str, int] = field(default_factory=dict)
    how: str = ""  # why this target id
    candidates: tuple[str, ...] = ()
    #: Truth imported into the annotation sidecar (replay.truth_import); replaces the topics.
    imported: tuple[Person, ...] = ()

    @property
    def source(self) -> str:
        return "sidecar" if self.imported else ("topics" if self.target_layout or
                                                self.others_layout else "none")

    def to_dict(self) -> dict[str, Any]:
        if self.imported:
            return {"source": "sidecar", "target": "annotation sidecar", "target_type": None,
                    "target_layout": None, "target_id": self.target_id, "ids": dict(self.ids),
                    "how": self.how, "others": "annotation sidecar" if len(self.ids) > 1 else None,
                    "candidates": list(self.candidates), "points": len(self.imported)}
        return {
            "source": self.source,
            "target": self.target_topic,
            "target_type": self.target_layout.msgtype if self.target_layout else None,
            "target_layout": self.target_layout.describe() if self.target_layout else None,
            "target_id": self.target_id, "ids": dict(self.ids), "how": self.how,
            "others": self.others_topic or (self.target_topic if len(self.ids) > 1 else None),
            "candidates": list(self.candidates),
        }


def plan_truth(src: Source, target_topic: str | None, others_topic: str | None,
               target_spec: str | None) -> TruthPlan:
    """The truth plan of an opened source; reads the target topic once when its people have ids.

    The read is of that topic only and keeps just a count per id, so memory stays flat.
    """
    defs = src.store.fielddefs
    cands = tuple(f"/{normalize_name(c.topic)} ({c.msgtype})"
                  for c in candidates(src.readable(), defs))
    _, want = split_spec(target_spec)
    spec_topic = split_spec(target_spec)[0]
    imported = _imported(src.path) if spec_topic in (None, SIDECAR) else None
    if imported:
        counts = Counter(p.id for p in imported if p.id is not None)
        target, how = _choose_target(counts, want, "the annotation sidecar", SIDECAR)
        return TruthPlan(target_id=target, ids=_sorted_ids(counts), how=how, candidates=cands,
                         imported=tuple(imported))
    if target_topic is None and others_topic is None:
        return TruthPlan(candidates=cands)
    tconns = [c for c in src.readable() if c.topic == target_topic]
    tlay = layout_of(tconns[0].msgtype, defs) if tconns else None
    oconns = [c for c in src.readable() if c.topic == others_topic]
    olay = layout_of(oconns[0].msgtype, defs) if oconns else None
    ids: Counter[str] = Counter()
    if tlay is not None and (tlay.id_field is not None or tlay.list_field is not None):
        messages = src.messages(tconns)
        for conn, log_ns, raw in messages:
            try:
                msg = src.deserialize(raw, conn)
            except Exception:  # counted again (and reported) by the frame pass
                continue
            ids.update({p.id for p in people(msg, tlay, log_ns, use_header=False)
                        if p.id is not None})
        close = getattr(messages, "close", None)
        if close is not None:
            close()
    target, how = _choose_target(ids, want, "the topic", str(target_topic))
    if not ids and want is None:
        how = "the type has no id: every message is the target" if tlay else ""
    return TruthPlan(target_topic, tlay, target, others_topic, olay, _sorted_ids(ids), how, cands)


def _choose_target(ids: Counter[str], want: str | None, where: str, topic: str
                   ) -> tuple[str | None, str]:
    """The target id and why (module docstring)."""
    if want is not None:
        return want, f"chosen with #{want}" + ("" if want in ids else f" (never seen in {where})")
    if len(ids) == 1:
        return next(iter(ids)), "the only id"
    if not ids:
        return None, "no ids: every position is the target"
    target = sorted(ids.items(), key=lambda kv: (-kv[1], _id_key(kv[0])))[0][0]
    return target, (f"the id seen most often ({ids[target]} of {sum(ids.values())} positions); "
                    f"choose another with --topic truth_target={topic}#ID")


def _sorted_ids(ids: Counter[str]) -> dict[str, int]:
    return dict(sorted(ids.items(), key=lambda kv: _id_key(kv[0])))


def _imported(recording: Path) -> list[Person] | None:
    from replay.truth_import import sidecar_points

    points = sidecar_points(recording)
    if not points:
        return None
    return [Person(p.get("id"), float(p["x_m"]), float(p["y_m"]), int(p["t_ns"]),
                   str(p.get("frame", ""))) for p in points]


def _id_key(ident: str) -> tuple[int, float, str]:
    try:
        return (0, float(ident), ident)
    except ValueError:
        return (1, 0.0, ident)


# --------------------------------------------------------------------------- the feed


@dataclass
class TruthStats:
    """What the frame pass did with the truth (``replay info``)."""

    frames: Counter[str] = field(default_factory=Counter)  # frame id as recorded -> people
    into: Counter[str] = field(default_factory=Counter)  # how truth reached the frame
    header_stamps: bool = False
    with_truth: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {"frames": {k or "(none)": v for k, v in sorted(self.frames.items())},
                "into": dict(sorted(self.into.items())),
                "stamps": "header" if self.header_stamps else "log time",
                "frames_with_truth": self.with_truth}


class TruthFeed:
    """Buffers truth people per id while streaming and gives each frame its Truth.

    The frame pass's own buffers for the truth roles only receive a marker per message (so that
    it waits for and prunes them as before); the people live in one buffer per id here.
    """

    def __init__(self, plan: TruthPlan, rig: Rig, *, use_header: bool) -> None:
        self.plan = plan
        self.rig = rig
        self.use_header = use_header
        self.target = Track()
        self.others: dict[str, Track] = {}
        self.stats = TruthStats()
        for p in plan.imported:  # a few floats per scan: held whole, like the sidecar itself
            if plan.target_id is None or p.id == plan.target_id:
                self.target.add(p.stamp_ns, p)
            else:
                self._other(p, "i")

    def handlers(self, tracks: Mapping[str, Track]) -> dict[str, Callable[[Any, int], None]]:
        """Per truth role: take a deserialised message (and its log time)."""
        plan = self.plan

        def target(msg: Any, log_ns: int) -> None:
            if plan.target_layout is None or plan.imported:  # the sidecar's truth is used
                tracks["truth_target"].add(log_ns, None)
                return
            found = people(msg, plan.target_layout, log_ns, use_header=self.use_header)
            tracks["truth_target"].add(self._stamp(found, log_ns), None)
            for p in found:
                if plan.target_id is None or p.id == plan.target_id:
                    self.target.add(p.stamp_ns, p)
                else:
                    self._other(p, "t")

        def others(msg: Any, log_ns: int) -> None:
            if plan.others_layout is None or plan.imported:
                tracks["truth_others"].add(log_ns, None)
                return
            found = people(msg, plan.others_layout, log_ns, use_header=self.use_header)
            tracks["truth_others"].add(self._stamp(found, log_ns), None)
            for p in found:
                self._other(p, "o")

        return {"truth_target": target, "truth_others": others}

    def _stamp(self, found: Sequence[Person], log_ns: int) -> int:
        if found and found[0].stamp_ns != log_ns:
            self.stats.header_stamps = True
        # A little behind: a scan waits for truth a bit past its stamp, by when every person of
        # that stamp has arrived (some topics publish one message per person, in a burst).
        return (found[0].stamp_ns if found else log_ns) - BURST_NS

    def _other(self, p: Person, prefix: str) -> None:
        key = f"{prefix}:{p.id}"
        tr = self.others.get(key)
        if tr is None:
            tr = self.others[key] = Track()
        tr.add(p.stamp_ns, p)

    def at(self, stamp_ns: int, scan_frame: str, pose: Pose2D | None) -> Truth | None:
        """The truth at a frame stamp in odom (or the base frame without a pose), or None."""
        target = self._xy(self.target, stamp_ns, scan_frame, pose)
        xs: list[tuple[float, float]] = []
        ids: list[str] = []
        stale = []
        for key, tr in self.others.items():
            xy = self._xy(tr, stamp_ns, scan_frame, pose)
            if xy is not None:
                xs.append(xy)
                ids.append(key.split(":", 1)[1])
            elif tr.t and tr.t[-1] < stamp_ns - MAX_GAP_NS - HOLD_NS - 4 * NS:
                stale.append(key)
        for key in stale:  # people gone for a while: drop their buffers, memory stays flat
            del self.others[key]
        self._prune(stamp_ns)
        if target is None and not xs:
            return None
        self.stats.with_truth += 1
        others = np.asarray(xs, dtype=np.float64).reshape(-1, 2)
        return Truth(target, others, tuple(ids))

    def _prune(self, stamp_ns: int) -> None:
        keep = stamp_ns - MAX_GAP_NS - HOLD_NS - 4 * NS  # late scans may still ask a bit back
        self.target.prune(keep)
        for tr in self.others.values():
            tr.prune(keep)

    def _xy(self, tr: Track, stamp_ns: int, scan_frame: str, pose: Pose2D | None
            ) -> tuple[float, float] | None:
        b = tr.bracket(stamp_ns)
        if b is None:
            return None
        i, j = b
        a, c = tr.v[i], tr.v[j]
        w = 0.0 if i == j else (stamp_ns - tr.t[i]) / (tr.t[j] - tr.t[i])
        near = a if w <= 0.5 else c
        x, y = a.x_m + w * (c.x_m - a.x_m), a.y_m + w * (c.y_m - a.y_m)
        return self._into(x, y, near.frame_id, scan_frame, pose)

    def _into(self, x: float, y: float, frame: str, scan_frame: str, pose: Pose2D | None
              ) -> tuple[float, float] | None:
        self.stats.frames[frame] += 1
        if frame == ODOM_FRAME:
            self.stats.into["odom" if pose is not None
                            else "odom, no pose: taken as the robot frame"] += 1
            return (x, y)
        if frame in BASE_FRAMES:
            base = np.array([[x, y]])
            how = frame
        else:
            base = self.rig.laser_to_base(np.array([[x, y]]))[:, :2]
            if not frame:
                how = "no frame: the scan's frame"
            elif frame in (scan_frame, self.rig.laser_frame):
                how = "the scan's frame"
            else:
                how = f"unknown frame {frame}: taken as the scan's frame"
        if pose is None:
            self.stats.into[f"{how} -> robot frame (no odometry or tf)"] += 1
            return (float(base[0, 0]), float(base[0, 1]))
        self.stats.into[f"{how} -> odom through the pose"] += 1
        xy = pose.to_odom(base)[0]
        return (float(xy[0]), float(xy[1]))



# --------------------------------------------------------------------------- reporting


def truth_info(plan: TruthPlan, stats: TruthStats) -> dict[str, Any] | None:
    """The ``truth`` block of ``replay info --json``; None when the recording has no truth."""
    if plan.target_topic is None and plan.others_topic is None and not plan.candidates:
        return None
    out = {**plan.to_dict(), **stats.to_dict()}
    if plan.imported:
        out["stamps"] = "the imported file"
    return out


def truth_lines(block: Mapping[str, Any] | None) -> list[str]:
    """The human lines of ``replay info`` for a truth block."""
    if not block:
        return []
    out = []
    if block.get("target"):
        ident = block.get("target_id")
        what = (f"{block['target_type']}: {block['target_layout']}" if block.get("target_type")
                else f"{block.get('points')} imported points")
        out.append(f"target {block['target']}{'#' + str(ident) if ident is not None else ''} "
                   f"({what})"
                   + (f"; {block['how']}" if block.get("how") else ""))
    ids = block.get("ids") or {}
    if len(ids) > 1:
        shown = ", ".join(f"{k} ({v})" for k, v in list(ids.items())[:12])
        more = f" and {len(ids) - 12} more" if len(ids) > 12 else ""
        out.append(f"ids (messages): {shown}{more}")
    if block.get("others"):
        out.append(f"others {block['others']}")
    if len(block.get("candidates") or []) > 1 or not block.get("target"):
        out.append("candidates: " + ", ".join(block.get("candidates") or []))
    if block.get("into"):
        out.append("into: " + "; ".join(f"{k} ({v})" for k, v in block["into"].items())
                   + f"; stamps from {block['stamps']}")
    return out
