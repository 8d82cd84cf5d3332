"""Pairing scans with images, poses and truth into Frames, streamed (DESIGN 3).

One frame per scan. Its image is the image nearest in stamp within ``max_image_skew_ms``; its
pose is odometry (or tf odom->base_footprint) interpolated at the scan stamp; its truth is the
target (and the other people) interpolated at the scan stamp.

Streaming: messages arrive in log-time order; a scan waits in a small buffer until every other
stream has moved past its stamp (plus the image skew), or until the log time has moved
``LOOKAHEAD_NS`` beyond it. Buffers are pruned behind the oldest waiting scan, so memory stays
flat however long the recording is. Scans whose stamps go backwards are sorted within that
window, so non-monotonic stamps do not break pairing.
"""

from __future__ import annotations

import bisect
import contextlib
import logging
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from replay import decode
from replay.config import Clock, FramesConfig, TopicsConfig
from replay.errors import DecodeError, ReplayError, RoleError
from replay.rig import Rig, Transform, load_profile
from replay.scenario_meta import read_scenario_meta
from replay.sources import Conn, Source, normalize_name, source_for
from replay.tf_mounts import combined_edges, frames_named
from replay.types import CameraImage, Frame, Pose2D

log = logging.getLogger("replay.frames")

NS = 1_000_000_000
#: How far (log time) the reader may run ahead of a waiting scan; bounds the buffers.
LOOKAHEAD_NS = 2 * NS
#: A pose or truth sample may be held this far outside its bracket, never extrapolated further.
HOLD_NS = 200_000_000
#: Samples further apart than this are not interpolated between.
MAX_GAP_NS = 1 * NS
#: Frame buffers are pruned every this many frames (they hold a second or two of messages).
PRUNE_EVERY = 8
#: How many tf_static messages are read for the rig, and from how far into the recording.
MAX_STATIC_MESSAGES = 200
#: How many /tf messages are read to find mounts that are static there (no /tf_static).
MAX_TF_MESSAGES = 400
STATIC_WINDOW_NS = 10 * NS

DEFAULT_PROFILE = "tiago-webcam"
BASE_FRAMES = ("base_footprint", "base_link")
ODOM_FRAME = "odom"

#: Role -> accepted message types and the TIAGo / usb_cam names in order of preference.
ROLE_TYPES: dict[str, frozenset[str]] = {
    "scan": decode.SCAN_TYPES,
    "image": decode.IMAGE_TYPES,
    "camera_info": decode.CAMERA_INFO_TYPES,
    "odom": decode.ODOM_TYPES,
    "tf": decode.TF_TYPES,
    "tf_static": decode.TF_TYPES,
    "truth_target": decode.POSE_TYPES,
    "truth_others": decode.POSE_ARRAY_TYPES,
}
PREFERRED: dict[str, tuple[str, ...]] = {
    "scan": ("scan_raw", "scan"),
    "image": ("usb_cam/image_raw/compressed", "usb_cam/image_raw", "xtion/rgb/image_raw"),
    "camera_info": ("usb_cam/camera_info",),
    "odom": ("mobile_base_controller/odom", "odom"),
    "tf": ("tf",),
    "tf_static": ("tf_static",),
    "truth_target": ("ground_truth/target",),
    "truth_others": ("ground_truth/others",),
}
ROLE_NAMES = tuple(ROLE_TYPES)
TRUTH_ROLES = ("truth_target", "truth_others")


@dataclass(frozen=True)
class Roles:
    """The topic playing each role, or None."""

    scan: str | None = None
    image: str | None = None
    camera_info: str | None = None
    odom: str | None = None
    tf: str | None = None
    tf_static: str | None = None
    truth_target: str | None = None
    truth_others: str | None = None

    def as_dict(self) -> dict[str, str | None]:
        return {name: getattr(self, name) for name in ROLE_NAMES}


