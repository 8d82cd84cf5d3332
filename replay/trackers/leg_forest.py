"""Random-forest inference from plain tree arrays: P(leg) without scikit-learn or pickle.

A forest is the concatenation of its trees' nodes. Node i tests ``x[feature[i]] <= threshold[i]``
and goes to ``left[i]`` or ``right[i]``; a leaf has ``left[i] == -1`` and holds ``value[i]``, the
share of leg samples that reached it (scikit-learn's ``tree_.value`` normalised, for the leg
class). P(leg) is the mean of the leaves reached over the trees, as
``RandomForestClassifier.predict_proba`` computes it. All trees are walked at once, one depth
level per numpy step.
"""

from __future__ import annotations

from dataclasses import dataclass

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

    def predict(self, x: FloatArray) -> FloatArray:
        """P(leg) of each row of the (M, n_features) feature matrix ``x``."""
        # scikit-learn compares float32 features with float64 thresholds: do the same
        xs = np.asarray(x, dtype=np.float64).reshape(-1, self.n_features)
        xs = xs.astype(np.float32).astype(np.float64)
        m = len(xs)
        if m == 0:
            return np.zeros(0, dtype=np.float64)
        node = np.broadcast_to(self.roots, (m, len(self.roots))).copy()
        rows = np.arange(m)[:, None]
        for _ in range(self.max_depth):
            left = self.left[node]
            inner = left >= 0
            if not inner.any():
                break
            go_left = xs[rows, self.feature[node]] <= self.threshold[node]
            node = np.where(inner, np.where(go_left, left, self.right[node]), node)
        return np.asarray(self.value[node].mean(axis=1), dtype=np.float64)
