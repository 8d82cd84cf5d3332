"""The paper's baseline: OpenCV TrackerMIL on LRF_img (DESIGN 6).

LRF_img is given to MIL as a 3-channel BGR image with returns at 255 (as LRF_img is shown), so
the Haar features see full contrast. Initialisation is alg1's: the d x d box centred on psi~, the
nearest object. The output is the box centre in laser metres. An update failure puts the tracker
in state ``lost`` for good: the paper's robot stopped there. When OpenCV refuses the initial box,
the tracker stays in ``init`` and retries on the next frame.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from replay.config import MilConfig
from replay.errors import ConfigError
from replay.lrf_image import laser_to_px, lrf_image, px_to_laser, round_px
from replay.rig import Rig
from replay.trackers.base import Box, Event, State, TrackStep, register
from replay.trackers.camera import SafeMil
from replay.trackers.clusters import nearest_object
from replay.types import Frame


@register("mil")
class MilTracker:
    """TrackerMIL following the target's box in LRF_img."""

    name = "mil"

    def __init__(self) -> None:
        self._cfg = MilConfig()

    def reset(self, rig: Rig, config: Any, *, seed: int = 0) -> None:
        """Forget everything; the next step initialises on the nearest object."""
        if not isinstance(config, MilConfig):
            raise ConfigError(f"mil needs a MilConfig, got {type(config).__name__}")
        cv2.setRNGSeed(seed)  # TrackerMIL ignores it (DESIGN 6); harmless for the rest
        self._cfg = config
        self._rig = rig
        self._mil = SafeMil(config.mil)
        self._state = State.INIT

    def step(self, frame: Frame) -> TrackStep:
        cfg = self._cfg
        if self._state == State.LOST:
            return TrackStep(frame.index, frame.stamp_ns, State.LOST)
        img = lrf_image(frame.scan, cfg.lrf)
        bgr = np.asarray(cv2.cvtColor(img * np.uint8(255), cv2.COLOR_GRAY2BGR), dtype=np.uint8)
        if self._state == State.INIT:
            centroid = nearest_object(frame.scan, cfg.init)
            if centroid is None:
                return TrackStep(frame.index, frame.stamp_ns, State.INIT)
            row, col = (int(v) for v in round_px(laser_to_px(centroid, cfg.lrf))[0])
            d = cfg.lrf.d
            box = Box(col - d // 2, row - d // 2, d, d)
            if not self._mil.start(bgr, box):
                return TrackStep(frame.index, frame.stamp_ns, State.INIT)
            self._state = State.TRACKING
            return self._output(frame, (float(box.x), float(box.y), float(d), float(d)),
                                (Event.INIT,))
        rect = self._mil.update(bgr)
        if rect is None:
            self._state = State.LOST
            return TrackStep(frame.index, frame.stamp_ns, State.LOST, events=(Event.LOST,))
        return self._output(frame, rect, ())

    def _output(
        self, frame: Frame, rect: tuple[float, float, float, float], events: tuple[Event, ...]
    ) -> TrackStep:
        x, y, w, h = rect
        # A box starting at pixel x and w wide covers pixels x .. x+w-1: its centre is x + (w-1)/2.
        centre = (y + (h - 1) / 2.0, x + (w - 1) / 2.0)  # (row, col)
        xy = px_to_laser([centre], self._cfg.lrf)[0]
        px = round_px(np.asarray(centre))
        return TrackStep(
            frame.index, frame.stamp_ns, State.TRACKING,
            target_xy_m=(float(xy[0]), float(xy[1])), target_px=(int(px[0]), int(px[1])),
            events=events, lrf_box=Box(round(x), round(y), round(w), round(h)),
        )
