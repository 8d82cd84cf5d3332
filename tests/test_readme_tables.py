"""benchmarks/readme_tables.py: marked README blocks are found, diffed and replaced exactly."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import readme_tables as rt  # noqa: E402

TEXT = "intro\n\n<!-- table:demo -->\n| a |\n|---|\n| 1 |\n<!-- /table:demo -->\n\nafter\n"


def test_blocks_round_trip() -> None:
    assert rt.current(TEXT, "demo") == "| a |\n|---|\n| 1 |"
    assert rt.diff(TEXT, "demo", "| a |\n|---|\n| 1 |\n") == ""
    d = rt.diff(TEXT, "demo", "| a |\n|---|\n| 2 |")
    assert "-| 1 |" in d
    assert "+| 2 |" in d
    new = rt.replace(TEXT, "demo", "| a |\n|---|\n| 2 |")
    assert new == TEXT.replace("| 1 |", "| 2 |")
    with pytest.raises(ValueError, match="no <!-- table:other -->"):
        rt.current(TEXT, "other")


def test_readme_marks_every_table() -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    for name in rt.TABLES:
        assert rt.current(text, name).startswith("| ")
    assert "mil (30 deg)" in rt.current(text, "variants")


def test_diff_and_write_through_main(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    readme = tmp_path / "README.md"
    readme.write_text(TEXT)
    monkeypatch.setattr(rt, "TABLES", {"demo": lambda work: "| a |\n|---|\n| 3 |"})
    assert rt.main(["--diff", "--readme", str(readme)]) == 1
    assert readme.read_text() == TEXT
    assert rt.main(["--write", "--readme", str(readme)]) == 0
    assert "| 3 |" in readme.read_text()
    assert rt.main(["--diff", "--readme", str(readme)]) == 0


def test_causes_table_sums_episodes_per_tracker_and_names_each_groups_main_cause() -> None:
    import hard_suite as hs

    runs = [  # two runs of one tracker in two groups, one of another tracker
        {"label": "a", "group": "g1", "fp_scoring": 2, "fp_gate": 1, "lost_search": 1},
        {"label": "a", "group": "g2", "fp_gate": 3, "lost_search": None},
        {"label": "b", "group": "g1", "lost_init": 4},
    ]
    lines = hs.causes_markdown(runs, ["a", "b"]).splitlines()
    head = [c.strip() for c in lines[0].strip("|").split("|")]
    rows = {(r[0], r[1]): r for r in ([c.strip() for c in line.strip("|").split("|")]
                                      for line in lines[2:])}
    fp_a = dict(zip(head, rows[("a", "false positive")], strict=True))
    assert fp_a["episodes"] == "6"  # 2 + 1 + 3
    assert (fp_a["scoring"], fp_a["gate"], fp_a["search"]) == ("2", "4", "0")
    assert fp_a["most common cause per group"] == "g1 scoring 2/3; g2 gate 3/3"
    lost_b = dict(zip(head, rows[("b", "lost")], strict=True))
    assert (lost_b["episodes"], lost_b["init"]) == ("4", "4")
    assert dict(zip(head, rows[("b", "false positive")], strict=True))[
        "most common cause per group"] == "-"


def test_perf_table_reads_each_figure_from_its_benchmark_output(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    outputs = {
        "ingest.py": "cpu time: frame assembly 1.0 s for 9 frames (9 frames/s); bare AnyReader "
                     "loop 0.8 s; ratio 1.25 (target <= 1.5)\n"
                     "peak memory (rss): 1x 10.0 MiB, 10x 11.0 MiB; ratio 1.10 (target <= 1.2)\n",
        "tracker.py": "ratio alg1 own work / LRF TrackerMIL update:    0.210 (target <= 0.3)\n"
                      "  legs step (whole)                            2.10  (target <= 3 ms)\n"
                      "ratio legs step / camera TrackerMIL update:     0.040 (target < 0.1)\n"
                      "ratio fusion own work / camera TrackerMIL update: 0.150 (target <= 0.5)\n",
        "rerun_overhead.py": "ratio with/without (best): 1.020x  (median: 1.050x)  target\n"
                             ".rrd size (full): 9.50 MB = 19.0 MB per minute of recording\n",
        "sim.py": " tiny: 1.000 CPU s per simulated s -> 1.00x real time on one core\n"
                  "  egl: 0.200 CPU s per simulated s -> 5.00x real time on one core\n",
        "batch.py": "throughput 2 vs 1 workers: 1.90x (target >= 1.8x on 2 cores)\n"
                    "results identical 1 vs 2 workers: True\n"
                    "ray overhead vs local 2 workers: 1.20x wall time (+0.90 s per unit), 2x\n",
    }
    monkeypatch.setattr(rt, "_bench", lambda args: outputs[args[0]])
    lines = rt.perf(tmp_path).splitlines()
    cells = [line.split("|")[-2].strip() for line in lines[2:]]
    assert lines[-1].startswith("| load average while measuring")
    assert cells[0] == "1.25x (mcap), 1.25x (sqlite3), 1.25x (ros1)"
    assert cells[1] == "1.10x RSS"
    assert cells[2] == "0.210"
    assert cells[3] == "1.02x best, 1.05x median; 19 MB of .rrd a minute"
    assert cells[4] == "0.150"
    assert cells[5] == "2.10 ms, 0.040 of an update"
    assert cells[6] == "tiny 1.00x, egl 5.00x"
    assert cells[7] == "1.90x; results identical on 1 and 2 workers: true; Ray +0.90 s per unit"


def test_full_protocol_table_is_the_one_the_committed_results_give(tmp_path: Path) -> None:
    """The README's full-scale table is computed from docs/protocol/ alone, so it cannot drift
    from the committed results."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert rt.diff(text, "full", rt.full(tmp_path)) == ""
