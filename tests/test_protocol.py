"""`replay protocol` end to end: simulate a tiny paper suite, run both trackers, Table 1, resume."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from replay.cli import app

pytest.importorskip("pybullet")


def test_protocol_simulates_replays_reports_and_resumes(tmp_path: Path) -> None:
    out = tmp_path / "protocol"
    args = ["protocol", "--runs", "1", "--duration-s", "2", "--workers", "2", "--out", str(out),
            "--set", "alg1.n0_columns=common"]
    first = CliRunner().invoke(app, args)
    assert first.exit_code == 0, first.output
    recordings = sorted(p.name for p in (out / "recordings").iterdir() if p.is_dir())
    assert recordings == sorted(f"paper_{c}_v{v}_s000" for v in ("0.5", "0.9")
                                for c in ("skirt", "trousers"))
    text = (out / "protocol.md").read_text()
    assert "4 recordings of the `paper` suite" in text
    assert "8 tracker runs" in text
    assert "paper MIL sim 0.5" in text  # the paper's Table 1 beside ours
    assert "Total accuracy score" in text
    assert (out / "report" / "table1.csv").is_file()
    summaries = list((out / "units").rglob("summary.json"))
    assert len(summaries) == 8
    alg1 = [json.loads(p.read_text()) for p in summaries]
    assert {s["trackers"].get("alg1", {}).get("config", {}).get("n0_columns") for s in alg1} \
        >= {"common"}
    marks = {p: p.stat().st_mtime_ns for p in (out / "units").rglob("unit.json")}
    assert len(marks) == 8
    again = CliRunner().invoke(app, args)
    assert again.exit_code == 0, again.output
    assert {p: p.stat().st_mtime_ns for p in marks} == marks  # nothing was recomputed