@dataclass(frozen=True, eq=False)
class RecordingMeta:
    """What a FrameStream knows about its recording before the first frame."""

    path: Path
    name: str  # file stem or folder name, used for runs/<name>/
    format: str  # "ros1", "ros2-sqlite3", "ros2-mcap", "db3", "mcap-ros2", "mcap-ros1"
    roles: Roles
    rig: Rig
    start_ns: int
    end_ns: int
    duration_s: float
    scan_count: int
    #: A simulated recording's ``/sim/scenario`` metadata (``replay.scenario_meta``), else {}.
    scenario: dict[str, Any] = field(default_factory=dict)


# --------------------------------------------------------------------------- roles


@dataclass(frozen=True)
class RoleResult:
    """Roles plus the problems found while choosing them (ambiguities, bad overrides)."""

    roles: Roles
    errors: dict[str, RoleError] = field(default_factory=dict)


def topics_by_name(conns: Sequence[Conn]) -> dict[str, tuple[str, str]]:
    """Normalised topic name -> (topic as recorded, message type)."""
    out: dict[str, tuple[str, str]] = {}
    for c in conns:
        out.setdefault(c.name, (c.topic, c.msgtype))
    return out


def find_roles(conns: Sequence[Conn], overrides: TopicsConfig, *, path: Path | None = None,
               fielddefs: Mapping[str, Any] | None = None) -> RoleResult:
    """Choose a topic per role by message type, TIAGo names first; overrides win (DESIGN 3).

    With the recording's type definitions (``fielddefs``), the truth roles go by name and any
    position-carrying type (replay.truth).
    """
    topics = topics_by_name(conns)
    chosen: dict[str, str | None] = {}
    errors: dict[str, RoleError] = {}
    for role, types in ROLE_TYPES.items():
        if fielddefs is not None and role in TRUTH_ROLES:
            continue
        want = getattr(overrides, role)
        if want:
            hit = topics.get(normalize_name(want))
            if hit is None:
                errors[role] = RoleError(f"{role} topic {want} is not in the recording", path=path)
            elif hit[1] not in types:
                errors[role] = RoleError(f"{role} topic {want} has type {hit[1]}, expected "
                                         f"{' or '.join(sorted(types))}", path=path)
            chosen[role] = hit[0] if hit else None
            continue
        cands = sorted(name for name, (_, t) in topics.items() if t in types)
        if role == "tf":
            cands = [c for c in cands if c != "tf_static"]
        elif role == "tf_static":
            cands = [c for c in cands if c == "tf_static"]
        pick = _pick(role, cands, chosen)
        if pick is None and len(cands) > 1:
            listed = ", ".join("/" + c for c in cands)
            errors[role] = RoleError(f"ambiguous {role} topic: candidates {listed}; choose one "
                                     f"with --topic {role}=TOPIC", path=path)
        chosen[role] = topics[pick][0] if pick else None
    if fielddefs is not None:
        from replay.truth import choose_roles

        target, others, truth_errors = choose_roles(
            conns, overrides.truth_target, overrides.truth_others, fielddefs, path=path)
        chosen.update(truth_target=target, truth_others=others)
        errors.update(truth_errors)
    return RoleResult(Roles(**chosen), errors)


def _pick(role: str, cands: list[str], chosen: dict[str, str | None]) -> str | None:
    if len(cands) == 1:
        return cands[0]
    for name in PREFERRED[role]:
        if name in cands:
            return name
    if role == "camera_info" and chosen.get("image"):
        # the camera_info beside the chosen image topic (same namespace)
        image = normalize_name(chosen["image"] or "")
        for c in cands:
            if image.startswith(c.rsplit("/", 1)[0] + "/"):
                return c
    return None


# --------------------------------------------------------------------------- rig


