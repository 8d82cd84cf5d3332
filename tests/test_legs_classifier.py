"""The shipped leg classifier on simulator frames it was not trained on (seeds it never saw)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from replay.legs_config import LegsConfig
from replay.legs_model import load_model
from replay.legs_train import precision_recall, sim_samples

pytest.importorskip("pybullet")

#: The shipped model was trained on seeds 0 and 1 (see its manifest); these frames are new.
SEED = 7


def held_back(name: str, duration_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from replay.sim.scenario import builtin_scenario

    sc = dataclasses.replace(builtin_scenario(name), seed=SEED, name=f"{name}_s{SEED:03d}")
    s = sim_samples(sc, LegsConfig(), duration_s=duration_s)
    return s.x, s.y, load_model("").forest.predict(s.x)


def test_legs_are_told_from_walls_and_table_legs() -> None:
    x, y, p = held_back("hard_furniture", 16.0)  # the table comes into view after 10 s
    assert y.sum() > 50
    assert (y == 0).sum() > 50
    pr = precision_recall(y, p)
    assert pr["precision"] >= 0.85, pr
    assert pr["recall"] >= 0.85, pr
    # leg-sized non-legs (table, chair and pillar legs: narrow, few points) are mostly refused
    small = (y == 0) & (x[:, 3] < 0.2)
    assert small.sum() >= 10
    assert np.mean(p[small] < 0.5) >= 0.8
    # walls (wide clusters) all are
    wide = (y == 0) & (x[:, 3] > 0.5)
    assert wide.sum() >= 10
    assert np.all(p[wide] < 0.5)


def test_the_manifest_names_other_seeds() -> None:
    sources = [r["source"] for r in load_model("").manifest["recordings"]]
    assert sources
    assert not any(s.endswith(f"_s{SEED:03d}") for s in sources)
