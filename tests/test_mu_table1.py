"""mu (paper Eq. 5) on the paper's own Table 1, from per-run rows that sum to its totals."""

from __future__ import annotations

import pytest
from runs_synth import make_table

from replay.config import ScoringConfig
from replay.scoring import mu, score_run


def rows(n: int, sum_l_m: float, route_m: float, n_fp: int) -> list[dict]:
    """n runs of a route_m route whose l sum to sum_l_m, the first n_fp ending on an FP."""
    return [{"l_m": sum_l_m / n, "L_m": route_m, "fp": int(i < n_fp)} for i in range(n)]


@pytest.mark.parametrize(("group", "runs", "expected", "printed"), [
    ("MIL sim 0.5 m/s", rows(100, 28.2 * 100, 38, 41), 0.5 * (1 + 28.2 / 38 - 41 / 100), 0.67),
    ("MIL sim 0.9 m/s", rows(100, 24.1 * 100, 38, 49), 0.5 * (1 + 24.1 / 38 - 49 / 100), 0.57),
    ("MIL real world", rows(30, 19.1 * 30, 30, 14), 0.5 * (1 + 19.1 / 30 - 14 / 30), 0.59),
    ("alg1 sim 0.5 m/s", rows(100, 38 * 100, 38, 0), 1.0, 1.0),
    ("alg1 sim 0.9 m/s", rows(100, 38 * 100, 38, 0), 1.0, 1.0),
])
def test_table1(group: str, runs: list[dict], expected: float, printed: float) -> None:
    got = mu(runs)
    assert got["mu"] == pytest.approx(expected), group
    assert round(got["mu"], 2) == printed, group
    assert got["N"] == len(runs)
    assert got["sum_L_m"] == pytest.approx(len(runs) * runs[0]["L_m"])


def test_table1_real_alg1_is_098_not_the_printed_089() -> None:
    """Table 1 prints mu = 0.89 for alg1 in the real world (28.9 of 30 m, 0 FP in 30 runs).

    Eq. 5 gives 0.5 * (1 + 28.9/30 - 0/30) = 0.9817; 0.89 cannot come from these inputs (it
    would need sum(l)/sum(L) = 0.78, i.e. 23.4 m of 30). We follow Eq. 5.
    """
    got = mu(rows(30, 28.9 * 30, 30, 0))
    assert got["mu"] == pytest.approx(0.5 * (1 + 28.9 / 30 - 0 / 30))
    assert round(got["mu"], 2) == 0.98
    assert round(got["mu"], 2) != 0.89


def test_mu_from_scored_runs() -> None:
    """Four scored tables: two full, one ending on an FP at frame 40, one lost at frame 20."""
    cfg = ScoringConfig()
    tables = [make_table(100), make_table(100), make_table(100, fp=[40]),
              make_table(100, lost=range(20, 50))]
    papers = [score_run(t, cfg).paper for t in tables]
    step = 0.05
    got = mu(papers)
    assert (got["N"], got["N_f"]) == (4, 1)
    assert got["sum_l_m"] == pytest.approx((99 + 99 + 40 + 20) * step)
    assert got["mu"] == pytest.approx(0.5 * (1 + (99 + 99 + 40 + 20) / (4 * 99) - 1 / 4))


def test_mu_bounds() -> None:
    assert mu(rows(10, 0.0, 38, 10))["mu"] == 0.0
    assert mu(rows(10, 380.0, 38, 0))["mu"] == 1.0
    assert mu([])["mu"] is None