def static_graph(edges: Sequence[decode.TfEdge]) -> dict[str, list[tuple[str, Transform]]]:
    """Undirected graph of static transforms: frame -> [(neighbour, T neighbour->frame)]."""
    graph: dict[str, list[tuple[str, Transform]]] = {}
    for _, parent, child, tf in edges:
        graph.setdefault(parent, []).append((child, tf))
        inv_rot = tf.rotation.T
        graph.setdefault(child, []).append((parent, Transform(inv_rot, -inv_rot @ tf.translation)))
    return graph


def lookup(graph: dict[str, list[tuple[str, Transform]]], base: str, target: str
           ) -> Transform | None:
    """Compose the chain of static transforms from ``base`` to ``target`` (target in base)."""
    if base not in graph or target not in graph:
        return None
    seen = {base}
    frontier: list[tuple[str, Transform]] = [(base, Transform())]
    while frontier:
        nxt: list[tuple[str, Transform]] = []
        for frame, tf in frontier:
            if frame == target:
                return tf
            for other, edge in graph.get(frame, ()):
                if other not in seen:
                    seen.add(other)
                    nxt.append((other, tf.compose(edge)))
        frontier = nxt
    return None


def build_rig(cfg: FramesConfig, *, static_edges: Sequence[decode.TfEdge],
              camera: Any, laser_frame: str | None, camera_frame: str | None,
              tf_edges: Sequence[decode.TfEdge] = (), path: Path | None = None) -> Rig:
    """tf_static (or mounts static in /tf) + camera_info where the recording has them, the
    profile for the rest.

    An explicit ``cfg.rig`` wins over the recording. ``Rig.source`` says what was used. When the
    profile stands in for a mount although tf names that sensor's frame, a warning says so.
    """
    profile = load_profile(cfg.rig or DEFAULT_PROFILE)
    if cfg.rig:
        return profile
    graph = static_graph(static_edges)
    full = static_graph(combined_edges(static_edges, tf_edges)) if tf_edges else graph
    base = next((b for b in BASE_FRAMES if b in full), BASE_FRAMES[0])

    def mount(frame: str | None) -> tuple[Transform | None, str | None]:
        if not frame:
            return None, None
        for name, g in (("tf_static", graph), ("tf", full)):
            tf = lookup(g, base, frame)
            if tf is not None:
                return tf, name
        return None, None

    laser_tf, laser_from = mount(laser_frame)
    cam_tf, cam_from = mount(camera_frame)
    named = frames_named([*static_edges, *tf_edges])
    for what, frame, found in (("laser", laser_frame, laser_tf), ("camera", camera_frame, cam_tf)):
        if found is None and frame and frame in named:
            log.warning("%s: tf names the %s frame %s but gives no fixed transform from %s to it; "
                        "using the %s mount of %s (pass --rig to choose)", path or "recording",
                        what, frame, base, what, profile.source)
    parts: list[str] = [n for n in ("tf_static", "tf") if n in (laser_from, cam_from)]
    if camera is not None:
        parts.append("camera_info")
    if laser_tf is None or cam_tf is None or camera is None:
        parts.append(profile.source)
    if parts == [profile.source]:
        return profile
    return Rig(
        laser_in_base=laser_tf or profile.laser_in_base,
        camera_in_base=cam_tf or profile.camera_in_base,
        camera=camera or profile.camera,
        source="+".join(parts),
        laser_frame=laser_frame if laser_tf is not None and laser_frame else profile.laser_frame,
        camera_frame=camera_frame if cam_tf is not None and camera_frame else profile.camera_frame,
    )


# --------------------------------------------------------------------------- interpolation


