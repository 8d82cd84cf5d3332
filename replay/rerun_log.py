"""The Rerun sink: every frame and ScoredStep of a run as Rerun entities (DESIGN 9).

Trackers never call Rerun; the runner hands this sink frames and ScoredSteps. Everything goes
through one explicit ``rr.RecordingStream`` (application id ``replay``), never the global stream.
Timelines: ``time`` (duration, seconds since the first scan; the blueprint's default), ``ros_time``
(timestamp, the frame stamp) and ``frame`` (sequence, the frame index).

Choices worth knowing:
- LRF_img is logged raw (L8, 0/255). The .rrd's LZ4 compression shrinks the mostly empty image to
  a few KB, and skipping PNG encoding is about 3x cheaper per frame.
- The camera image passes through as the recorded JPEG bytes; only non-JPEG sources are encoded.
- Candidates are coloured by rho through class ids: each class is a rho bin with a label and a
  colour on the turbo ramp from 0 (blue) to 2 theta (red); theta sits in the middle. The bins are
  the tracker's annotation context (hover a point to see its bin) and the ``legend`` document.
- Paths are one point per frame shown with an unbounded visible time range (see blueprint), so
  nothing grows per frame.
- LRF_img uses the first tracker's LRF geometry; trackers with another geometry still log their
  candidates in their own pixels.
- Events are episodes, not frames: the false-positive and lost episodes of the run's summary
  (replay.attribution: flickers merged, each with its cause) are logged when the run closes, at
  their own times: error for a false positive, warn for a loss, info for the re-acquisition.
  Per frame only the tracker's init and camera re-init events are logged.
- ``decision/<t>`` is the frame's decision: the rho terms of the chosen point beside those at
  the truth and at the two runners-up (a table), and truth - chosen per term (bars n0..n7).
"""

from __future__ import annotations

import atexit
import contextlib
import enum
import json
import logging
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import rerun as rr

from replay import rerun_follow as follow
from replay.config import LrfImageConfig, to_dict
from replay.errors import OutputError
from replay.rerun_tracks import TrackLayer
from replay.sinks import FrameClass, RunMeta, ScoredStep
from replay.trackers.base import Box, Event, TrackStep
from replay.types import Frame

if TYPE_CHECKING:
    from replay.annotations import AnnotationEvent

log = logging.getLogger("replay.rerun_log")

APPLICATION_ID = "replay"
TIMELINE_TIME = "ros_time"
TIMELINE_FRAME = "frame"
#: How long closing a stream to a spawned viewer may wait for it to take the data (s).
VIEWER_FLUSH_TIMEOUT_S = 5.0
#: Seconds since the run's first scan: the default timeline (DESIGN 15).
TIMELINE_SECONDS = "time"
#: The camera wedge drawn in the world views: its rays' length in metres.
WEDGE_M = 3.0

RED = (230, 40, 40)
BLUE = (40, 90, 240)
TRUTH_GREEN = (40, 200, 80)
OTHERS_GREY = (150, 150, 150)
ROBOT_WHITE = (235, 235, 235)
NO_RHO_GREY = (120, 120, 120)
JPEG_QUALITY = 85
#: Scalars go out as columns every this many frames (2 s behind live at 10 Hz).
FLUSH_FRAMES = 20
TRACKER_COLOURS = ((255, 150, 0), (230, 60, 230), (0, 200, 230), (255, 230, 0))

#: Per-tracker entity leaves of DESIGN 9, plus the shared ones; tests check these exist.
SHARED_PATHS = ("lrf/image", "lrf/truth", "camera/image", "events/run")
TRACKER_PATHS = (
    "lrf/{t}/patch", "lrf/{t}/patch_box", "lrf/{t}/candidates", "lrf/{t}/chosen",
    "camera/image/{t}/c_p", "camera/image/{t}/c_tau",
    "camera/{t}/c_p", "camera/{t}/c_tau",
    "metrics/{t}/rho", "metrics/{t}/theta", "metrics/{t}/sigma_tau", "metrics/{t}/features",
    "metrics/{t}/error_m", "world/{t}/estimate", "world/path/{t}", "events/{t}",
    "metrics/{t}/truth_rho", "lrf/{t}/truth_rho", "decision/{t}/table",
)
#: Paths left out at LogLevel.LIGHT.
FULL_ONLY = ("lrf/{t}/patch", "camera/{t}/c_p", "camera/{t}/c_tau", "world/robot/laser/scan",
             "follow/robot/scan")
WORLD_PATHS = ("world/robot", "world/path/robot", "world/truth/target", "world/truth/others",
               "world/path/truth", "world/robot/laser/scan", "world/path/others",
               "world/robot/camera_wedge")
#: The robot-centred 2D map (replay.rerun_follow), shared and per tracker.
FOLLOW_PATHS = ("follow/robot", "follow/robot/body", "follow/robot/heading",
                "follow/robot/camera_wedge", "follow/robot/scan", "follow/odom",
                "follow/odom/path/robot", "follow/odom/truth/target", "follow/odom/truth/others",
                "follow/odom/path/truth", "follow/odom/path/others")
FOLLOW_TRACKER_PATHS = ("follow/odom/{t}/estimate", "follow/odom/path/{t}")


class LogLevel(enum.StrEnum):
    """How much a run logs. ``off`` means no sink at all (the runner's business)."""

    FULL = "full"
    LIGHT = "light"
    OFF = "off"


def entity_paths(trackers: Sequence[str], level: LogLevel = LogLevel.FULL) -> list[str]:
    """Every entity path a run logs at ``level``.

    ``camera/<t>/sample`` comes only with an init, ``decision/<t>/truth_minus_chosen`` only with
    rho at both the truth and the chosen point.
    """
    out = list(SHARED_PATHS) + list(WORLD_PATHS) + list(FOLLOW_PATHS)
    for t in trackers:
        out += [p.format(t=t) for p in TRACKER_PATHS + FOLLOW_TRACKER_PATHS]
    if level is LogLevel.LIGHT:
        drop = {p.format(t=t) for p in FULL_ONLY for t in trackers}
        out = [p for p in out if p not in drop]
    return out


# --------------------------------------------------------------------------- rho colours


