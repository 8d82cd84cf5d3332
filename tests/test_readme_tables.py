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
