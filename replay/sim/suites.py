"""Scenario suites: the paper's experiment grid and the hard cases (DESIGN 12).

- ``paper``: speeds 0.5 and 0.9 m/s x clothing trousers and skirt; ``runs`` recordings per
  combination (so ``4 * runs`` in all, the paper used 100 per speed). Run ``i`` has seed
  ``seed + i``, which draws the start gap (uniform 0.2 to 1.8 m), the sensor noise and a small
  perturbation of the route's inner waypoints (+-0.15 m, uniform). A run lasts the whole
  walk plus 5 s (at most the base scenario's ``duration_s``). Names read
  ``paper_trousers_v0.5_s003``.
- ``hard`` (the paper's future work, docs/scenarios.md has the table of cases): the shipped
  ``scenarios/hard/*.toml``, about 24 cases in 10 groups (look-alikes, crossings, oncoming
  people, leg-like furniture, chairs, walls and doors, stop/turn/sit, occlusion, clothing the
  colour of the walls, speeds). ``runs`` recordings per case (default HARD_RUNS), run ``i``
  with seed ``seed + i``, which also draws each case's ``[vary]`` table (start gap, speed,
  timing); names read ``crossing_ltr_s000``. Every case names its ``group``, which the
  recording carries, so ``replay score --group-by group`` groups the suite.

The seven single-file ``hard_*.toml`` scenarios at the top of ``scenarios/`` are the first
hard examples (``replay sim replay/sim/scenarios/hard_crossing.toml``); they are not the suite.
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Iterator

import numpy as np

from replay.sim.scenario import (
    Clothing,
    Colors,
    Scenario,
    builtin_names,
    builtin_scenario,
    min_start_gap_m,
)

PAPER_SPEEDS_MPS = (0.5, 0.9)
#: Recordings per hard case when ``runs`` is not given.
HARD_RUNS = 3
PAPER_CLOTHING = (Clothing.TROUSERS, Clothing.SKIRT)
ROUTE_JITTER_M = 0.15
#: A paper run lasts the walk along the whole route plus this (the person stands at the end).
END_MARGIN_S = 5.0
SKIRT_COLORS = Colors(top=(0.9, 0.85, 0.3, 1.0), bottom=(0.55, 0.1, 0.45, 1.0))


class Suite(enum.StrEnum):
    PAPER = "paper"
    HARD = "hard"


def paper_variant(base: Scenario, speed_mps: float, clothing: Clothing, seed: int) -> Scenario:
    """One paper run: the base scenario at a speed and clothing, varied by ``seed``."""
    rng = np.random.default_rng([seed, 1])  # a stream apart from the sensor noise's
    gap = max(float(rng.uniform(0.2, 1.8)), min_start_gap_m(clothing))  # never in the robot
    route = list(base.target.route)
    for i in range(1, len(route) - 1):
        dx, dy = rng.uniform(-ROUTE_JITTER_M, ROUTE_JITTER_M, 2)
        route[i] = (route[i][0] + float(dx), route[i][1] + float(dy))
    colors = base.target.colors if clothing is Clothing.TROUSERS else SKIRT_COLORS
    target = dataclasses.replace(base.target, speed_mps=speed_mps, clothing=clothing,
                                 route=tuple(route), colors=colors)
    walk_s = _route_length(route) / speed_mps + END_MARGIN_S
    return dataclasses.replace(
        base, name=f"paper_{clothing.value}_v{speed_mps:g}_s{seed:03d}", seed=seed,
        target=target, robot=dataclasses.replace(base.robot, start_gap_m=gap),
        duration_s=min(base.duration_s, walk_s))


def _route_length(route: list[tuple[float, float]]) -> float:
    pts = np.asarray(route, dtype=np.float64)
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def hard_cases() -> list[Scenario]:
    """The hard suite's cases (one scenario each), ordered by group, then name."""
    cases = [builtin_scenario(n) for n in builtin_names("hard")]
    return sorted(cases, key=lambda sc: (sc.group, sc.name))


def suite(name: Suite | str, *, runs: int | None = None, seed: int = 0) -> Iterator[Scenario]:
    """The scenarios of a suite, in a stable order (``runs``: 1 per paper combination and
    HARD_RUNS per hard case unless given)."""
    which = Suite(name)
    if which is Suite.PAPER:
        base = builtin_scenario("paper")
        for speed in PAPER_SPEEDS_MPS:
            for clothing in PAPER_CLOTHING:
                for i in range(1 if runs is None else runs):
                    yield paper_variant(base, speed, clothing, seed + i)
        return
    for sc in hard_cases():
        for i in range(HARD_RUNS if runs is None else runs):
            yield dataclasses.replace(sc, seed=seed + i, name=f"{sc.name}_s{seed + i:03d}")