def _turbo(values: npt.NDArray[np.float64]) -> npt.NDArray[np.uint8]:
    """The turbo colour ramp at ``values`` in [0, 1], as (N, 3) RGB.

    Only turbo's bright middle (0.1..0.9) is used: its dark ends vanish on LRF_img's black.
    """
    import cv2

    lut = cv2.applyColorMap(np.arange(256, dtype=np.uint8).reshape(-1, 1), cv2.COLORMAP_TURBO)
    ramp = 0.1 + 0.8 * np.clip(np.asarray(values, dtype=np.float64), 0.0, 1.0)
    idx = np.round(ramp * 255).astype(np.int64)
    return np.ascontiguousarray(lut.reshape(256, 3)[idx, ::-1])


class RhoClasses:
    """rho bins for colouring candidates: class id ``i`` holds ``edges[i-1] <= rho < edges[i]``.

    Class 0 is "no rho" (NaN). Bins are finer below theta; sigma_tau and theta are bin edges, so
    the colour alone tells accepted (< theta) from rejected and re-initialising (< sigma_tau).
    """

    def __init__(self, theta: float, sigma_tau: float) -> None:
        self.theta, self.sigma_tau = theta, sigma_tau
        edges = np.concatenate([np.linspace(0, theta, 7)[1:], np.linspace(theta, 2 * theta, 4)[1:],
                                [sigma_tau]])
        self.edges = np.unique(edges[edges > 0])
        lo = np.concatenate([[0.0], self.edges])
        hi = np.concatenate([self.edges, [np.inf]])
        mids = np.where(np.isfinite(hi), (lo + np.minimum(hi, 2 * theta)) / 2, 2 * theta)
        self.colours = _turbo(mids / (2 * theta))
        self.labels = [self._label(a, b) for a, b in zip(lo, hi, strict=True)]

    def _label(self, lo: float, hi: float) -> str:
        span = f"rho in [{lo:.3g}, {hi:.3g})" if math.isfinite(hi) else f"rho >= {lo:.3g}"
        if hi <= self.sigma_tau:
            return f"{span}: accepted, camera re-init (< sigma_tau={self.sigma_tau:g})"
        if hi <= self.theta:
            return f"{span}: accepted (< theta={self.theta:g})"
        return f"{span}: rejected (>= theta={self.theta:g})"

    def class_ids(self, rho: npt.NDArray[np.float64]) -> npt.NDArray[np.uint16]:
        """Class id of each rho value (0 for NaN)."""
        ids = np.searchsorted(self.edges, rho, side="right") + 1
        return np.where(np.isfinite(rho), ids, 0).astype(np.uint16)

    def annotation_context(self) -> rr.AnnotationContext:
        infos = [rr.AnnotationInfo(id=0, label="no rho", color=NO_RHO_GREY)]
        infos += [
            rr.AnnotationInfo(id=i + 1, label=lab, color=tuple(int(v) for v in col))
            for i, (lab, col) in enumerate(zip(self.labels, self.colours, strict=True))
        ]
        return rr.AnnotationContext(infos)

    def markdown(self, tracker: str) -> str:
        rows = [f"| <span style='color:#{c[0]:02x}{c[1]:02x}{c[2]:02x}'>&#9632;</span> | {lab} |"
                for lab, c in zip(self.labels, self.colours, strict=True)]
        return "\n".join([f"### {tracker}: candidates coloured by rho", "", "| colour | bin |",
                          "|---|---|", *rows, ""])


# --------------------------------------------------------------------------- geometry helpers


def _box_xywh(box: Box | None) -> npt.NDArray[np.float64]:
    return np.zeros((0, 4)) if box is None else np.array([box.as_xywh()], dtype=np.float64)


def _crop(bgr: npt.NDArray[np.uint8], box: Box) -> npt.NDArray[np.uint8] | None:
    h, w = bgr.shape[:2]
    x0, y0 = max(box.x, 0), max(box.y, 0)
    x1, y1 = min(box.x + box.w, w), min(box.y + box.h, h)
    if x1 <= x0 or y1 <= y0:
        return None
    return np.ascontiguousarray(bgr[y0:y1, x0:x1])


def _jpeg(bgr: npt.NDArray[np.uint8]) -> rr.EncodedImage:
    """A BGR image as JPEG: crops are logged every frame, raw they would dominate the .rrd."""
    import cv2

    ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise OutputError(f"could not JPEG-encode a {bgr.shape} image for Rerun")
    return rr.EncodedImage(contents=buf.tobytes(), media_type="image/jpeg")


def _xyz(xy: npt.ArrayLike) -> npt.NDArray[np.float64]:
    pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    return np.column_stack([pts, np.zeros(len(pts))])


def _free_port(host: str) -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def _listening(host: str, port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(1.0)
        return s.connect_ex((host, port)) == 0


def _flat(prefix: str, data: Any, out: dict[str, Any]) -> None:
    """Flatten nested config data into ``a.b.c`` scalar entries (lists as JSON text)."""
    if isinstance(data, Mapping):
        for k, v in data.items():
            _flat(f"{prefix}.{k}" if prefix else str(k), v, out)
    elif data is None or isinstance(data, list | tuple):
        out[prefix] = json.dumps(data)
    else:
        out[prefix] = data


class _Series:
    """Scalars per entity, sent as columns every ``FLUSH_FRAMES`` frames: one call, not 20."""

    def __init__(self) -> None:
        self.rows: dict[str, tuple[list[int], list[int], list[Any]]] = {}
        #: The first scan's stamp: the ``time`` timeline's zero.
        self.t0_ns = 0

    def add(self, path: str, frame: int, stamp_ns: int, value: Any) -> None:
        frames, stamps, values = self.rows.setdefault(path, ([], [], []))
        frames.append(frame)
        stamps.append(stamp_ns)
        values.append(value)

    def flush(self, rec: rr.RecordingStream) -> None:
        for path, (frames, stamps, values) in self.rows.items():
            if frames:
                rec.send_columns(path, indexes=[
                    rr.TimeColumn(TIMELINE_FRAME, sequence=np.asarray(frames, dtype=np.int64)),
                    rr.TimeColumn(TIMELINE_TIME,
                                  timestamp=np.asarray(stamps, dtype="datetime64[ns]")),
                    rr.TimeColumn(TIMELINE_SECONDS, duration=np.asarray(
                        np.asarray(stamps, dtype=np.int64) - self.t0_ns, dtype="timedelta64[ns]")),
                ], columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)))
        self.rows.clear()