class Track:
    """A time-sorted buffer of samples with pruning; values are tuples or arrays."""

    def __init__(self) -> None:
        self.t: list[int] = []
        self.v: list[Any] = []
        self.latest = -(2**63)
        self.ended = False

    def add(self, t: int, value: Any) -> None:
        if not self.t or t >= self.t[-1]:
            self.t.append(t)
            self.v.append(value)
        else:
            i = bisect.bisect_right(self.t, t)
            self.t.insert(i, t)
            self.v.insert(i, value)
        self.latest = max(self.latest, t)

    def prune(self, before: int) -> None:
        """Drop samples older than ``before`` but keep the last one before it (a bracket)."""
        i = bisect.bisect_left(self.t, before) - 1
        if i > 0:
            del self.t[:i]
            del self.v[:i]

    def bracket(self, t: int) -> tuple[int, int] | None:
        """Indices (i, j) of the samples around ``t`` (i == j on an exact hit or a hold)."""
        if not self.t:
            return None
        j = bisect.bisect_left(self.t, t)
        if j < len(self.t) and self.t[j] == t:
            return j, j
        if j == 0:
            return (0, 0) if self.t[0] - t <= HOLD_NS else None
        if j == len(self.t):
            return (j - 1, j - 1) if t - self.t[-1] <= HOLD_NS else None
        if self.t[j] - self.t[j - 1] > MAX_GAP_NS:
            return None
        return j - 1, j

    def nearest(self, t: int, within_ns: int) -> int | None:
        if not self.t:
            return None
        j = bisect.bisect_left(self.t, t)
        best = min((k for k in (j - 1, j) if 0 <= k < len(self.t)),
                   key=lambda k: abs(self.t[k] - t))
        return best if abs(self.t[best] - t) <= within_ns else None


def _weight(track: Track, i: int, j: int, t: int) -> float:
    return 0.0 if i == j else (t - track.t[i]) / (track.t[j] - track.t[i])


def interp_pose(track: Track, t: int) -> Pose2D | None:
    """Linear in x and y, along the shorter arc in yaw; samples are (x, y, yaw) tuples."""
    b = track.bracket(t)
    if b is None:
        return None
    i, j = b
    (x0, y0, yaw0), (x1, y1, yaw1) = track.v[i], track.v[j]
    w = _weight(track, i, j, t)
    dyaw = math.atan2(math.sin(yaw1 - yaw0), math.cos(yaw1 - yaw0))
    return Pose2D(x0 + w * (x1 - x0), y0 + w * (y1 - y0), yaw0 + w * dyaw)


# --------------------------------------------------------------------------- the stream


@dataclass
class StreamStats:
    """What the frame pass saw; ``replay info`` reports it."""

    scans: int = 0
    frames: int = 0
    with_image: int = 0
    with_pose: int = 0
    nonmonotonic_scans: int = 0  # scans whose stamp is older than an earlier scan's
    late_scans: int = 0  # ... and arrived too late to be sorted back into order
    undecodable: dict[str, int] = field(default_factory=dict)
    undecodable_images: int = 0
    skews_ms: list[float] = field(default_factory=list)  # only when collect_skews
    clock_offsets_s: list[float] = field(default_factory=list)  # header - log, scans
    collect: bool = False


@dataclass
class _Pending:
    stamp: int
    log_ns: int
    scan: Any


