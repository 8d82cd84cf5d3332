"""Scan clustering and the nearest-object initialisation shared by alg1 and mil (DESIGN 5.4, 6).

A cluster is a run of consecutive valid returns (beam order, invalid beams skipped) whose
neighbouring points are closer than ``cluster_gap_m``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from replay.config import InitConfig
from replay.types import FloatArray, Scan


@dataclass(frozen=True, eq=False)
class Clusters:
    """The valid returns of a scan grouped into clusters.

    Attributes:
        beams: (N,) beam index of every valid return.
        labels: (N,) cluster number of every valid return, 0..M-1 in beam order.
        centroids_xy_m: (M, 2) mean laser-frame point of each cluster.
        sizes: (M,) number of returns in each cluster.
    """

    beams: npt.NDArray[np.int64]
    labels: npt.NDArray[np.int64]
    centroids_xy_m: FloatArray
    sizes: npt.NDArray[np.int64]


def cluster_scan(scan: Scan, gap_m: float) -> Clusters:
    """Split the valid returns of ``scan`` where neighbouring points are ``gap_m`` or more apart."""
    beams = np.flatnonzero(scan.valid)
    pts = scan.points_xy[beams]
    if len(beams) == 0:
        empty = np.zeros(0, dtype=np.int64)
        return Clusters(empty, empty, np.zeros((0, 2)), empty)
    gaps = np.hypot(*(pts[1:] - pts[:-1]).T) >= gap_m
    labels = np.concatenate([[0], np.cumsum(gaps)]).astype(np.int64)
    sizes = np.bincount(labels).astype(np.int64)
    cx = np.bincount(labels, weights=pts[:, 0]) / sizes
    cy = np.bincount(labels, weights=pts[:, 1]) / sizes
    return Clusters(beams, labels, np.stack([cx, cy], axis=1), sizes)


def object_centroids(scan: Scan, cfg: InitConfig) -> FloatArray:
    """(M, 2) centroids of clusters with at least ``cluster_min_returns`` returns (the search)."""
    c = cluster_scan(scan, cfg.cluster_gap_m)
    return c.centroids_xy_m[c.sizes >= cfg.cluster_min_returns]


def nearest_object(scan: Scan, cfg: InitConfig) -> FloatArray | None:
    """psi~ in metres: the centroid of the cluster of the nearest return in the initial sector.

    The nearest valid return with |bearing| <= ``init_sector_deg`` and range <=
    ``init_max_range_m`` (ties to the lower beam) picks the cluster; None when there is none.
    """
    c = cluster_scan(scan, cfg.cluster_gap_m)
    if len(c.beams) == 0:
        return None
    r = scan.ranges_m[c.beams]
    a = scan.angles[c.beams]
    ok = (np.abs(a) <= np.radians(cfg.init_sector_deg)) & (r <= cfg.init_max_range_m)
    if not ok.any():
        return None
    nearest = int(np.argmin(np.where(ok, r, np.inf)))
    return np.asarray(c.centroids_xy_m[c.labels[nearest]], dtype=np.float64)
