"""How alg1's variants and mil follow the target on recordings with truth (DESIGN 5.2 asks for it).

Prints, per recording and variant, the share of frames correct / false positive / lost (DESIGN 7,
fp radius 0.75 m) and the first false-positive frame. With ``--terms`` it also prints the mean
weighted rho terms n0..n7 at the best point within 0.25 m of the truth, and at alg1's argmin on
the frames it rejected, to show which term breaks.

    .venv/bin/python benchmarks/alg1_variants.py REC... [--variants all,common,common@30,mil]

Variants: ``all`` (the paper's literal defaults), ``common`` (n0 over common columns), ``@30``
(initial sector 30 deg, the camera's half field of view), ``+l67`` (lambda_6 = lambda_7 = 15),
``+s2`` (histogram stride 2), ``mil`` (the baseline, ``mil@30`` with the 30 deg sector). Each
(recording, variant) runs in its own fresh process, because OpenCV's MIL draws from a
process-wide random state (DESIGN 6).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from replay.config import Alg1Config, FramesConfig, InitConfig, MilConfig, N0Columns
from replay.frames import open_frames
from replay.lrf_image import laser_to_px, round_px
from replay.runner import score_step
from replay.trackers import State, create
from replay.trackers.alg1 import Alg1Tracker
from replay.trackers.features import TERM_NAMES
from replay.types import Frame


def config(variant: str) -> tuple[str, Any]:
    """The tracker name and config of a variant like ``common@30+l67``."""
    base, *extras = variant.split("+")
    name, _, sector = base.partition("@")
    init = InitConfig(init_sector_deg=float(sector or 60.0))
    if name == "mil":
        return "mil", MilConfig(init=init)
    options: dict[str, Any] = {}
    if "l67" in extras:
        options.update(lambda_6=15.0, lambda_7=15.0)
    for e in extras:
        if e.startswith("s") and e[1:].isdigit():  # histogram stride, e.g. +s2
            options["hist_stride_px"] = int(e[1:])
    return "alg1", Alg1Config(n0_columns=N0Columns(name), init=init, **options)


def truth_px(frame: Frame, tracker: Alg1Tracker, rig: Any) -> np.ndarray | None:
    t = frame.truth
    if t is None or t.target_xy_m is None or frame.pose is None:
        return None
    base = frame.pose.from_odom(np.array([t.target_xy_m]))
    laser = rig.base_to_laser(np.column_stack([base, np.zeros(1)]))
    return round_px(laser_to_px(laser, tracker._cfg.lrf))[0]


def evaluate(path: str, variant: str, terms: bool) -> dict[str, Any]:
    name, cfg = config(variant)
    classes: Counter[str] = Counter()
    first_fp = None
    at_truth, rejected = [], []
    disc = np.mgrid[-25:26:2, -25:26:2].reshape(2, -1).T
    disc = disc[np.hypot(disc[:, 0], disc[:, 1]) <= 25]
    with open_frames(Path(path), FramesConfig()) as frames:
        rig = frames.meta.rig
        tracker = create(name)
        tracker.reset(rig, cfg)
        for frame in frames:
            step = tracker.step(frame)
            cls = score_step(frame, step, rig, 0.75).frame_class
            classes[cls] += 1
            if cls == "false_positive" and first_fp is None:
                first_fp = frame.index
            if not (terms and isinstance(tracker, Alg1Tracker) and step.candidates_px.size):
                continue
            tp = truth_px(frame, tracker, rig)
            if tp is not None:
                ev = tracker.evaluate(disc + tp)
                at_truth.append(ev.terms[int(np.argmin(ev.rho))])
            if step.state == State.SEARCHING and step.lrf_box is not None:
                d = cfg.lrf.d
                goal = (step.lrf_box.y + d // 2, step.lrf_box.x + d // 2)
                rejected.append(tracker.evaluate([goal]).terms[0])
    n = sum(classes.values())
    out: dict[str, Any] = {"recording": Path(path).name, "variant": variant, "frames": n,
                           "first_fp": first_fp}
    out |= {k: round(classes[k] / n, 4) for k in ("correct", "false_positive", "lost")}
    for key, rows in (("terms_at_truth", at_truth), ("terms_rejected", rejected)):
        if rows:
            means = [round(float(v), 2) for v in np.mean(rows, axis=0)]
            out[key] = dict(zip(TERM_NAMES, means, strict=True))
    if at_truth:
        rho = np.sum(at_truth, axis=1)
        out["rho_at_truth_median"] = float(np.median(rho))
        out["share_truth_below_theta"] = round(float(np.mean(rho < cfg.theta)), 4)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recordings", nargs="+")
    ap.add_argument("--variants", default="all,common,common@30,mil")
    ap.add_argument("--terms", action="store_true")
    args = ap.parse_args()
    ctx = mp.get_context("spawn")
    for path in args.recordings:
        for variant in args.variants.split(","):
            with ctx.Pool(1) as pool:  # a fresh process per unit
                print(json.dumps(pool.apply(evaluate, (path, variant, args.terms))), flush=True)


if __name__ == "__main__":
    main()
