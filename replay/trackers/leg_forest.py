"""Random-forest inference from plain tree arrays: P(leg) without scikit-learn or pickle.

A forest is the concatenation of its trees' nodes. Node i tests ``x[feature[i]] <= threshold[i]``
and goes to ``left[i]`` or ``right[i]``; a leaf has ``left[i] == -1`` and holds ``value[i]``, the
share of leg samples that reached it (scikit-learn's ``tree_.value`` normalised, for the leg
class). P(leg) is the mean of the leaves reached over the trees, as
``RandomForestClassifier.predict_proba`` computes it. All trees are walked at once, one depth
level per numpy step.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from replay.types import FloatArray

#: The arrays of an exported forest, with their dtypes.
FOREST_ARRAYS = {
    "feature": np.int32, "threshold": np.float64, "left": np.int32, "right": np.int32,
    "value": np.float64, "roots": np.int32,
}


@dataclass(frozen=True, eq=False)
class LegForest:
    """An exported random forest (see the module docstring)."""

    feature: npt.NDArray[np.int32]
    threshold: FloatArray
    left: npt.NDArray[np.int32]
    right: npt.NDArray[np.int32]
    value: FloatArray
    roots: npt.NDArray[np.int32]
    n_features: int
    max_depth: int
    #: The walking tables of :meth:`predict` (made on first use).
    _tables: list[np.ndarray] = field(default_factory=list, repr=False)

    @staticmethod
    def from_arrays(arrays: dict[str, np.ndarray], n_features: int) -> LegForest:
        """Check shapes and indices; raises ValueError naming the first problem."""
        a = {k: np.asarray(arrays[k]).astype(t, casting="same_kind")
             for k, t in FOREST_ARRAYS.items()}
        n = len(a["feature"])
        for k in ("threshold", "left", "right", "value"):
            if a[k].shape != (n,):
                raise ValueError(f"array {k!r} has shape {a[k].shape}, expected ({n},)")
        if a["roots"].ndim != 1 or len(a["roots"]) == 0:
            raise ValueError("array 'roots' must list at least one tree")
        leaf = a["left"] < 0
        inner = ~leaf
        for k in ("left", "right"):
            if np.any(inner & ((a[k] < 0) | (a[k] >= n))):
                raise ValueError(f"array {k!r} points outside the forest")
        if np.any(inner & ((a["feature"] < 0) | (a["feature"] >= n_features))):
            raise ValueError(f"a node tests a feature outside 0..{n_features - 1}")
        if np.any((a["roots"] < 0) | (a["roots"] >= n)):
            raise ValueError("array 'roots' points outside the forest")
        if not np.all(np.isfinite(a["value"][leaf])):
            raise ValueError("a leaf value is not finite")
        # Children come after their parent in every tree (scikit-learn's layout), so walking
        # never loops; the depth bound is the number of nodes on the longest path.
        if np.any(inner & ((a["left"] <= np.arange(n)) | (a["right"] <= np.arange(n)))):
            raise ValueError("a child does not come after its parent")
        depth = np.zeros(n, dtype=np.int64)
        for i in range(n):
            if inner[i]:
                depth[a["left"][i]] = depth[a["right"][i]] = depth[i] + 1
        feature = np.where(leaf, 0, a["feature"]).astype(np.int32)
        return LegForest(feature, a["threshold"], a["left"], a["right"], a["value"], a["roots"],
                         n_features, int(depth.max()) + 1)

    def _walk_tables(self) -> list[np.ndarray]:
        """Per slot ``2 i + g`` (node i, test result g = 1 when ``x[feature[i]] <= threshold[i]``):
        the node's feature and threshold, the slot ``2 c`` of the child c it goes to (left for 1,
        right for 0; a leaf is its own child), and the node's leaf value."""
        if not self._tables:
            n = len(self.feature)
            ids = np.arange(n)
            leaf = self.left < 0
            child = np.empty(2 * n, dtype=np.int64)
            child[0::2] = 2 * np.where(leaf, ids, self.right)
            child[1::2] = 2 * np.where(leaf, ids, self.left)
            self._tables[:] = [np.repeat(self.feature.astype(np.int64), 2),
                               np.repeat(self.threshold, 2), child, np.repeat(self.value, 2)]
        return self._tables

    def predict(self, x: FloatArray) -> FloatArray:
        """P(leg) of each row of the (M, n_features) feature matrix ``x``.

        A walker of row r stands on the even slot ``s = 2 i`` of node i and moves to
        ``child[s + (x_r[feature[s]] <= threshold[s])]``; after ``max_depth - 1`` moves every
        walker stands on a leaf (a leaf's slots lead to itself).
        """
        # scikit-learn compares float32 features with float64 thresholds: do the same
        xs = np.asarray(x, dtype=np.float64).reshape(-1, self.n_features)
        xs = xs.astype(np.float32).astype(np.float64)
        m = len(xs)
        if m == 0:
            return np.zeros(0, dtype=np.float64)
        feature, threshold, child, value = self._walk_tables()
        flat = xs.reshape(-1)
        row = (self.n_features * np.arange(m))[:, None]
        slot = np.repeat(2 * self.roots.astype(np.int64)[None, :], m, axis=0)
        for _ in range(self.max_depth - 1):
            slot = child[slot + (flat[row + feature[slot]] <= threshold[slot])]
        return np.asarray(value[slot].mean(axis=1), dtype=np.float64)
