"""Per-frame cost of the tracker cores by stage, and alg1's own work against one TrackerMIL update.

Also the legs tracker's whole step (DESIGN 15: at most 3 ms a scan; the issue: more than 10x
cheaper than a TrackerMIL update).

DESIGN 13: alg1 per frame, excluding the camera tracker (its update and re-initialisations), must
cost at most 30% of one TrackerMIL update on the same frame. DESIGN 15: fusion's own work (the
same exclusion; its person tracks and filters included) at most 50%. Prints the ratios measured
in this run plus the absolute median times.

    .venv/bin/python benchmarks/tracker.py [RECORDING] [--frames N] [--hist-stride S]

Without a recording it uses realistic synthetic frames (683-beam scans, 640x480 images, a person
walking ahead of a following robot).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from replay.config import Alg1Config, FramesConfig, MilConfig, N0Columns
from replay.fusion_config import FusionConfig
from replay.legs_config import LegsConfig
from replay.lrf_image import laser_to_px, lrf_image, patch_stack, round_px
from replay.rig import Rig, load_profile
from replay.trackers import create
from replay.trackers.alg1 import image_bgr
from replay.trackers.base import Box
from replay.trackers.camera import HsImage, SafeMil, c_p_boxes, camera_terms
from replay.trackers.clusters import nearest_object
from replay.trackers.features import patch_features, rho_terms, sunflower_offsets
from replay.types import Frame


def synthetic_frames(n: int) -> tuple[list[Frame], Rig]:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from person_frames import Scene, make_frames

    rig = load_profile("tiago-webcam")
    return make_frames(Scene(n_frames=n), rig), rig


def recording_frames(path: Path, n: int) -> tuple[list[Frame], Rig]:
    from replay.frames import open_frames

    frames: list[Frame] = []
    with open_frames(path, FramesConfig()) as stream:
        rig = stream.meta.rig
        for frame in stream:
            frames.append(frame)
            if len(frames) >= n:
                break
    return frames, rig


def timed(fn: Callable[[], Any]) -> tuple[float, Any]:
    t0 = time.perf_counter()
    out = fn()
    return (time.perf_counter() - t0) * 1e3, out


class Timing:
    """Wraps a SafeMil so the time spent inside it is known."""

    def __init__(self, mil: SafeMil) -> None:
        self.ms = 0.0
        self._mil = mil

    def start(self, *a: Any) -> bool:
        ms, ok = timed(lambda: self._mil.start(*a))
        self.ms += ms
        return bool(ok)

    def update(self, *a: Any) -> Any:
        ms, out = timed(lambda: self._mil.update(*a))
        self.ms += ms
        return out


def own_work(tracker: Any, rig: Rig, config: Any,
             frames: list[Frame]) -> tuple[list[float], list[float], list[str]]:
    """Per frame after the first: the step's time minus the time inside its camera TrackerMIL,
    that camera time, and every step's state."""
    tracker.reset(rig, config)
    timing = Timing(tracker._mil)
    tracker._mil = timing
    own, camera, states = [], [], []
    for f in frames:
        timing.ms = 0.0
        ms, step = timed(partial(tracker.step, f))
        states.append(step.state.value)
        if f is not frames[0]:
            own.append(ms - timing.ms)
            camera.append(timing.ms)
    return own, camera, states


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recording", nargs="?", type=Path)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--hist-stride", type=int, default=Alg1Config().hist_stride_px,
                    help="Alg1Config.hist_stride_px to measure")
    args = ap.parse_args()
    if args.recording is not None:
        frames, rig = recording_frames(args.recording, args.frames)
        source = str(args.recording)
    else:
        frames, rig = synthetic_frames(args.frames)
        source = "synthetic (683 beams, 640x480)"
    # The variant that keeps tracking, so every step evaluates K candidates (DESIGN 5.2).
    cfg = Alg1Config(n0_columns=N0Columns.COMMON, hist_stride_px=args.hist_stride)
    lrf = cfg.lrf
    stages: dict[str, list[float]] = {k: [] for k in (
        "LRF_img", "features + rho over K+1", "histograms (H-S index + K+1 crops)",
        "camera MIL update", "LRF MIL update")}

    # Stages timed one by one around the tracked point.
    first = next((f for f in frames if nearest_object(f.scan, cfg.init) is not None), frames[0])
    centroid = nearest_object(first.scan, cfg.init)
    if centroid is None:  # nothing in alg1's init sector: time the stages at a point ahead
        centroid = np.array([1.5, 0.0])
    psi = round_px(laser_to_px(centroid, lrf))[0]
    offsets = np.vstack([[0, 0], sunflower_offsets(cfg.K, cfg.epsilon)])
    ref = patch_features(patch_stack(lrf_image(first.scan, lrf), [psi], lrf.d), cfg)
    cam_mil, lrf_mil = SafeMil(cfg.mil), SafeMil(cfg.mil)
    bgr0 = image_bgr(first)
    box0 = c_p_boxes([psi], rig, lrf, person_width_m=cfg.person_width_m,
                     person_height_m=cfg.person_height_m).box(0)
    if bgr0 is not None and (box0 is None or not cam_mil.start(bgr0, box0)):
        # MIL refuses a box on the image border (DESIGN 6), and a point nearer than the camera
        # sees has no box (a trailing foot at the laser in a recording's first scan); time it on
        # a box moved inward, since an update costs about the same wherever the box is.
        h, w = bgr0.shape[:2]
        bw, bh = (min(box0.w, w - 80), min(box0.h, h - 80)) if box0 else (w // 3, h // 2)
        box0 = Box((w - bw) // 2, (h - bh) // 2, bw, bh)
        if not cam_mil.start(bgr0, box0):
            raise SystemExit("TrackerMIL did not initialise on the first image; nothing to time")
    lrf_bgr0 = np.repeat((lrf_image(first.scan, lrf) * 255)[:, :, None], 3, axis=2)
    lrf_mil.start(lrf_bgr0, Box(int(psi[1]) - lrf.d // 2, int(psi[0]) - lrf.d // 2, lrf.d, lrf.d))
    s_hist = None
    if bgr0 is not None and box0 is not None:
        s_hist = HsImage(bgr0, cfg.hist_stride_px).hist(box0)
    for f in frames:
        ms, img = timed(partial(lrf_image, f.scan, lrf))
        stages["LRF_img"].append(ms)
        pts = psi + offsets

        def feats(img: Any = img, pts: Any = pts) -> Any:
            fe = patch_features(patch_stack(img, pts, lrf.d), cfg)
            boxes = c_p_boxes(pts, rig, lrf, person_width_m=cfg.person_width_m,
                              person_height_m=cfg.person_height_m)
            rho_terms(ref, fe, np.zeros((len(pts), 2)), cfg)
            return boxes

        ms, boxes = timed(feats)
        stages["features + rho over K+1"].append(ms)
        bgr = image_bgr(f)
        if bgr is not None:
            def hists(bgr: Any = bgr, boxes: Any = boxes) -> None:
                hs = HsImage(bgr, cfg.hist_stride_px)
                tau = hs.hist((0, 0, 100, 200))
                camera_terms(hs, boxes, s_hist, tau, cfg.sigma_2)

            stages["histograms (H-S index + K+1 crops)"].append(timed(hists)[0])
            stages["camera MIL update"].append(timed(partial(cam_mil.update, bgr))[0])
        lrf_bgr = np.repeat((img * 255)[:, :, None], 3, axis=2)
        stages["LRF MIL update"].append(timed(partial(lrf_mil.update, lrf_bgr))[0])

    # Whole steps, with the camera tracker's own time taken out.
    own, camera, states = own_work(create("alg1"), rig, cfg, frames)
    fusion_own, _, fusion_states = own_work(create("fusion"), rig, FusionConfig(), frames)
    mil_tracker = create("mil")
    mil_tracker.reset(rig, MilConfig())
    mil_steps = [timed(partial(mil_tracker.step, f))[0] for f in frames][1:]
    legs_tracker = create("legs")
    legs_tracker.reset(rig, LegsConfig())
    legs_steps, legs_cpu = [], []
    for f in frames:
        c0 = time.process_time()
        legs_steps.append(timed(partial(legs_tracker.step, f))[0])
        legs_cpu.append((time.process_time() - c0) * 1e3)
    legs_steps, legs_cpu = legs_steps[1:], legs_cpu[1:]

    med = {k: statistics.median(v) if v else float("nan") for k, v in stages.items()}
    print(f"frames: {len(frames)} from {source}; alg1 states: "
          + ", ".join(f"{s} {states.count(s)}" for s in sorted(set(states))))
    print("median ms per frame by stage:")
    for k, v in med.items():
        print(f"  {k:40s} {v:8.2f}")
    own_ms, cam_ms = statistics.median(own), statistics.median(camera)
    print(f"  {'alg1 step, own work (no camera MIL)':40s} {own_ms:8.2f}")
    print(f"  {'alg1 step, camera MIL (update+re-init)':40s} {cam_ms:8.2f}")
    print(f"  {'mil step (LRF_img + MIL update)':40s} {statistics.median(mil_steps):8.2f}")
    legs_ms = statistics.median(legs_steps)
    print(f"  {'legs step (whole)':40s} {legs_ms:8.2f}  (target <= 3 ms)")
    # CPU time is not inflated by waiting for a core on a busy machine, as wall time is
    print(f"  {'legs step, CPU time (process_time)':40s} {statistics.median(legs_cpu):8.2f}")
    r_cam = own_ms / med["camera MIL update"]
    r_lrf = own_ms / med["LRF MIL update"]
    print(f"ratio alg1 own work / camera TrackerMIL update: {r_cam:.3f} (target <= 0.3)")
    print(f"ratio alg1 own work / LRF TrackerMIL update:    {r_lrf:.3f} (target <= 0.3)")
    l_cam, l_lrf = legs_ms / med["camera MIL update"], legs_ms / med["LRF MIL update"]
    print(f"ratio legs step / camera TrackerMIL update:     {l_cam:.3f} (target < 0.1)")
    print(f"ratio legs step / LRF TrackerMIL update:        {l_lrf:.3f} (target < 0.1)")
    f_ms = statistics.median(fusion_own)
    print(f"  {'fusion step, own work (no camera MIL)':40s} {f_ms:8.2f}   states: "
          + ", ".join(f"{s} {fusion_states.count(s)}" for s in sorted(set(fusion_states))))
    print(f"ratio fusion own work / camera TrackerMIL update: "
          f"{f_ms / med['camera MIL update']:.3f} (target <= 0.5)")
    print(f"config: n0_columns={cfg.n0_columns.value}, K={cfg.K}, "
          f"hist_stride_px={cfg.hist_stride_px}")


if __name__ == "__main__":
    main()