def camera_wedge(rig: Any, length_m: float = WEDGE_M) -> npt.NDArray[np.float64]:
    """The camera's horizontal field of view on the ground, in base_footprint: apex, left, right.

    A polyline left ray tip -> camera -> right ray tip, at z = 0, so a top view shows the wedge.
    """
    cam = rig.camera
    half = math.atan2(cam.width / 2.0, float(cam.K[0, 0]))
    tf = rig.camera_in_base
    origin = np.asarray(tf.translation, dtype=np.float64)
    # The optical frame's z axis is the viewing direction; its heading in base_footprint.
    fwd = np.asarray(tf.rotation, dtype=np.float64)[:, 2]
    yaw = math.atan2(fwd[1], fwd[0])
    pts = [(origin[0] + length_m * math.cos(yaw + a), origin[1] + length_m * math.sin(yaw + a))
           for a in (half, -half)]
    return np.array([[*pts[0], 0.0], [origin[0], origin[1], 0.0], [*pts[1], 0.0]])


TERM_LABELS = ("n0", "n1", "n2", "n3", "n4", "n5", "n6", "n7")


def decision_markdown(t: str, scored: ScoredStep) -> str:
    """The decision table of one frame: weighted terms per point, the deciding term in bold."""
    step = scored.step
    cols: list[tuple[str, Any]] = [("chosen", step.chosen_terms), ("truth", step.truth_terms)]
    cols += [(f"runner-up {i + 1}", r) for i, r in enumerate(step.runner_up_terms)]
    diff = None
    if step.chosen_terms is not None and step.truth_terms is not None:
        diff = np.subtract(step.truth_terms.terms, step.chosen_terms.terms)
    decisive = int(np.argmax(np.abs(np.nan_to_num(diff)))) if diff is not None else -1

    def cell(v: float) -> str:
        return f"{v:.1f}" if math.isfinite(v) else "-"

    head = "| term | " + " | ".join(n for n, _ in cols) + (" | truth - chosen |" if diff
                                                          is not None else " |")
    sep = "|---|" + "---|" * (len(cols) + (diff is not None))
    rows = []
    for k, label in enumerate(TERM_LABELS):
        name = f"**{label}**" if k == decisive else label
        vals = [cell(r.terms[k]) if r is not None else "-" for _, r in cols]
        extra = f" | {diff[k]:+.1f}" if diff is not None else ""
        rows.append(f"| {name} | " + " | ".join(vals) + extra + " |")
    total = [cell(r.rho) if r is not None else "-" for _, r in cols]
    extra = f" | {float(np.nansum(diff)):+.1f}" if diff is not None else ""
    rows.append("| **rho** | " + " | ".join(total) + extra + " |")
    verdict = (f"decided by **{TERM_LABELS[decisive]}** ({diff[decisive]:+.1f})"
               if diff is not None and decisive >= 0 else "no truth at this frame")
    return "\n".join([f"### {t}: {scored.frame_class}, {step.state}; {verdict}", "", head, sep,
                      *rows, ""])


# --------------------------------------------------------------------------- the sink


