"""Laser features n0..n5 of LRF_p patches and the metric rho over K candidates (DESIGN 5.1, 5.2).

Everything works on a (K, d, d) stack of binary patches at once; there is no loop per pixel or
per candidate. The camera terms n6, n7 come from ``replay.trackers.camera``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from replay.config import Alg1Config, N0Columns

IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
FloatArray = npt.NDArray[np.float64]

#: Names of the eight rho terms, in the order of ``rho_terms``' columns.
TERM_NAMES = ("n0", "n1", "n2", "n3", "n4", "n5", "n6", "n7")


@dataclass(frozen=True, eq=False)
class PatchFeatures:
    """Laser features of K patches (DESIGN 5.1).

    Attributes:
        f: (K, d) smallest row of a nonzero pixel per column, 0 for an empty column (n0).
        support: (K, d) the non-empty columns U.
        n: (K, 5) n1..n5 as floats.
    """

    f: IntArray
    support: BoolArray
    n: FloatArray

    def __len__(self) -> int:
        return len(self.n)

    def take(self, idx: npt.ArrayLike) -> PatchFeatures:
        """The features of the patches at ``idx`` (an index array or slice)."""
        i = np.asarray(idx)
        return PatchFeatures(self.f[i], self.support[i], self.n[i])


def _count_minima(f: IntArray, u: BoolArray) -> IntArray:
    """n1: local minima of f within each run of support columns, equal neighbours merged.

    A plateau [a, b] of equal values counts when a-1 and b+1 are in the same run and both higher.
    """
    k, d = f.shape
    left_in = np.zeros_like(u)
    left_in[:, 1:] = u[:, 1:] & u[:, :-1]
    right_in = np.zeros_like(u)
    right_in[:, :-1] = u[:, :-1] & u[:, 1:]
    f_left = np.zeros_like(f)
    f_left[:, 1:] = f[:, :-1]
    f_right = np.zeros_like(f)
    f_right[:, :-1] = f[:, 1:]
    start = u & ~(left_in & (f_left == f))
    end = u & ~(right_in & (f_right == f))
    left_higher = left_in & (f_left > f)
    right_higher = right_in & (f_right > f)
    # For every column, the index of the latest plateau start at or before it.
    cols = np.broadcast_to(np.arange(d), (k, d))
    last_start = np.maximum.accumulate(np.where(start, cols, 0), axis=1)
    start_ok = np.take_along_axis(left_higher, last_start, axis=1)
    return np.count_nonzero(end & right_higher & start_ok, axis=1)


def patch_features(stack: npt.NDArray[np.uint8], cfg: Alg1Config) -> PatchFeatures:
    """f, U and n1..n5 of every patch in a (K, d, d) binary stack (DESIGN 5.1)."""
    b = stack != 0
    u = b.any(axis=1)  # (K, d): columns with a nonzero pixel
    f = np.argmax(b, axis=1).astype(np.int64)  # first nonzero row; 0 on empty columns
    d = b.shape[2]

    n1 = _count_minima(f, u)
    both = u[:, :-1] & u[:, 1:]
    jump = np.abs(np.diff(f, axis=1)) > cfg.jump_px
    n2 = np.count_nonzero((u[:, :-1] ^ u[:, 1:]) | (both & jump), axis=1)
    n3 = np.count_nonzero(u, axis=1)
    big = np.iinfo(np.int64).max
    fmax = np.where(u, f, -1).max(axis=1)
    fmin = np.where(u, f, big).min(axis=1)
    n4 = np.where(n3 > 0, fmax - fmin, 0)

    # Pearson correlation of (x, f(x)) over U, as masked sums.
    w = u.astype(np.float64)
    cnt = np.maximum(n3, 1).astype(np.float64)
    x = np.arange(d, dtype=np.float64)
    ff = f.astype(np.float64)
    dx = (x - (w @ x / cnt)[:, None]) * w
    df = (ff - ((w * ff).sum(axis=1) / cnt)[:, None]) * w
    vx = (dx * dx).sum(axis=1)
    vf = (df * df).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = (dx * df).sum(axis=1) / np.sqrt(vx * vf)
    line = (n4 == 0) | (np.abs(np.nan_to_num(r)) >= cfg.sigma_1)
    n5 = (n3 >= cfg.line_min_px) & line

    n = np.stack([n1, n2, n3, n4, n5], axis=1).astype(np.float64)
    return PatchFeatures(f, u, n)


def n0_distance(ref: PatchFeatures, cand: PatchFeatures, columns: N0Columns) -> FloatArray:
    """max_x |f_P(x) - f_Pi(x)| for one reference against K candidates (DESIGN 5.2).

    ``all`` is the paper's literal reading (every column, f = 0 when empty). ``common`` takes only
    the columns non-empty in both patches; with no common column it costs d, the worst value, so
    that a patch sharing nothing with the reference never looks like it.
    """
    diff = np.abs(cand.f - ref.f[0])
    if columns == N0Columns.ALL:
        return diff.max(axis=1).astype(np.float64)
    common = cand.support & ref.support[0]
    worst = float(cand.f.shape[1])
    out = np.where(common, diff, -1).max(axis=1).astype(np.float64)
    return np.where(common.any(axis=1), out, worst)


def rho_terms(
    ref: PatchFeatures, cand: PatchFeatures, camera: FloatArray, cfg: Alg1Config
) -> FloatArray:
    """The eight weighted terms of rho(P, Pi) for K candidates: (K, 8), columns TERM_NAMES.

    Args:
        ref: features of the reference P (one patch).
        cand: features of the K candidates.
        camera: (K, 2) n6, n7 of each candidate.
        cfg: weights lambda_0..lambda_7 and the n0 variant.
    """
    raw = np.empty((len(cand), 8), dtype=np.float64)
    raw[:, 0] = n0_distance(ref, cand, cfg.n0_columns)
    raw[:, 1:6] = np.abs(cand.n - ref.n[0])
    raw[:, 6:8] = camera
    return raw * np.asarray(cfg.lambdas, dtype=np.float64)


def rho(ref: PatchFeatures, cand: PatchFeatures, camera: FloatArray, cfg: Alg1Config) -> FloatArray:
    """rho(P, Pi) (Eq. 4) for K candidates: (K,)."""
    return rho_terms(ref, cand, camera, cfg).sum(axis=1)


def sunflower_offsets(k: int, radius_px: float) -> IntArray:
    """The fixed candidate pattern: r_i = radius*sqrt((i-0.5)/K), angle i*pi*(3-sqrt(5)), i=1..K.

    Rounded to whole pixels as (d_row, d_col); an offset that rounding would push beyond the
    radius is truncated towards zero instead, so every point stays within it. Deterministic, so
    runs are reproducible.
    """
    i = np.arange(1, k + 1, dtype=np.float64)
    r = radius_px * np.sqrt((i - 0.5) / k)
    a = i * np.pi * (3.0 - np.sqrt(5.0))
    exact = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    rounded = np.floor(exact + 0.5)
    outside = np.hypot(rounded[:, 0], rounded[:, 1]) > radius_px
    rounded[outside] = np.trunc(exact[outside])
    return rounded.astype(np.int64)
