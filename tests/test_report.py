"""Table 1 style reports: table contents, bootstrap intervals, the paper reference, grouping."""

from __future__ import annotations

from pathlib import Path

import pytest
from runs_synth import make_table, write_run

from replay.corpus import group_keys, score_corpus
from replay.report import PAPER_TABLE1, bootstrap_mu, build_report, paper_mu_eq5, write_report


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory):
    root = tmp_path_factory.mktemp("rep") / "runs"
    for k in range(4):
        write_run(root, f"paper_skirt_v0.5_s00{k}", {"alg1": make_table(60),
                                                      "mil": make_table(60, fp=[10 * (k + 1)])})
    return score_corpus([root], group_by="speed", keep_frames=True)


def test_table_cells(corpus) -> None:
    rep = build_report(corpus, n_boot=300)
    assert rep.columns == ["alg1 0.5", "mil 0.5"]
    cells = dict(rep.rows)
    assert cells["Number of experiments"] == {"alg1 0.5": "4", "mil 0.5": "4"}
    assert cells["Total false positives number"]["mil 0.5"] == "4"
    # mil: l = (10 + 20 + 30 + 40) steps of 0.05 m over 4 runs of 59 steps, every run an FP.
    assert cells["Total accuracy score"]["mil 0.5"] == f"{0.5 * (1 + 100 / (4 * 59) - 1):.2f}"
    assert cells["Average distance traveled by robot, m"]["mil 0.5"] == f"{100 * 0.05 / 4:.1f}"
    assert cells["Total accuracy score"]["alg1 0.5"] == "1.00"
    assert cells["mu 95% bootstrap interval"]["alg1 0.5"] == "[1.00, 1.00]"
    assert rep.csv().splitlines()[0] == "row,alg1 0.5,mil 0.5"


def test_bootstrap_is_seeded_and_brackets_mu() -> None:
    rows = [{"scored": True, "l_m": float(i), "L_m": 10.0, "fp": i % 2} for i in range(10)]
    a, b = bootstrap_mu(rows, n_boot=500, seed=1), bootstrap_mu(rows, n_boot=500, seed=1)
    assert a == b
    mu = 0.5 * (1 + 45 / 100 - 5 / 10)
    assert a[0] < mu < a[1]
    assert bootstrap_mu([], n_boot=10) == (None, None)


def test_paper_reference_columns() -> None:
    assert paper_mu_eq5(PAPER_TABLE1["paper MIL sim 0.5"]) == pytest.approx(
        0.5 * (1 + 28.2 / 38 - 41 / 100))
    assert round(paper_mu_eq5(PAPER_TABLE1["paper Alg1 real"]), 2) == 0.98
    assert PAPER_TABLE1["paper Alg1 real"]["mu_printed"] == 0.89


def test_report_with_reference_and_plots(corpus, tmp_path: Path) -> None:
    rep = build_report(corpus, paper_reference=True, n_boot=200)
    assert "paper MIL sim 0.9" in rep.columns
    assert dict(rep.rows)["mu by Eq. 5"]["paper Alg1 real"] == "0.98"
    written = write_report(rep, tmp_path)
    assert {p.name for p in written} >= {"mu.png", "error_vs_distance.png", "fp_topview.png"}
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in written if p.suffix == ".png")


@pytest.mark.parametrize(("name", "summary", "expected"), [
    ("paper_trousers_v0.5_s003", {}, ("0.5", "trousers", "paper_trousers_v0.5")),
    ("01_paper_skirt_v0.9", {}, ("0.9", "skirt", "paper_skirt_v0.9")),
    ("hallway", {"recording": {"scenario": {"name": "hard_crossing", "speed_mps": 0.7,
                                            "clothing": "skirt"}}},
     ("0.7", "skirt", "hard_crossing")),
    ("lab_walk", {}, ("unknown", "unknown", "lab_walk")),
])
def test_group_keys(name: str, summary: dict, expected: tuple[str, str, str]) -> None:
    g = group_keys(name, summary)
    assert (g["speed"], g["clothing"], g["scenario"]) == expected


def test_measured_speed_is_the_fallback() -> None:
    assert group_keys("lab_walk", {}, measured_speed_mps=0.46)["speed"] == "0.5"