class FrameStream:
    """Context manager and iterable of Frame; ``.meta`` is ready once opened."""

    def __init__(self, path: str | Path, cfg: FramesConfig, *, start_s: float | None = None,
                 end_s: float | None = None, collect_stats: bool = False) -> None:
        self.path = Path(path)
        self.cfg = cfg
        self.start_s, self.end_s = start_s, end_s
        self.source: Source = source_for(self.path)
        self.stats = StreamStats(collect=collect_stats)
        self._opened = False
        self._max_scan_stamp = -(2**63)
        self.meta: RecordingMeta

    # ------------------------------------------------------------------ open
    def __enter__(self) -> FrameStream:
        self.source = self.source.__enter__()  # a folder may hand over to a stream reader
        try:
            self._open()
        except BaseException:
            self.source.close()
            raise
        self._opened = True
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.source.close()

    def _open(self) -> None:
        src = self.source
        result = find_roles(src.readable(), self.cfg.topics, path=self.path,
                            fielddefs=src.store.fielddefs)
        if "scan" in result.errors:
            raise result.errors["scan"]
        for role, err in result.errors.items():
            if getattr(self.cfg.topics, role):  # an explicit override that does not fit
                raise err
        roles = result.roles
        if roles.scan is None:
            raise RoleError("no scan topic (no sensor_msgs/LaserScan in the recording)",
                            path=self.path)
        for err in result.errors.values():
            log.warning("%s", err)
        self.roles = roles
        self.conns = {role: [c for c in src.readable() if c.topic == topic]
                      for role, topic in roles.as_dict().items() if topic}
        rig = self._rig()
        scenario = read_scenario_meta(src)
        from replay.truth import TruthFeed, plan_truth

        self.truth_plan = plan_truth(src, roles.truth_target, roles.truth_others,
                                     self.cfg.topics.truth_target)
        self.truth = TruthFeed(self.truth_plan, rig, use_header=self.cfg.clock is Clock.HEADER)
        self.source.keep_only([c for role in self._stream_roles() for c in self.conns[role]])
        self.meta = RecordingMeta(
            path=self.path, name=self.path.stem if self.path.is_file() else self.path.name,
            format=src.format, roles=roles, rig=rig, start_ns=src.start_ns, end_ns=src.end_ns,
            duration_s=src.duration_s, scan_count=sum(c.count for c in self.conns["scan"]),
            scenario=scenario,
        )

    def _stream_roles(self) -> list[str]:
        """The roles the frame pass reads (tf only for the pose when there is no odometry)."""
        return [role for role in self.conns if role not in {"camera_info", "tf_static"}
                and not (role == "tf" and "odom" in self.conns)]

    def _prefetch(self, limits: dict[str, int]) -> dict[str, list[Any]]:
        """The first decodable messages of some roles (for the rig), in one short read.

        Stops once every role has its ``limits`` (or all its messages), or ``STATIC_WINDOW_NS``
        into the recording, so the rig never costs a pass over the whole file.
        """
        out: dict[str, list[Any]] = {role: [] for role in limits}
        role_of = {id(c): role for role in limits for c in self.conns.get(role, ())}
        want = {role: min(n, sum(c.count for c in self.conns.get(role, ()))) for role, n in
                limits.items()}
        conns = [c for role in limits for c in self.conns.get(role, ())]
        if not conns:
            return out
        stop = self.source.start_ns + STATIC_WINDOW_NS
        messages = self.source.messages(conns)
        for conn, log_ns, raw in messages:
            role = role_of[id(conn)]
            if len(out[role]) < want[role]:
                try:
                    out[role].append(self.source.deserialize(raw, conn))
                except Exception:  # an undecodable message is skipped here
                    want[role] -= 1
            if log_ns > stop or all(len(out[r]) >= n for r, n in want.items()):
                break
        close = getattr(messages, "close", None)
        if close is not None:  # release the reader before the frame pass starts its own
            close()
        return out

    def _rig(self) -> Rig:
        if self.cfg.rig:
            return build_rig(self.cfg, static_edges=(), camera=None, laser_frame=None,
                             camera_frame=None)
        first = self._prefetch({"tf_static": MAX_STATIC_MESSAGES, "camera_info": 1, "scan": 1,
                                "image": 1, "tf": MAX_TF_MESSAGES})
        edges: list[decode.TfEdge] = []
        for msg in first["tf_static"]:
            edges.extend(decode.tf_message(msg))
        tf_edges: list[decode.TfEdge] = []
        for msg in first["tf"]:
            with contextlib.suppress(Exception):  # a damaged /tf message only costs its edges
                tf_edges.extend(decode.tf_message(msg))
        camera = None
        info = first["camera_info"]
        if info:
            try:
                camera = decode.camera_info(info[0])
            except DecodeError as err:
                log.warning("%s: camera_info unusable (%s); using the rig profile", self.path,
                            err.reason)
        scans, images = first["scan"], first["image"]
        laser_frame = decode.frame_name(scans[0].header.frame_id) if scans else None
        camera_frame = decode.frame_name(images[0].header.frame_id) if images else None
        if camera_frame is None and info:
            camera_frame = decode.frame_name(info[0].header.frame_id)
        return build_rig(self.cfg, static_edges=edges, camera=camera, laser_frame=laser_frame,
                         camera_frame=camera_frame, tf_edges=tf_edges, path=self.path)

    # ------------------------------------------------------------------ iterate
    def __iter__(self) -> Iterator[Frame]:
        if not self._opened:
            raise ReplayError("FrameStream used outside its with-block", path=self.path)
        return self._frames()

    def _frames(self) -> Iterator[Frame]:
        src, cfg = self.source, self.cfg
        skew_ns = round(cfg.max_image_skew_ms * 1e6)
        t0 = src.start_ns
        lo = None if self.start_s is None else t0 + int(self.start_s * NS)
        hi = None if self.end_s is None else t0 + int(self.end_s * NS)
        role_of = {id(c): role for role in self._stream_roles() for c in self.conns[role]}
        wanted = [c for conns in self.conns.values() for c in conns if id(c) in role_of]
        active = {role_of[id(c)] for c in wanted}
        tracks = {r: Track() for r in ("image", "odom", "tf", "truth_target", "truth_others")}
        pose_track = tracks["odom"] if "odom" in active else tracks["tf"]
        # what a waiting scan needs from each stream before it can be paired
        waits = [(tracks[r], skew_ns if r == "image" else 0) for r in sorted(active) if r in tracks]
        pending: list[_Pending] = []
        handlers = self._handlers(cfg.clock is Clock.HEADER, tracks, pending)
        warned: set[str] = set()
        last_emitted = -(2**63)
        index = 0

        # The stream that held the oldest scan back last time, and the stamp it must reach:
        # checked per message instead of every stream (the hot path of a replay).
        blocker: list[Any] = [None, 0]

        def ready(p: _Pending, log_now: int) -> bool:
            if log_now - p.log_ns > LOOKAHEAD_NS:
                return True
            for tr, off in waits:
                if not tr.ended and tr.latest < p.stamp + off:
                    blocker[0], blocker[1] = tr, p.stamp + off
                    return False
            blocker[0] = None
            return True

        def emit(p: _Pending) -> Frame:
            nonlocal index, last_emitted
            if p.stamp < last_emitted:
                self.stats.late_scans += 1
            last_emitted = max(last_emitted, p.stamp)
            img = self._pair_image(tracks["image"], p.stamp, skew_ns)
            pose = interp_pose(pose_track, p.stamp)
            truth = self.truth.at(p.stamp, p.scan.frame_id, pose)
            frame = Frame(index=index, stamp_ns=p.stamp, log_ns=p.log_ns, scan=p.scan, image=img,
                          pose=pose, truth=truth)
            index += 1
            self.stats.frames += 1
            self.stats.with_image += img is not None
            self.stats.with_pose += pose is not None
            return frame

        def flush(log_now: int, final: bool) -> Iterator[Frame]:
            while pending and (final or ready(pending[0], log_now)):
                p = pending.pop(0)
                if (lo is None or p.log_ns >= lo) and (hi is None or p.log_ns < hi):
                    yield emit(p)
            if index % PRUNE_EVERY == 0 or final:
                horizon = pending[0].stamp if pending else last_emitted
                keep = horizon - max(skew_ns, HOLD_NS) - MAX_GAP_NS
                for tr in tracks.values():
                    tr.prune(keep)

        log_now = t0
        deserialize = src.deserialize
        handler_of = {key: handlers[role] for key, role in role_of.items()}
        stop_ns = None if hi is None else hi + LOOKAHEAD_NS
        for conn, log_ns, raw in src.messages(wanted):
            if log_ns > log_now:
                log_now = log_ns
            if stop_ns is not None and log_ns >= stop_ns:
                break
            try:
                handler_of[id(conn)](deserialize(raw, conn), log_ns)
            except Exception as err:  # a damaged message is skipped, the replay goes on
                self.stats.undecodable[conn.topic] = self.stats.undecodable.get(conn.topic, 0) + 1
                if conn.topic not in warned:
                    warned.add(conn.topic)
                    text = err.reason if isinstance(err, ReplayError) else str(err)
                    log.warning("%s: skipping undecodable messages on %s (%s)", self.path,
                                conn.topic, " ".join(text.split())[:120])
                continue
            if pending:
                held = blocker[0]
                if (held is None or held.latest >= blocker[1]
                        or log_now - pending[0].log_ns > LOOKAHEAD_NS) and ready(pending[0],
                                                                                 log_now):
                    yield from flush(log_now, False)
        for tr in tracks.values():
            tr.ended = True
        yield from flush(log_now, True)

    def _handlers(self, use_header: bool, tracks: dict[str, Track], pending: list[_Pending]
                  ) -> dict[str, Callable[[Any, int], None]]:
        """Per role: take a deserialised message (and its log time) into the buffers."""
        stats = self.stats
        stamp_of = decode.stamp_ns

        def scan(msg: Any, log_ns: int) -> None:
            sc = decode.laser_scan(msg)
            stats.scans += 1
            if stats.collect:
                stats.clock_offsets_s.append((sc.stamp_ns - log_ns) / NS)
            p = _Pending(sc.stamp_ns if use_header else log_ns, log_ns, sc)
            if p.stamp < self._max_scan_stamp:
                stats.nonmonotonic_scans += 1
            else:
                self._max_scan_stamp = p.stamp
            i = len(pending)
            while i > 0 and pending[i - 1].stamp > p.stamp:
                i -= 1
            pending.insert(i, p)

        image_type = self.conns["image"][0].msgtype if "image" in self.conns else ""

        def image(msg: Any, log_ns: int) -> None:
            tracks["image"].add(stamp_of(msg) if use_header else log_ns, (msg, image_type))

        def odom(msg: Any, log_ns: int) -> None:
            tracks["odom"].add(stamp_of(msg) if use_header else log_ns, decode.odometry_xyyaw(msg))

        def tf(msg: Any, log_ns: int) -> None:
            for stamp, parent, child, t in decode.tf_message(msg):
                if parent == ODOM_FRAME and child in BASE_FRAMES:
                    xyyaw = (float(t.translation[0]), float(t.translation[1]), t.yaw_rad)
                    tracks["tf"].add(stamp if use_header else log_ns, xyyaw)

        return {"scan": scan, "image": image, "odom": odom, "tf": tf,
                **self.truth.handlers(tracks)}

    def _pair_image(self, track: Track, stamp: int, skew_ns: int) -> CameraImage | None:
        k = track.nearest(stamp, skew_ns)
        if k is None:
            return None
        msg, msgtype = track.v[k]
        try:
            img = decode.image(msg, msgtype, path=self.path)
        except DecodeError as err:
            self.stats.undecodable_images += 1
            (log.warning if self.stats.undecodable_images == 1 else log.debug)(
                "%s: image at %d ns is unusable (%s); frame has no image (further ones are "
                "counted, see replay info)", self.path, track.t[k], err.reason)
            return None
        if self.stats.collect:
            self.stats.skews_ms.append(abs(track.t[k] - stamp) / 1e6)
        return img


def open_frames(path: str | Path, cfg: FramesConfig, *, start_s: float | None = None,
                end_s: float | None = None) -> FrameStream:
    """Open a recording as a stream of Frames; use as ``with open_frames(...) as frames:``.

    ``start_s``/``end_s`` are seconds from the recording's first message. A truncated recording
    yields the frames read so far and logs one warning saying where it stopped. Bad input raises
    ReplayError subclasses.
    """
    return FrameStream(path, cfg, start_s=start_s, end_s=end_s)