class RerunSink:
    """Logs a run to Rerun: an .rrd file, a native viewer, and/or a web viewer (replay.sinks.Sink).

    Args:
        rrd_path: write the recording here (atomically: a temp file renamed on ``close``).
        spawn: stream to a native viewer started for this run.
        serve_web: host a gRPC server and the web viewer, bound to ``bind``; they keep running
            after ``close`` until ``serve_forever`` returns or ``stop`` is called.
        bind: address the web servers listen on.
        web_port: HTTP port of the web viewer (default 9090; 0 picks a free one).
        level: ``full`` or ``light`` (no crops, no LRF_p images, no scan points in world).
        annotations: events to show in ``events/<t>`` and ``world/annotations``.
    """

    def __init__(self, *, rrd_path: Path | None = None, spawn: bool = False,
                 serve_web: bool = False, bind: str = "127.0.0.1", web_port: int | None = None,
                 level: LogLevel = LogLevel.FULL,
                 annotations: Sequence[AnnotationEvent] = ()) -> None:
        self.level = LogLevel(level)
        # ``off`` logs nothing, so there is no file to report either.
        self.rrd_path = (Path(rrd_path) if rrd_path is not None and self.level is not LogLevel.OFF
                         else None)
        self.spawn, self.serve_web, self.bind = spawn, serve_web, bind
        self.web_port = web_port
        self.annotations = sorted(annotations, key=lambda a: a.t_ns)
        self.rec: rr.RecordingStream | None = None
        self.web_url: str | None = None
        self.grpc_url: str | None = None
        self._server: subprocess.Popen[bytes] | None = None
        self._tmp: Path | None = None
        self._trackers: list[str] = []
        self._lrf_cfg = LrfImageConfig()
        self._lrf_cfgs: dict[str, LrfImageConfig] = {}
        self._thresholds: dict[str, tuple[float, float] | None] = {}
        self._classes: dict[str, RhoClasses] = {}
        self._pending_notes = 0
        self._series = _Series()
        self._frames_logged = 0
        #: Entities whose last log was an empty batch: another empty one would change nothing.
        self._empty: set[str] = set()
        self._meta: RunMeta | None = None
        self._track_layer = TrackLayer()  # gate, person tracks, reasons (replay.rerun_tracks)
        self._t0_ns: int | None = None
        self._truth_px_now = np.zeros((0, 2))

    # ------------------------------------------------------------------ Sink protocol

    def open(self, meta: RunMeta) -> None:
        """Start the stream, its outputs, and log everything static."""
        if self.level is LogLevel.OFF:
            return
        from replay.blueprint import default_blueprint

        self._meta = meta
        self._trackers = list(meta.trackers)
        if not self.annotations:
            # The runner passes the recording's sidecar annotations along with the run.
            extra = meta.extra.get("annotations") or ()
            self.annotations = sorted(extra, key=lambda a: a.t_ns)
        for t in self._trackers:
            cfg = meta.config.tracker(t)
            self._lrf_cfgs[t] = getattr(cfg, "lrf", LrfImageConfig())
            theta, sigma = getattr(cfg, "theta", None), getattr(cfg, "sigma_tau", None)
            self._thresholds[t] = None if theta is None else (float(theta), float(sigma or 0.0))
            if theta is not None:
                self._classes[t] = RhoClasses(float(theta), float(sigma or 0.0))
        if self._trackers:
            self._lrf_cfg = self._lrf_cfgs[self._trackers[0]]

        rec = rr.RecordingStream(APPLICATION_ID, recording_id=None)
        self.rec = rec
        blueprint = default_blueprint(self._trackers, live=self.spawn or self.serve_web,
                                      lrf_n=self._lrf_cfg.n)
        try:
            rec.set_sinks(*self._outputs(), default_blueprint=blueprint)
        except BaseException:
            self.stop()
            self._finish_file(False, rec_alive=False)
            raise
        rec.send_blueprint(blueprint)
        rr.send_recording_name(meta.recording_name, recording=rec)
        self._log_properties(meta)
        self._log_static(meta)
        rec.log("events/run", rr.TextLog(
            f"replay {meta.replay_version}: {meta.recording_name} ({meta.recording_format}) with "
            f"{', '.join(self._trackers)}; Rerun level {self.level}", level="INFO"))
        for t in self._trackers:
            rec.log(f"events/{t}", rr.TextLog(f"{t} starts", level="DEBUG"))

    def frame(self, frame: Frame, steps: Mapping[str, ScoredStep]) -> None:
        """Log one frame and every tracker's step at it."""
        rec = self.rec
        if rec is None:
            return
        if self._t0_ns is None:
            self._t0_ns = self._series.t0_ns = frame.stamp_ns
            self._log_annotations()  # they need the time timeline's zero
        self._set_time(rec, frame.stamp_ns, frame.index)
        lrf_img = self._log_lrf_image(rec, frame)
        self._log_camera_image(rec, frame)
        self._log_world(rec, frame)
        crop_src = self._crop_source(frame) if self.level is LogLevel.FULL else (None, 1)
        for t in self._trackers:
            scored = steps.get(t)
            if scored is not None:
                self._log_step(rec, t, frame, scored, lrf_img, crop_src)
        self._log_annotation_markers(rec, frame, steps)
        self._frames_logged += 1
        if self._frames_logged % FLUSH_FRAMES == 0:
            self._series.flush(rec)

    def close(self, summary: Mapping[str, Any] | None) -> None:
        """Finish the stream, renaming the .rrd into place; ``summary=None`` (failure) drops it."""
        rec = self.rec
        if rec is None:
            return
        if summary is not None:
            self._log_episodes(rec, summary)
            rec.reset_time()
            rec.log("events/run", rr.TextLog(self._summary_text(summary), level="INFO"))
        self._series.flush(rec)
        rec.flush()
        if self.serve_web and summary is not None:
            # The web viewer reads from the gRPC server: keep it until ``serve_forever``/``stop``.
            self._finish_file(True, rec_alive=True)
            return
        self.stop()
        self._finish_file(summary is not None, rec_alive=False)

    # ------------------------------------------------------------------ outputs

    def _outputs(self) -> list[Any]:
        sinks: list[Any] = []
        if self.rrd_path is not None:
            self.rrd_path.parent.mkdir(parents=True, exist_ok=True)
            fd, name = tempfile.mkstemp(prefix=f".{self.rrd_path.name}.", suffix=".tmp",
                                        dir=self.rrd_path.parent)
            os.close(fd)
            self._tmp = Path(name)
            sinks.append(rr.FileSink(self._tmp))
        if self.spawn:
            port = _free_port("127.0.0.1")
            # recording=: without it the SDK looks at the (never initialised) global stream,
            # ignores the call, and the run then blocks forever streaming to nobody.
            rr.spawn(port=port, connect=False, recording=self.rec)
            if not _listening("127.0.0.1", port):
                raise OutputError(f"the Rerun viewer did not start listening on port {port} "
                                  "(is `rerun` on PATH? it comes with rerun-sdk)")
            sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{port}/proxy"))
        if self.serve_web:
            sinks.append(rr.GrpcSink(self._start_web_server()))
        if not sinks:
            raise OutputError("the Rerun sink needs an .rrd path, spawn or serve_web")
        return sinks

    def _start_web_server(self) -> str:
        """Start ``rerun --serve-web`` bound to ``bind``; return the gRPC URL to stream to.

        The CLI is used because the SDK's web viewer server always listens on every interface.
        """
        grpc_port = _free_port(self.bind)
        web_port = self.web_port if self.web_port not in (None, 0) else (
            9090 if self.web_port is None else _free_port(self.bind))
        cmd = [sys.executable, "-m", "rerun", "--serve-web", "--bind", self.bind,
               "--port", str(grpc_port), "--web-viewer-port", str(web_port)]
        # Its own process group: ``python -m rerun`` runs the viewer binary as a child, and
        # ``stop`` must end both.
        self._server = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                        start_new_session=True)
        atexit.register(self.stop)  # never leave the server behind
        host = self.bind if self.bind not in ("0.0.0.0", "::") else "127.0.0.1"
        self.grpc_url = f"rerun+http://{host}:{grpc_port}/proxy"
        self.web_url = f"http://{host}:{web_port}/?url={urllib.parse.quote(self.grpc_url, safe='')}"
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:
            if self._server.poll() is not None:
                raise OutputError(f"rerun --serve-web exited with code {self._server.returncode}")
            with contextlib.suppress(OSError), socket.create_connection((host, grpc_port), 0.2):
                break
            time.sleep(0.1)
        else:
            self.stop()
            raise OutputError(f"rerun web server did not start on {host}:{grpc_port}")
        log.info("Rerun web viewer at %s", self.web_url)
        return self.grpc_url

    def serve_forever(self) -> None:
        """Block until Ctrl-C while the web viewer serves the run, then stop the servers."""
        try:
            while self._server is not None and self._server.poll() is None:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
        finally:
            self.stop()

    def stop(self) -> None:
        """Stop the web servers (if any) and release the stream."""
        if self.rec is not None:
            if self.spawn:  # a viewer closed (or never listening) must not hang the run
                with contextlib.suppress(Exception):
                    self.rec.flush(timeout_sec=VIEWER_FLUSH_TIMEOUT_S)
            self.rec.disconnect()
            self.rec = None
        server, self._server = self._server, None
        if server is not None:
            for sig in (signal.SIGTERM, signal.SIGKILL):
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(server.pid, sig)
                try:
                    server.wait(timeout=5)
                    break
                except subprocess.TimeoutExpired:
                    continue
            with contextlib.suppress(ProcessLookupError):
                os.killpg(server.pid, signal.SIGKILL)  # the binary may outlive its wrapper

    def _finish_file(self, ok: bool, *, rec_alive: bool) -> None:
        tmp, self._tmp = self._tmp, None
        if tmp is None or self.rrd_path is None:
            return
        if rec_alive and self.rec is not None:
            # Keep streaming to the web viewer only: closing the file sink writes its footer.
            self.rec.set_sinks(rr.GrpcSink(self.grpc_url))
        if ok:
            umask = os.umask(0)
            os.umask(umask)
            tmp.chmod(0o666 & ~umask)  # mkstemp makes it private; an .rrd is an ordinary output
            os.replace(tmp, self.rrd_path)
        else:
            tmp.unlink(missing_ok=True)

    # ------------------------------------------------------------------ static data

    def _log_properties(self, meta: RunMeta) -> None:
        rec = self.rec
        assert rec is not None
        rec.send_property("recording", rr.AnyValues(
            path=str(meta.recording_path), name=meta.recording_name, sha256=meta.recording_sha256,
            format=meta.recording_format))
        rec.send_property("replay", rr.AnyValues(
            version=meta.replay_version, trackers=json.dumps(self._trackers),
            level=self.level.value, seed=meta.config.seed))
        rig: dict[str, Any] = {}
        _flat("", meta.rig.summary(), rig)
        rec.send_property("rig", rr.AnyValues(True, **rig))
        for t in self._trackers:
            data = to_dict(meta.config.tracker(t))
            flat: dict[str, Any] = {}
            _flat("", data, flat)
            flat["config_json"] = json.dumps(data, sort_keys=True)
            rec.send_property(f"config_{t}", rr.AnyValues(True, **flat))

    def _log_static(self, meta: RunMeta) -> None:
        rec = self.rec
        assert rec is not None
        rig = meta.rig
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        angles = np.linspace(0, 2 * np.pi, 33)
        body = _xyz(np.column_stack([0.27 * np.cos(angles), 0.27 * np.sin(angles)]))
        rec.log("world/robot/body", rr.LineStrips3D([body], colors=ROBOT_WHITE), static=True)
        rec.log("world/robot/heading", rr.Arrows3D(vectors=[[0.4, 0, 0]], colors=ROBOT_WHITE),
                static=True)
        for name, tf in (("laser", rig.laser_in_base), ("camera", rig.camera_in_base)):
            rec.log(f"world/robot/{name}", rr.Transform3D(translation=tf.translation,
                                                          mat3x3=tf.rotation), static=True)
        wedge = camera_wedge(rig)
        rec.log("world/robot/camera_wedge", rr.LineStrips3D(
            [wedge], colors=(90, 140, 255), radii=0.01), static=True)
        follow.log_static(rec, body, wedge, robot_colour=ROBOT_WHITE, wedge_colour=(90, 140, 255))
        rec.log("world/robot/camera", rr.Pinhole(image_from_camera=rig.camera.K,
                                                 resolution=[rig.camera.width, rig.camera.height],
                                                 camera_xyz=rr.ViewCoordinates.RDF,
                                                 image_plane_distance=0.4), static=True)
        docs = ["# replay: what the colours mean", "",
                "- LRF_img: white = laser returns; green point = truth; squares = LRF_p of each "
                "tracker; large points = each tracker's choice.",
                "- C_img: red box = C_p (where the chosen laser point lands), blue box = C_tau "
                "(the camera tracker).", ""]
        for i, t in enumerate(self._trackers):
            colour = TRACKER_COLOURS[i % len(TRACKER_COLOURS)]
            rec.log(f"metrics/{t}/rho", rr.SeriesLines(colors=colour, names=f"{t} min_rho",
                                                       widths=2.0), static=True)
            rec.log(f"metrics/{t}/false_positive", rr.SeriesPoints(
                colors=RED, names=f"{t} false positive", markers="cross", marker_sizes=4.0),
                static=True)
            rec.log(f"metrics/{t}/truth_rho", rr.SeriesLines(
                colors=TRUTH_GREEN, names=f"{t} rho at truth", widths=1.5), static=True)
            rec.log(f"metrics/{t}/theta", rr.SeriesLines(colors=(200, 60, 60), names=f"{t} theta",
                                                         widths=1.0), static=True)
            rec.log(f"metrics/{t}/sigma_tau", rr.SeriesLines(
                colors=(90, 140, 255), names=f"{t} sigma_tau", widths=1.0), static=True)
            rec.log(f"metrics/{t}/features", rr.SeriesLines(
                names=[f"{t} n{i}" for i in range(1, 8)]), static=True)
            rec.log(f"metrics/{t}/error_m", rr.SeriesLines(colors=colour, names=f"{t} error_m"),
                    static=True)
            classes = self._classes.get(t)
            if classes is not None:
                rec.log(f"lrf/{t}", classes.annotation_context(), static=True)
                docs.append(classes.markdown(t))
            else:
                docs.append(f"### {t}: no rho (candidates, if any, are grey)\n")
        self._log_styles(rec)
        rec.log("legend", rr.TextDocument("\n".join(docs), media_type=rr.MediaType.MARKDOWN),
                static=True)

    def _log_annotations(self) -> None:
        """Annotations at their own stamps on ``ros_time`` (they may fall between frames)."""
        rec = self.rec
        assert rec is not None
        for a in self.annotations:
            rec.reset_time()
            self._set_time(rec, a.t_ns)
            end = "" if a.t_end_ns is None else f" until +{(a.t_end_ns - a.t_ns) / 1e9:.2f} s"
            text = f"annotation {a.kind}{end}: {a.note} [{a.source}, {a.id}]"
            level = "WARN" if str(a.kind) in ("false_positive", "lost") else "INFO"
            for t in self._annotation_trackers(a):
                rec.log(f"events/{t}", rr.TextLog(text, level=level))
        rec.reset_time()

    def _set_time(self, rec: rr.RecordingStream, stamp_ns: int, frame: int | None = None) -> None:
        """Put the stream at ``stamp_ns`` on ``ros_time`` and ``time`` (and ``frame``)."""
        if frame is not None:
            rec.set_time(TIMELINE_FRAME, sequence=frame)
        rec.set_time(TIMELINE_TIME, timestamp=np.datetime64(stamp_ns, "ns"))
        rec.set_time(TIMELINE_SECONDS,
                     duration=np.timedelta64(stamp_ns - (self._t0_ns or 0), "ns"))

    def _log_episodes(self, rec: rr.RecordingStream, summary: Mapping[str, Any]) -> None:
        """Each tracker's episodes (summary ``trackers.<t>.episodes``) as events at their times."""
        from replay.attribution import Episode

        for t in self._trackers:
            entry = (summary.get("trackers") or {}).get(t)
            if not isinstance(entry, Mapping):
                continue
            for e in entry.get("episodes") or ():
                ep = Episode(**{k: v for k, v in e.items() if k != "duration_s"})
                rec.reset_time()
                self._set_time(rec, ep.start_ns, ep.start_frame)
                level = "ERROR" if ep.kind == "false_positive" else "WARN"
                rec.log(f"events/{t}", rr.TextLog(ep.text(t), level=level))
                if ep.then == FrameClass.CORRECT:
                    rec.reset_time()
                    self._set_time(rec, ep.end_ns, ep.end_frame + 1)
                    what = "a false positive" if ep.kind == "false_positive" else "a loss"
                    rec.log(f"events/{t}", rr.TextLog(
                        f"{t} reacquired the target after {what} of {ep.duration_s:.1f} s",
                        level="INFO"))

    def _annotation_trackers(self, a: AnnotationEvent) -> list[str]:
        return [a.tracker] if a.tracker in self._trackers else list(self._trackers)

    # ------------------------------------------------------------------ per frame

    def _put(self, rec: rr.RecordingStream, path: str, arch: Any, *, empty: bool = False) -> None:
        """Log ``arch`` unless it is empty and the entity is already empty (saves a call)."""
        if empty:
            if path in self._empty:
                return
            self._empty.add(path)
        else:
            self._empty.discard(path)
        rec.log(path, arch)

    def _log_styles(self, rec: rr.RecordingStream) -> None:
        """Colours, sizes and labels once, as static: per frame only the data changes."""
        styles: list[tuple[str, Any]] = [
            ("lrf/truth", rr.Points2D.from_fields(colors=TRUTH_GREEN, radii=4.0,
                                                  labels="truth", show_labels=False)),
            ("world/path/robot", rr.Points3D.from_fields(colors=ROBOT_WHITE, radii=0.02)),
            ("world/truth/target", rr.Points3D.from_fields(colors=TRUTH_GREEN, radii=0.12,
                                                           labels="target")),
            ("world/path/truth", rr.Points3D.from_fields(colors=TRUTH_GREEN, radii=0.02)),
            ("world/truth/others", rr.Points3D.from_fields(colors=OTHERS_GREY, radii=0.12)),
            ("world/path/others", rr.Points3D.from_fields(colors=OTHERS_GREY, radii=0.02)),
        ]
        for i, t in enumerate(self._trackers):
            colour = TRACKER_COLOURS[i % len(TRACKER_COLOURS)]
            styles += [
                (f"lrf/{t}/candidates", rr.Points2D.from_fields(radii=1.5)),
                (f"lrf/{t}/chosen", rr.Points2D.from_fields(colors=colour, radii=4.0, labels=t,
                                                            show_labels=False)),
                (f"lrf/{t}/patch_box", rr.Boxes2D.from_fields(colors=colour, labels=t)),
                (f"camera/image/{t}/c_p", rr.Boxes2D.from_fields(colors=RED, labels=f"{t} C_p")),
                (f"camera/image/{t}/c_tau", rr.Boxes2D.from_fields(colors=BLUE,
                                                                   labels=f"{t} C_tau")),
                (f"world/{t}/estimate", rr.Points3D.from_fields(colors=colour, radii=0.1,
                                                                labels=t)),
                (f"world/path/{t}", rr.Points3D.from_fields(colors=colour, radii=0.025)),
                (f"lrf/{t}/truth_rho", rr.Points2D.from_fields(radii=7.0, show_labels=False)),
            ]
        if self.level is LogLevel.FULL:
            styles.append(("world/robot/laser/scan",
                           rr.Points3D.from_fields(colors=(200, 200, 200), radii=0.015)))
        styles += follow.styles(
            [(t, TRACKER_COLOURS[i % len(TRACKER_COLOURS)]) for i, t in enumerate(self._trackers)],
            robot=ROBOT_WHITE, truth=TRUTH_GREEN, others=OTHERS_GREY, scan=(200, 200, 200))
        for path, arch in styles:
            rec.log(path, arch, static=True)

    def _log_lrf_image(self, rec: rr.RecordingStream, frame: Frame) -> npt.NDArray[np.uint8]:
        from replay.lrf_image import lrf_image

        img = lrf_image(frame.scan, self._lrf_cfg)
        rec.log("lrf/image", rr.Image(img * np.uint8(255), color_model="L"))
        truth_px = self._truth_px(frame)
        self._truth_px_now = truth_px
        self._put(rec, "lrf/truth", rr.Points2D(truth_px), empty=not len(truth_px))
        return img

    def _truth_px(self, frame: Frame) -> npt.NDArray[np.float64]:
        """The truth target in LRF_img pixels (x = col, y = row), through the pose and the rig."""
        from replay.lrf_image import laser_to_px

        truth, pose, meta = frame.truth, frame.pose, self._meta
        if truth is None or truth.target_xy_m is None or pose is None or meta is None:
            return np.zeros((0, 2))
        base = pose.from_odom(np.array([truth.target_xy_m]))
        laser = meta.rig.base_to_laser(np.column_stack([base, np.zeros(1)]))
        return laser_to_px(laser, self._lrf_cfg)[:, ::-1]

    def _log_camera_image(self, rec: rr.RecordingStream, frame: Frame) -> None:
        image = frame.image
        if image is None:
            self._put(rec, "camera/image", rr.Clear(recursive=False), empty=True)
        elif image.is_jpeg:
            self._put(rec, "camera/image",
                      rr.EncodedImage(contents=image.data, media_type="image/jpeg"))
        else:
            self._put(rec, "camera/image", _jpeg(image.bgr))

    def _crop_source(self, frame: Frame) -> tuple[npt.NDArray[np.uint8] | None, int]:
        """The camera image for crops, and its downscale factor.

        The trackers decode in their own processes, so this process decodes again; JPEGs are
        decoded at half size (about 3x cheaper), plenty for inspecting a crop.
        """
        image = frame.image
        if image is None:
            return None, 1
        if image.is_jpeg:
            import cv2

            half = cv2.imdecode(np.frombuffer(image.data, np.uint8), cv2.IMREAD_REDUCED_COLOR_2)
            if half is not None:
                return np.asarray(half, dtype=np.uint8), 2
        return np.asarray(image.bgr, dtype=np.uint8), 1

    def _log_world(self, rec: rr.RecordingStream, frame: Frame) -> None:
        pose = frame.pose
        if pose is not None:
            rec.log("world/robot", rr.Transform3D(
                translation=(pose.x_m, pose.y_m, 0.0),
                rotation_axis_angle=rr.RotationAxisAngle(axis=(0, 0, 1), radians=pose.yaw_rad)))
            rec.log("world/path/robot", rr.Points3D([(pose.x_m, pose.y_m, 0.0)]))
        scan_base = None
        if self.level is LogLevel.FULL:
            pts = frame.scan.points_xy[frame.scan.valid]
            rec.log("world/robot/laser/scan", rr.Points3D(_xyz(pts)))
            if self._meta is not None:
                scan_base = self._meta.rig.laser_to_base(pts)[:, :2]
        follow.log_frame(self._put, rec, frame, scan_base, first=self._frames_logged == 0)
        truth = frame.truth
        if truth is not None:
            target = [] if truth.target_xy_m is None else [truth.target_xy_m]
            self._put(rec, "world/truth/target", rr.Points3D(_xyz(target)), empty=not target)
            if target:
                rec.log("world/path/truth", rr.Points3D(_xyz(target)))
            self._put(rec, "world/truth/others", rr.Points3D(_xyz(truth.others_xy_m)),
                      empty=not len(truth.others_xy_m))
            if len(truth.others_xy_m):
                rec.log("world/path/others", rr.Points3D(_xyz(truth.others_xy_m)))

    def _log_step(self, rec: rr.RecordingStream, t: str, frame: Frame, scored: ScoredStep,
                  lrf_img: npt.NDArray[np.uint8],
                  crop_src: tuple[npt.NDArray[np.uint8] | None, int]) -> None:
        step = scored.step
        self._log_lrf_step(rec, t, step, lrf_img)
        if self._meta is not None:
            self._track_layer.log(self._put, rec, t, frame, step, self._meta.rig,
                                  self._lrf_cfgs.get(t, self._lrf_cfg))
        self._log_truth_rho(rec, t, step)
        self._log_camera_step(rec, t, step, crop_src)
        self._log_metrics(t, frame, scored)
        if scored.odom_xy_m is not None:
            est = _xyz([scored.odom_xy_m])
            self._put(rec, f"world/{t}/estimate", rr.Points3D(est))
            rec.log(f"world/path/{t}", rr.Points3D(est))
        else:
            self._put(rec, f"world/{t}/estimate", rr.Points3D(np.zeros((0, 3))), empty=True)
        follow.log_estimate(self._put, rec, t, scored.odom_xy_m)
        self._log_events(rec, t, scored)
        from replay.rerun_legs import log_legs_step

        log_legs_step(rec, t, frame, step, self._meta, self._lrf_cfgs.get(t, self._lrf_cfg))
        self._log_decision(rec, t, scored)

    def _log_lrf_step(self, rec: rr.RecordingStream, t: str, step: TrackStep,
                      lrf_img: npt.NDArray[np.uint8]) -> None:
        cfg = self._lrf_cfgs.get(t, self._lrf_cfg)
        cand = step.candidates_px
        classes = self._classes.get(t)
        if len(cand):
            ids = (classes.class_ids(step.candidates_rho) if classes is not None
                   else np.zeros(len(cand), dtype=np.uint16))
            self._put(rec, f"lrf/{t}/candidates", rr.Points2D(cand[:, ::-1], class_ids=ids))
        else:
            self._put(rec, f"lrf/{t}/candidates", rr.Points2D(np.zeros((0, 2))), empty=True)
        if step.target_px is None:
            self._put(rec, f"lrf/{t}/chosen", rr.Points2D(np.zeros((0, 2))), empty=True)
        else:
            row, col = step.target_px
            self._put(rec, f"lrf/{t}/chosen", rr.Points2D([(col, row)]))
        box = step.lrf_box
        if box is None and step.target_px is not None:
            row, col = step.target_px
            box = Box(col - cfg.d // 2, row - cfg.d // 2, cfg.d, cfg.d)
        self._put(rec, f"lrf/{t}/patch_box", rr.Boxes2D(array=_box_xywh(box),
                                                         array_format=rr.Box2DFormat.XYWH),
                  empty=box is None)
        if self.level is LogLevel.FULL:
            if step.target_px is None:
                self._put(rec, f"lrf/{t}/patch", rr.Clear(recursive=False), empty=True)
            else:
                from replay.lrf_image import lrf_patch

                patch = lrf_patch(lrf_img, step.target_px, cfg.d) * np.uint8(255)
                self._put(rec, f"lrf/{t}/patch", rr.Image(patch, color_model="L"))

    def _log_truth_rho(self, rec: rr.RecordingStream, t: str, step: TrackStep) -> None:
        """A ring at the truth on LRF_img, coloured by rho there and labelled with it."""
        terms, px = step.truth_terms, self._truth_px_now
        if terms is None or not len(px) or not math.isfinite(terms.rho):
            self._put(rec, f"lrf/{t}/truth_rho", rr.Points2D(np.zeros((0, 2))), empty=True)
            return
        classes = self._classes.get(t)
        ids = (classes.class_ids(np.array([terms.rho])) if classes is not None
               else np.zeros(1, dtype=np.uint16))
        self._put(rec, f"lrf/{t}/truth_rho", rr.Points2D(
            px, class_ids=ids, labels=[f"{t} rho at truth {terms.rho:.1f}"]))

    def _log_decision(self, rec: rr.RecordingStream, t: str, scored: ScoredStep) -> None:
        """The frame's decision: chosen vs truth vs runners-up, term by term."""
        step = scored.step
        if step.chosen_terms is None:
            self._put(rec, f"decision/{t}/table", rr.TextDocument(
                f"{t}: no rho at this frame ({step.state})"), empty=True)
            return
        rec.log(f"decision/{t}/table", rr.TextDocument(
            decision_markdown(t, scored), media_type=rr.MediaType.MARKDOWN))
        if step.truth_terms is not None:
            diff = np.subtract(step.truth_terms.terms, step.chosen_terms.terms)
            rec.log(f"decision/{t}/truth_minus_chosen", rr.BarChart(np.nan_to_num(diff)))

    def _log_camera_step(self, rec: rr.RecordingStream, t: str, step: TrackStep,
                         crop_src: tuple[npt.NDArray[np.uint8] | None, int]) -> None:
        for name, box in (("c_p", step.c_p), ("c_tau", step.c_tau)):
            self._put(rec, f"camera/image/{t}/{name}", rr.Boxes2D(
                array=_box_xywh(box), array_format=rr.Box2DFormat.XYWH), empty=box is None)
        if step.sample is not None:
            rec.log(f"camera/{t}/sample", rr.Image(step.sample, color_model="BGR"))
        if self.level is not LogLevel.FULL:
            return
        src, scale = crop_src
        for name, box in (("c_p", step.c_p), ("c_tau", step.c_tau)):
            crop = None
            if src is not None and box is not None:
                crop = _crop(src, Box(box.x // scale, box.y // scale, max(box.w // scale, 1),
                                      max(box.h // scale, 1)))
            if crop is None:
                self._put(rec, f"camera/{t}/{name}", rr.Clear(recursive=False), empty=True)
            else:
                self._put(rec, f"camera/{t}/{name}", _jpeg(crop))

    def _log_metrics(self, t: str, frame: Frame, scored: ScoredStep) -> None:
        step, add = scored.step, self._series.add
        i, stamp = frame.index, frame.stamp_ns
        if step.truth_terms is not None and math.isfinite(step.truth_terms.rho):
            add(f"metrics/{t}/truth_rho", i, stamp, step.truth_terms.rho)
        if math.isfinite(step.min_rho):
            add(f"metrics/{t}/rho", i, stamp, step.min_rho)
            if scored.frame_class == FrameClass.FALSE_POSITIVE:
                add(f"metrics/{t}/false_positive", i, stamp, step.min_rho)
        thresholds = self._thresholds.get(t)
        if thresholds is not None:
            add(f"metrics/{t}/theta", i, stamp, thresholds[0])
            add(f"metrics/{t}/sigma_tau", i, stamp, thresholds[1])
        if step.chosen is not None:
            add(f"metrics/{t}/features", i, stamp, step.chosen.as_tuple())
        if math.isfinite(scored.error_m):
            add(f"metrics/{t}/error_m", i, stamp, scored.error_m)

    def _log_events(self, rec: rr.RecordingStream, t: str, scored: ScoredStep) -> None:
        """The tracker's init and re-init events; losses and false positives come as episodes."""
        step = scored.step
        where = ("" if step.target_xy_m is None
                 else f" at ({step.target_xy_m[0]:.2f}, {step.target_xy_m[1]:.2f}) m")
        rho = f", min_rho={step.min_rho:.1f}" if math.isfinite(step.min_rho) else ""
        for ev in step.events:
            if ev in (Event.INIT, Event.REINIT):
                level = "DEBUG" if ev == Event.REINIT else "INFO"
                rec.log(f"events/{t}", rr.TextLog(f"{t} {ev}{where}{rho}", level=level))

    def _log_annotation_markers(self, rec: rr.RecordingStream, frame: Frame,
                                steps: Mapping[str, ScoredStep]) -> None:
        """A point in ``world/annotations`` for each annotation whose stamp this frame reached."""
        while (self._pending_notes < len(self.annotations)
               and self.annotations[self._pending_notes].t_ns <= frame.stamp_ns):
            a = self.annotations[self._pending_notes]
            self._pending_notes += 1
            scored = next((steps[t] for t in self._annotation_trackers(a) if t in steps), None)
            if scored is not None and scored.odom_xy_m is not None:
                xy = scored.odom_xy_m
            elif frame.pose is not None:
                xy = (frame.pose.x_m, frame.pose.y_m)
            else:
                continue
            colour = RED if str(a.kind) == "false_positive" else (255, 220, 0)
            rec.log(f"world/annotations/{a.id}", rr.Points3D(
                _xyz([xy]), colors=colour, radii=0.15, labels=[f"{a.kind}: {a.note}"]))
            rec.log(f"follow/odom/annotations/{a.id}", rr.Points2D(
                [xy], colors=colour, radii=0.15, labels=[f"{a.kind}: {a.note}"]))

    @staticmethod
    def _summary_text(summary: Mapping[str, Any]) -> str:
        parts = []
        for t, s in (summary.get("trackers") or {}).items():
            paper = s.get("paper", {}) if isinstance(s, Mapping) else {}
            parts.append(f"{t}: ended_by={paper.get('ended_by')} l_m={paper.get('l_m')} "
                         f"fp={paper.get('fp')}")
        return "run finished" + (": " + "; ".join(parts) if parts else "")
