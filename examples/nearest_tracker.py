"""An example of a user's own tracker: follow the laser object nearest to the last estimate.

Run it with ``replay run BAG -t nearest_tracker:NearestObject`` from this folder (or with this
folder on ``PYTHONPATH``). It follows the protocol of docs/trackers.md: ``reset`` takes the rig,
its config (built from ``config_class``) and the run's seed; ``step`` takes a Frame and returns a
TrackStep; it does no I/O, no printing and no Rerun logging.

At the first frame it takes the nearest object ahead; afterwards the object nearest to its last
estimate, when that is within ``gate_m``; otherwise it reports no target (state ``searching``)
and looks again next frame. Every object it sees is a person track, so CLEAR MOT can count them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from replay.rig import Rig
from replay.trackers.base import PersonTrack, State, TrackStep
from replay.trackers.clusters import cluster_scan
from replay.types import Frame


@dataclass(frozen=True)
class NearestObjectConfig:
    """The ``[nearest]`` config section."""

    cluster_gap_m: float = 0.10
    min_returns: int = 3
    init_max_range_m: float = 2.5
    init_sector_deg: float = 60.0
    gate_m: float = 0.5
    #: Objects further than this are not reported as person tracks (walls, furniture far off).
    track_max_range_m: float = 3.0


class NearestObject:
    """Follows the nearest laser object; see the module docstring."""

    name = "nearest"
    config_class = NearestObjectConfig

    def reset(self, rig: Rig, config: NearestObjectConfig, *, seed: int = 0) -> None:
        self.cfg = config
        self.last: tuple[float, float] | None = None
        self.ids: dict[int, tuple[float, float]] = {}  # track id -> last position
        self.next_id = 1

    def _objects(self, frame: Frame) -> Any:
        cl = cluster_scan(frame.scan, self.cfg.cluster_gap_m)
        xy = cl.centroids_xy_m[cl.sizes >= self.cfg.min_returns]
        return xy[np.hypot(xy[:, 0], xy[:, 1]) <= self.cfg.track_max_range_m]

    def step(self, frame: Frame) -> TrackStep:
        objects = self._objects(frame)
        pick: int | None = None
        if len(objects) and self.last is None:
            rng = np.hypot(objects[:, 0], objects[:, 1])
            ahead = (np.abs(np.arctan2(objects[:, 1], objects[:, 0]))
                     <= math.radians(self.cfg.init_sector_deg)) & (rng <= self.cfg.init_max_range_m)
            if ahead.any():
                pick = int(np.flatnonzero(ahead)[np.argmin(rng[ahead])])
        elif len(objects) and self.last is not None:
            d = np.hypot(objects[:, 0] - self.last[0], objects[:, 1] - self.last[1])
            if d.min() <= self.cfg.gate_m:
                pick = int(np.argmin(d))
        ids = self._associate(objects)
        tracks = tuple(PersonTrack(ids[k], (float(x), float(y)), is_target=k == pick)
                       for k, (x, y) in enumerate(objects))
        if pick is None:
            state = State.INIT if self.last is None else State.SEARCHING
            return TrackStep(frame.index, frame.stamp_ns, state, tracks=tracks)
        self.last = (float(objects[pick, 0]), float(objects[pick, 1]))
        return TrackStep(frame.index, frame.stamp_ns, State.TRACKING, target_xy_m=self.last,
                         tracks=tracks)

    def _associate(self, objects: Any) -> list[int]:
        """Keep an object's id when it is within the gate of a track of the last frame."""
        free = dict(self.ids)
        out = []
        for x, y in objects:
            near = min(free, key=lambda k: math.hypot(free[k][0] - x, free[k][1] - y),
                       default=None)
            if near is not None and math.hypot(free[near][0] - x,
                                               free[near][1] - y) <= self.cfg.gate_m:
                out.append(near)
                del free[near]
            else:
                out.append(self.next_id)
                self.next_id += 1
        self.ids = {k: (float(x), float(y)) for k, (x, y) in zip(out, objects, strict=True)}
        return out
