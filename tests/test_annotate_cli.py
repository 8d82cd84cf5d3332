"""annotate add refuses unknown trackers and times outside the recording and leaves no lock
file; suggest merges findings across short gaps and ranks them."""

from __future__ import annotations

from pathlib import Path

import pytest
from runs_synth import NS, T0_NS, make_table, write_run
from typer.testing import CliRunner

from replay.annotations import load_annotations
from replay.cli import app
from replay.suggest import flagged_frames, merge_and_rank, suggest_run, suggest_table
from replay.writers import BagFormat
from tests.bags import BagSpec, tiago_bag


@pytest.fixture(scope="module")
def rec(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tiago_bag(tmp_path_factory.mktemp("rec") / "walk.mcap", BagFormat.MCAP,
                     BagSpec(duration_s=2.0))


@pytest.mark.parametrize(("args", "why"), [
    (["-t", "nosuch", "--at", "0.5"], "unknown tracker"),
    (["-t", "mil", "--at", "5"], "outside the recording"),
    (["-t", "mil", "--at", "-0.5"], "outside the recording"),
    (["-t", "mil", "--at", "0.5", "--until", "9"], "outside the recording"),
    (["-t", "mil", "--at", "1.5", "--until", "0.5"], "must not be before"),
    (["-t", "mil", "--at", "inf"], "bad time"),
])
def test_add_refuses(rec: Path, args: list[str], why: str) -> None:
    res = CliRunner().invoke(app, ["annotate", "add", str(rec), *args])
    assert res.exit_code == 2
    assert why in res.output
    assert len(res.output.strip().splitlines()) == 1
    assert load_annotations(rec) == []


def test_add_leaves_no_lock_file(rec: Path) -> None:
    res = CliRunner().invoke(app, ["annotate", "add", str(rec), "-t", "*", "--at", "1.0"])
    assert res.exit_code == 0, res.output
    names = sorted(p.name for p in rec.parent.iterdir())
    assert not any(n.endswith(".lock") for n in names), names
    assert len(load_annotations(rec)) == 1


def test_suggest_merges_across_short_gaps_and_ranks() -> None:
    # single-frame rho spikes at 10, 13, 16 (0.3 s apart) and one lone spike at 50
    df = make_table(80, rho={10: 0.9, 13: 0.9, 16: 0.9, 50: 0.9})
    df.loc[60:65, "n5"] = 1.0  # six frames of n5 = 1
    raw = suggest_table(df, "alg1")
    assert len(raw) == 5
    ranked = merge_and_rank(raw, 1.0)
    t = [T0_NS + i * NS // 10 for i in range(80)]
    assert [(e.t_ns, e.t_end_ns, flagged_frames(e)) for e in ranked] == [
        (t[60], t[65], 6),  # most flagged frames first
        (t[10], t[16], 3),  # three spikes within 1 s of each other: one candidate
        (t[50], None, 1),
    ]
    assert "3 findings over 0.6 s" in ranked[1].note
    assert len(merge_and_rank(raw, 0.0)) == 5


def test_suggest_run_is_ranked_and_stable(rec: Path, tmp_path: Path) -> None:
    run = write_run(tmp_path / "runs", "r", {"alg1": make_table(40, rho={5: 0.9, 7: 0.9}),
                                             "mil": make_table(40)}, recording=rec)
    first = suggest_run(run)
    assert [e.id for e in first] == [e.id for e in suggest_run(run)]
    assert len(first) == 1
    assert flagged_frames(first[0]) == 2


def test_add_and_list_open_the_recording_with_rig_and_clock(tmp_path: Path) -> None:
    rec = tiago_bag(tmp_path / "walk.mcap", BagFormat.MCAP, BagSpec(duration_s=2.0))
    res = CliRunner().invoke(app, ["annotate", "add", str(rec), "-t", "alg1", "--at", "1.0",
                                   "--clock", "log", "--rig", "tiago-webcam"])
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(app, ["annotate", "list", str(rec), "--clock", "log"])
    assert res.exit_code == 0, res.output
    assert "1 event(s)" in res.output
    bad = CliRunner().invoke(app, ["annotate", "add", str(rec), "-t", "alg1", "--at", "1.0",
                                   "--rig", str(tmp_path / "nosuch.toml")])
    assert bad.exit_code == 2
    assert len(load_annotations(rec)) == 1
