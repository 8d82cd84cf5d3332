"""``replay score``, ``replay report`` and ``replay annotate`` through typer's CliRunner."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from runs_synth import make_table, write_run
from synth import SynthSpec, write_recording
from typer.testing import CliRunner

from replay.annotations import load_annotations, sidecar_path
from replay.cli import app

STEP_M = 0.05  # 0.5 m/s at 10 Hz: 99 steps make L = 4.95 m


@pytest.fixture(scope="module")
def runner() -> CliRunner:
    return CliRunner()


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Four runs per speed: alg1 always correct, mil ending on an FP at frame 20 + 10 k."""
    root = tmp_path_factory.mktemp("corpus") / "runs"
    for k in range(4):
        for v in ("0.5", "0.9"):
            write_run(root, f"paper_trousers_v{v}_s00{k}",
                      {"alg1": make_table(100), "mil": make_table(100, fp=[20 + 10 * k])})
    write_run(root, "01_no_truth", {"mil": make_table(50, truth=False)})
    return root


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("rec") / "walk1"
    write_recording(path, SynthSpec(duration_s=1.0, images=False))
    return path


def test_score_json_groups_by_speed(runner: CliRunner, corpus: Path) -> None:
    res = runner.invoke(app, ["score", str(corpus), "--group-by", "speed", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["schema"] == "replay.score/1"
    mil = out["groups"]["mil"]["0.5"]
    assert (mil["N"], mil["N_f"]) == (4, 4)
    assert mil["sum_l_m"] == pytest.approx((20 + 30 + 40 + 50) * STEP_M)
    assert mil["sum_L_m"] == pytest.approx(4 * 99 * STEP_M)
    assert mil["mu"] == pytest.approx(0.5 * (1 + (20 + 30 + 40 + 50) / (4 * 99) - 4 / 4))
    assert out["groups"]["alg1"]["0.9"]["mu"] == 1.0
    unscored = [r for r in out["runs"] if not r["scored"]]
    assert [(r["recording"], r["l_m"], r["fp"]) for r in unscored] == [("01_no_truth", None, None)]
    assert out["groups"]["mil"]["unknown"]["unscored"] == 1
    assert len(out["runs"]) == 17


def test_score_table_and_csv(runner: CliRunner, corpus: Path) -> None:
    res = runner.invoke(app, ["score", str(corpus), "-t", "mil"])
    assert res.exit_code == 0, res.output
    assert "unscored: 01_no_truth / mil" in res.stdout
    res = runner.invoke(app, ["score", str(corpus), "--csv", "--group-by", "clothing"])
    lines = res.stdout.splitlines()
    assert lines[0].startswith("tracker,group,N,N_f,sum_l_m,sum_L_m,mu")
    assert any(line.startswith("mil,trousers,8,8,") for line in lines)
    res = runner.invoke(app, ["score", str(corpus / "paper_trousers_v0.5_s000"), "--csv",
                              "--per-run"])
    assert res.exit_code == 0, res.output
    assert len(res.stdout.splitlines()) == 3  # header + alg1 + mil


@pytest.mark.parametrize("args", [["/nonexistent/runs"], ["--json", "--csv", "."]])
def test_score_bad_input_exits_2_with_one_line(runner: CliRunner, args: list[str]) -> None:
    res = runner.invoke(app, ["score", *args])
    assert res.exit_code == 2
    assert res.stderr.count("\n") == 1
    assert res.stderr.startswith("error: ")


def test_report_writes_tables_and_plots(runner: CliRunner, corpus: Path, tmp_path: Path) -> None:
    out = tmp_path / "report"
    res = runner.invoke(app, ["report", str(corpus), "--out", str(out), "--paper-reference",
                              "--bootstrap", "200"])
    assert res.exit_code == 0, res.output
    for name in ("table1.md", "table1.csv", "runs.csv", "score.json", "mu.png",
                 "error_vs_distance.png", "fp_topview.png"):
        assert (out / name).stat().st_size > 0, name
    md = (out / "table1.md").read_text()
    for row in ("Average human walking speed, m/s", "Average distance traveled by robot, m",
                "Total false positives number", "Number of experiments", "Total accuracy score",
                "mu 95% bootstrap interval", "Precision at 0.5 m"):
        assert f"| {row} |" in md
    assert "paper Alg1 real" in md
    assert "| mu by Eq. 5 |" in md
    assert "0.98" in md
    assert not list(out.glob(".*"))  # no temp files left


def test_scoring_uses_annotations_and_lists_disagreements(runner: CliRunner, recording: Path,
                                                          tmp_path: Path) -> None:
    from runs_synth import T0_NS

    rec = tmp_path / "walk2"
    write_recording(rec, SynthSpec(duration_s=4.0, images=False))  # the events lie inside it
    runs = tmp_path / "runs"
    write_run(runs, "walk2", {"mil": make_table(100, truth=False),
                              "alg1": make_table(100, fp=[60])}, recording=rec)
    for tracker, at in (("mil", "3.0"), ("alg1", "2.0")):
        res = runner.invoke(app, ["annotate", "add", str(rec), "-t", tracker, "--at", at,
                                  "--until", "3.5"])
        assert res.exit_code == 0, res.output
    out = json.loads(runner.invoke(app, ["score", str(runs), "--json"]).stdout)
    mil = next(r for r in out["runs"] if r["tracker"] == "mil")
    assert (mil["source"], mil["ended_by"], mil["end_stamp_ns"]) == (
        "annotations", "false_positive", T0_NS + 3_000_000_000)
    places = [(d["tracker"], d["annotation"], d["truth"]) for d in out["disagreements"]]
    assert places == [("alg1", "false_positive", "correct"), ("alg1", None, "false_positive")]
    rep = tmp_path / "rep"
    assert runner.invoke(app, ["report", str(runs), "--out", str(rep)]).exit_code == 0
    assert "Where truth and annotations disagree" in (rep / "table1.md").read_text()


def test_annotate_add_list_remove(runner: CliRunner, recording: Path) -> None:
    res = runner.invoke(app, ["annotate", "add", str(recording), "--tracker", "mil", "--kind",
                              "false_positive", "--at", "0.5", "--note", "wall"])
    assert res.exit_code == 0, res.output
    events = load_annotations(recording)
    assert len(events) == 1
    res = runner.invoke(app, ["annotate", "list", str(recording)])
    assert "0.500" in res.stdout
    assert "wall" in res.stdout
    listed = json.loads(runner.invoke(app, ["annotate", "list", str(recording), "--json"]).stdout)
    assert listed[0]["id"] == events[0].id
    res = runner.invoke(app, ["annotate", "remove", str(recording), events[0].id])
    assert res.exit_code == 0, res.output
    assert load_annotations(recording) == []


def test_annotate_add_absolute_time_needs_no_readable_recording(runner: CliRunner,
                                                                 tmp_path: Path) -> None:
    rec = tmp_path / "opaque.mcap"
    rec.write_bytes(b"not a bag, but annotations only need its bytes")
    res = runner.invoke(app, ["annotate", "add", str(rec), "-t", "*", "--kind", "note",
                              "--at", "1700000000500000000ns"])
    assert res.exit_code == 0, res.output
    assert load_annotations(rec)[0].t_ns == 1_700_000_000_500_000_000


def test_annotate_corrupt_file_exits_2_untouched(runner: CliRunner, recording: Path) -> None:
    side = sidecar_path(recording)
    side.write_bytes(b"{ not json")
    try:
        for args in (["add", str(recording), "-t", "mil", "--at", "0.1"],
                     ["list", str(recording)], ["remove", str(recording), "x"]):
            res = runner.invoke(app, ["annotate", *args])
            assert res.exit_code == 2, args
            assert "not valid JSON" in res.stderr
            assert side.read_bytes() == b"{ not json"
    finally:
        side.unlink()


def test_annotate_hash_mismatch_needs_force(runner: CliRunner, tmp_path: Path) -> None:
    rec = tmp_path / "walk3"
    write_recording(rec, SynthSpec(duration_s=0.5, images=False))
    add = ["annotate", "add", str(rec), "-t", "mil", "--at", "0.1"]
    assert runner.invoke(app, add).exit_code == 0
    doc = json.loads(sidecar_path(rec).read_text())
    doc["recording"]["sha256"] = "0" * 64
    sidecar_path(rec).write_text(json.dumps(doc))
    res = runner.invoke(app, add)
    assert res.exit_code == 2
    assert "--force" in res.stderr
    assert runner.invoke(app, [*add, "--force"]).exit_code == 0
    assert len(load_annotations(rec)) == 2


def test_annotate_suggest(runner: CliRunner, tmp_path: Path) -> None:
    rec = tmp_path / "walk4"
    write_recording(rec, SynthSpec(duration_s=0.5, images=False))
    run = write_run(tmp_path / "runs", "walk4", {"alg1": make_table(40),
                                                 "mil": make_table(40, fp=[20])}, recording=rec)
    res = runner.invoke(app, ["annotate", "suggest", str(run), "--dry-run"])
    assert res.exit_code == 0, res.output
    assert "nothing written" in res.stdout
    assert not sidecar_path(rec).exists()
    res = runner.invoke(app, ["annotate", "suggest", str(run)])
    assert res.exit_code == 0, res.output
    kinds = {e.kind for e in load_annotations(rec)}
    assert kinds == {"candidate"}
    res = runner.invoke(app, ["annotate", "suggest", str(run)])
    assert "0 new candidate(s)" in res.stdout


def test_score_replays_a_recording_first(runner: CliRunner, recording: Path,
                                         tmp_path: Path) -> None:
    res = runner.invoke(app, ["score", str(recording), "-t", "alg1", "--runs-out",
                              str(tmp_path / "runs"), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert [r["tracker"] for r in out["runs"]] == ["alg1"]
    assert (tmp_path / "runs" / "walk1" / "alg1.parquet").is_file()
