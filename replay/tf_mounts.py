"""Sensor mounts from ``/tf``: transforms that never change in a recording count as static.

Many recordings carry no ``/tf_static``: ROS 1 ``static_transform_publisher`` republishes the
laser and camera mounts on ``/tf`` at a rate, and some robots publish every link there. A mount
is taken from ``/tf`` when every sample of its parent -> child transform read for the rig agrees
within ``TRANSLATION_TOL_M`` and ``ROTATION_TOL``; moving transforms (odometry, a pan-tilt head)
are left out, as is anything touching ``odom`` or ``map``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from replay.decode import TfEdge
from replay.rig import Transform

#: Two samples of one edge closer than this (m, and rotation-matrix entries) are the same pose.
TRANSLATION_TOL_M = 1e-4
ROTATION_TOL = 1e-4
#: Frames whose transforms move with the robot; never a sensor mount.
WORLD_FRAMES = frozenset({"odom", "map", "world"})


def _same(a: Transform, b: Transform) -> bool:
    return bool(np.allclose(a.translation, b.translation, atol=TRANSLATION_TOL_M, rtol=0.0)
                and np.allclose(a.rotation, b.rotation, atol=ROTATION_TOL, rtol=0.0))


def static_in_tf(edges: Iterable[TfEdge]) -> list[TfEdge]:
    """The parent -> child edges of ``/tf`` whose every sample agrees: one edge (the first) each."""
    first: dict[tuple[str, str], TfEdge] = {}
    moving: set[tuple[str, str]] = set()
    for edge in edges:
        _, parent, child, tf = edge
        if parent in WORLD_FRAMES or child in WORLD_FRAMES:
            continue
        key = (parent, child)
        if key not in first:
            first[key] = edge
        elif not _same(first[key][3], tf):
            moving.add(key)
    return [e for k, e in first.items() if k not in moving]


def frames_named(edges: Iterable[TfEdge]) -> set[str]:
    """Every frame a set of tf edges names, as parent or child."""
    return {name for _, parent, child, _ in edges for name in (parent, child)}


def combined_edges(tf_static: Sequence[TfEdge], tf: Sequence[TfEdge]) -> list[TfEdge]:
    """tf_static's edges plus the static ones of /tf that tf_static does not already give."""
    have = {(p, c) for _, p, c, _ in tf_static}
    return [*tf_static, *(e for e in static_in_tf(tf) if (e[1], e[2]) not in have)]
