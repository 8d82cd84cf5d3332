"""What is in a recording: topics, roles, scan and image geometry, sync, clock, rig, problems.

``recording_info`` is the library behind ``replay info``; its ``to_dict()`` is the documented,
stable ``--json`` output (DESIGN 11):

- ``path``, ``format`` (ros1, ros2-sqlite3, ros2-mcap, db3, mcap-ros2, mcap-ros1),
  ``duration_s``, ``message_count``;
- ``topics``: ``[{name, type, count, rate_hz}]`` (rate null below two messages);
- ``roles``: role -> topic as recorded, or null;
- ``scan``: ``beams``, ``angle_min``, ``angle_max``, ``range_min``, ``range_max``,
  ``invalid_fraction`` (share of returns that are NaN after decoding), plus ``angle_increment``
  and ``frame_id``; null without a scan topic;
- ``image``: ``encoding``, and ``width``/``height`` when the first paired image decodes;
- ``sync``: ``median_skew_ms``, ``max_skew_ms`` (scan to paired image), ``image_share`` (share
  of scans with an image), ``max_image_skew_ms`` (the limit used);
- ``clock``: ``offset_median_s`` (scan header stamp minus log time, median), ``mode``;
- ``rig_source`` (e.g. "tf_static+camera_info", "profile:tiago-webcam"), ``rig`` (a summary);
- ``truth``: the truth topics, type and layout, the ids seen and the target id with why it was
  chosen, the candidates, the frames truth was recorded in and how it reached odom (or the robot
  frame), the stamp source (replay.truth); null without truth or scans;
- ``frames`` (count), ``problems`` (one sentence each).

Non-finite numbers are written as null. Problems a user should know about are reported, not
raised: only input that cannot be read at all (missing path, not a recording) raises.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from replay.config import FramesConfig
from replay.errors import DecodeError, RoleError
from replay.frames import FrameStream, RoleResult, find_roles
from replay.jsonable import jsonable
from replay.sources import Source, source_for
from replay.truth import truth_info

log = logging.getLogger("replay.info")

NS = 1_000_000_000
CLOCK_OFFSET_LIMIT_S = 1.0


@dataclass(frozen=True)
class TopicInfo:
    name: str
    type: str
    count: int
    rate_hz: float | None


@dataclass
class RecordingInfo:
    """Everything ``replay info`` prints; keys of ``to_dict`` follow DESIGN 11."""

    path: str
    format: str
    duration_s: float
    message_count: int
    topics: list[TopicInfo]
    roles: dict[str, str | None]
    scan: dict[str, Any] | None = None
    image: dict[str, Any] | None = None
    sync: dict[str, Any] | None = None
    clock: dict[str, Any] | None = None
    rig_source: str | None = None
    rig: dict[str, Any] | None = None
    frames: int = 0
    problems: list[str] = field(default_factory=list)
    truth: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        return jsonable({
            "path": self.path, "format": self.format, "duration_s": round(self.duration_s, 6),
            "message_count": self.message_count,
            "topics": [vars(t) for t in self.topics],
            "roles": self.roles, "scan": self.scan, "image": self.image, "sync": self.sync,
            "clock": self.clock, "rig_source": self.rig_source, "rig": self.rig,
            "frames": self.frames, "problems": self.problems, "truth": self.truth,
        })


def _topics(src: Source) -> list[TopicInfo]:
    grouped: dict[str, list[Any]] = {}
    for c in src.connections:
        grouped.setdefault(c.topic, []).append(c)
    out = []
    duration = src.duration_s
    for name in sorted(grouped):
        conns = grouped[name]
        count = sum(c.count for c in conns)
        types = sorted({c.msgtype for c in conns})
        rate = round((count - 1) / duration, 3) if count > 1 and duration > 0 else None
        out.append(TopicInfo(name, " | ".join(types), count, rate))
    return out


def _median(values: list[float]) -> float | None:
    return float(np.median(values)) if values else None


def recording_info(path: str | Path, cfg: FramesConfig | None = None) -> RecordingInfo:
    """Gather what ``replay info`` shows; one pass over the frames, streamed."""
    cfg = cfg or FramesConfig()
    p = Path(path)
    with source_for(p) as src:
        info = RecordingInfo(
            path=str(p), format=src.format, duration_s=src.duration_s,
            message_count=src.message_count, topics=_topics(src), roles={},
        )
        result = find_roles(src.readable(), cfg.topics, path=p, fielddefs=src.store.fielddefs)
        info.problems.extend(f"skipped topic {t}: {why}" for t, why in src.skipped.items())
        if src.truncated:
            info.problems.append(src.truncated)
    info.roles = result.roles.as_dict()
    info.problems.extend(err.reason for err in result.errors.values())
    if result.roles.scan is None and "scan" not in result.errors:
        info.problems.append("no scan topic (no sensor_msgs/LaserScan in the recording)")
    if "scan" not in result.errors and result.roles.scan is not None:
        _frame_pass(p, cfg, info)
    _role_problems(result, info)
    return info


def _frame_pass(p: Path, cfg: FramesConfig, info: RecordingInfo) -> None:
    beams = invalid = 0
    first_image = None
    try:
        stream = FrameStream(p, cfg, collect_stats=True)
        with stream:
            info.rig_source = stream.meta.rig.source
            info.rig = stream.meta.rig.summary()
            for frame in stream:
                sc = frame.scan
                if info.scan is None:
                    info.scan = {
                        "beams": int(sc.ranges_m.size), "angle_min": sc.angle_min,
                        "angle_max": sc.angle_min + sc.angle_increment * max(sc.ranges_m.size - 1,
                                                                             0),
                        "angle_increment": sc.angle_increment, "range_min": sc.range_min,
                        "range_max": sc.range_max, "frame_id": sc.frame_id,
                    }
                beams += sc.ranges_m.size
                invalid += int(np.count_nonzero(~np.isfinite(sc.ranges_m)))
                if first_image is None and frame.image is not None:
                    first_image = frame.image
            stats = stream.stats
            stopped = stream.source.stats.stopped
            info.truth = truth_info(stream.truth_plan, stream.truth.stats)
    except RoleError as err:
        if err.reason not in info.problems:  # find_roles already reported it
            info.problems.append(err.reason)
        return
    info.frames = stats.frames
    if info.scan is not None:
        info.scan["invalid_fraction"] = round(invalid / beams, 6) if beams else None
    if first_image is not None:
        info.image = {"encoding": first_image.encoding}
        try:
            bgr = first_image.bgr
            info.image.update(width=int(bgr.shape[1]), height=int(bgr.shape[0]))
        except DecodeError as err:
            info.problems.append(f"image undecodable: {err.reason}")
    info.sync = {
        "median_skew_ms": _round(_median(stats.skews_ms)),
        "max_skew_ms": _round(max(stats.skews_ms) if stats.skews_ms else None),
        "image_share": round(stats.with_image / stats.frames, 4) if stats.frames else 0.0,
        "max_image_skew_ms": cfg.max_image_skew_ms,
    }
    offset = _median(stats.clock_offsets_s)
    info.clock = {"offset_median_s": _round(offset), "mode": cfg.clock.value}
    if offset is not None and abs(offset) > CLOCK_OFFSET_LIMIT_S:
        info.problems.append(f"header stamps and log times differ by {offset:.2f} s (median); "
                             "consider --clock log")
    if stopped and not any(p.startswith("truncated after") for p in info.problems):
        last = (stream.source.stats.last_log_ns or 0) - stream.source.start_ns
        info.problems.append(f"truncated after {last / NS:.1f} s "
                             f"({stream.source.stats.messages} messages): {stopped}")
    if stats.nonmonotonic_scans:
        info.problems.append(f"non-monotonic scan stamps: {stats.nonmonotonic_scans} scans older "
                             "than an earlier one (sorted within the look-ahead window)")
    for topic, n in stats.undecodable.items():
        info.problems.append(f"{n} undecodable messages on {topic} (skipped)")
    if stats.undecodable_images:
        info.problems.append(f"{stats.undecodable_images} paired images unusable (empty or "
                             "undecodable)")
    if stats.frames and not stats.with_pose and (info.roles.get("odom") or info.roles.get("tf")):
        info.problems.append("no frame has a pose (no odometry or tf odom->base_footprint near "
                             "the scan stamps)")
    if info.roles.get("image") and stats.frames and not stats.with_image:
        info.problems.append(f"no scan has an image within {cfg.max_image_skew_ms:g} ms")


def _round(v: float | None, nd: int = 3) -> float | None:
    return None if v is None else round(v, nd)


def _role_problems(result: RoleResult, info: RecordingInfo) -> None:
    roles = result.roles
    if roles.image is None and "image" not in result.errors:
        info.problems.append("no image topic")
    if roles.image is not None and roles.camera_info is None and "camera_info" not in result.errors:
        info.problems.append("missing camera_info: camera intrinsics come from the rig profile")
    if roles.odom is None and roles.tf is None:
        info.problems.append("no odometry (no nav_msgs/Odometry or tf): frames have no pose")
    elif roles.odom is None:
        info.problems.append("no odometry topic: the pose comes from tf odom->base_footprint, "
                             "where there is one")
    imported = bool(info.truth and info.truth.get("source") == "sidecar")
    if (roles.truth_target is None and roles.truth_others is None and not imported
            and "truth_target" not in result.errors):
        from replay.annotations import load_annotations, sidecar_path

        p = Path(info.path)
        n = len(load_annotations(p))
        what = ("no truth (no topic named ground_truth, people_tracked, person or annotation "
                "with a pose or position)")
        info.problems.append(
            f"{what}: runs are scored by the {n} annotation(s) in {sidecar_path(p)}" if n
            else f"{what} and no annotations: runs are unscored until some are added "
            "(replay annotate add)")
