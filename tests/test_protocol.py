"""`replay protocol` end to end: tiny paper suites in open and closed loop, resume, status."""

from __future__ import annotations

import json
import math
import pickle
import shutil
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from replay.batch import call_in_fresh_process
from replay.cli import app
from replay.config import ReplayConfig
from replay.errors import ConfigError
from replay.protocol import (
    VARIANTS,
    Column,
    Loop,
    columns_of,
    default_columns,
    parse_column,
    protocol_status,
    sim_jobs,
    steps_file,
)
from replay.trackers import names

NAMES = sorted(f"paper_{c}_v{v}_s000" for v in ("0.5", "0.9") for c in ("skirt", "trousers"))


def test_columns_trackers_and_variants() -> None:
    assert parse_column("mil") == Column("mil", "mil")
    assert parse_column("alg1@common") is VARIANTS["alg1@common"]
    common = VARIANTS["alg1@common"].config(ReplayConfig()).tracker("alg1")
    assert common.n0_columns == "common"
    assert common.init.init_sector_deg == 30
    mine = parse_column("alg1@t30:theta=30, sigma_tau=5")
    assert mine == Column("alg1@t30", "alg1", ("theta=30", "sigma_tau=5"))
    assert mine.spec() == "alg1@t30:theta=30,sigma_tau=5"
    cfg = mine.config(ReplayConfig())
    assert (cfg.tracker("alg1").theta, cfg.tracker("alg1").sigma_tau) == (30, 5)
    assert cfg.tracker("mil") == ReplayConfig().tracker("mil")
    labels = [c.label for c in default_columns()]
    assert labels == [*names(), "alg1@common"]
    for bad, why in (("nope", "unknown tracker"), ("alg1@", "empty variant label"),
                     ("alg1@x", "unknown variant"), ("alg1:theta=3", "needs a label"),
                     ("alg1@x:", "no FIELD=VALUE")):
        with pytest.raises(ConfigError, match=why):
            parse_column(bad)
    with pytest.raises(ConfigError, match="given twice: mil"):
        columns_of(["mil", "alg1", "mil"])


def _unit(root: Path, key: str, row: dict[str, object]) -> None:
    (root / "units" / key).mkdir(parents=True)
    (root / "units" / key / "unit.json").write_text(json.dumps({"key": key, "row": row}))


def test_status_reads_the_files(tmp_path: Path) -> None:
    state = {"schema": "replay.protocol/1", "loop": "open", "runs": 1, "duration_s": None,
             "seed": 0, "columns": ["alg1", "mil"], "recordings": 4, "units": 8,
             "simulated_s": 40.0, "replay_version": "0"}
    (tmp_path / "protocol.json").write_text(json.dumps(state))
    rec = tmp_path / "recordings"
    for name in ("a", "b"):  # two of four recordings made: 5 CPU s for 10 simulated s each
        (rec / name).mkdir(parents=True)
        (rec / f".{name}.scenario").write_text(json.dumps(
            {"fingerprint": "x", "cpu_s": 5.0, "wall_s": 6.0, "sim_s": 10.0}))
    (rec / ".gone.scenario").write_text("{}")  # a marker without its recording is not done
    _unit(tmp_path, "k1", {"label": "alg1", "loop": "open", "l_m": 10.0, "L_m": 20.0, "fp": 0,
                           "unit_cpu_s": 3.0})
    _unit(tmp_path, "k2", {"label": "alg1", "loop": "open", "l_m": 5.0, "L_m": 20.0, "fp": 1,
                           "unit_cpu_s": 5.0})
    _unit(tmp_path, "k3", {"label": "mil", "loop": "closed", "l_m": 1.0, "L_m": 20.0, "fp": 1})
    st = protocol_status(tmp_path)
    assert (st.recordings_done, st.units_done) == (2, 2)  # the closed-loop unit is not ours
    assert st.mu == {"alg1": 0.5 * (1 + 15 / 40 - 1 / 2)}
    assert st.sim_cpu_s_per_sim_s == 10.0 / 20.0
    assert st.unit_cpu_s == (3.0 + 5.0) / 2
    # left: 2 recordings (half of the 40 simulated s) at 0.5 CPU s/s, 6 units at 4 CPU s
    assert st.remaining_cpu_s == 20.0 * 0.5 + 6 * 4.0
    assert st.projected_hours == pytest.approx(34.0 / 2 / 3600)
    assert not st.finished
    shown = CliRunner().invoke(app, ["protocol", "--status", str(tmp_path)])
    assert shown.exit_code == 0, shown.output
    assert "recordings: 2 of 4" in shown.output
    assert "units: 2 of 8" in shown.output
    assert "mu alg1: 0.438 over 2 run(s)" in shown.output
    assert "2.00x real time" in shown.output
    assert "h left on 2 cores" in shown.output
    missing = CliRunner().invoke(app, ["protocol", "--status", str(tmp_path / "nothing")])
    assert missing.exit_code == 2
    assert "no protocol.json" in missing.output
    # once the run has planned its units, a unit outside the plan (made before one of its
    # recordings was simulated again) is stale: not counted, and not in the running mu
    (tmp_path / "protocol.json").write_text(json.dumps({**state, "unit_keys": ["k1", "k9"]}))
    st = protocol_status(tmp_path)
    assert st.units_done == 1
    assert st.mu == {"alg1": 0.5 * (1 + 10 / 20 - 0)}


def test_progress_shows_the_running_mu_on_a_terminal_only() -> None:
    import io

    from rich.console import Console

    from replay.cli.protocol import protocol_progress
    from replay.protocol import UnitDone

    rows = [{"l_m": 10.0, "L_m": 20.0, "fp": 0}, {"l_m": 5.0, "L_m": 20.0, "fp": 1}]
    for terminal in (True, False):
        buf = io.StringIO()
        console = Console(file=buf, force_terminal=terminal, width=200)
        with protocol_progress(console) as (on_start, on_outcome):
            on_start(1, 1, label="replay")
            on_outcome(UnitDone("alg1", rows[0], True, None))  # cached: counted in mu only
            on_outcome(UnitDone("alg1", rows[1], False, None))
        shown = buf.getvalue()
        assert ("mu alg1 0.44" in shown) is terminal  # 0.5 * (1 + 15/40 - 1/2) = 0.4375
        assert ("ETA" in shown) is terminal


pybullet = pytest.importorskip("pybullet")


def _markers(out: Path) -> dict[Path, int]:
    return {p: p.stat().st_mtime_ns for p in (out / "units").rglob("unit.json")}


def test_open_loop_protocol_reports_resumes_and_guards_its_folder(tmp_path: Path) -> None:
    out = tmp_path / "protocol"
    args = ["protocol", "--runs", "1", "--duration-s", "2", "--workers", "2", "--out", str(out),
            "-t", "alg1", "-t", "alg1@c:n0_columns=common", "--renderer", "tiny"]
    first = CliRunner().invoke(app, args)
    assert first.exit_code == 0, first.output
    recordings = sorted(p.name for p in (out / "recordings").iterdir() if p.is_dir())
    assert recordings == NAMES
    text = (out / "protocol.md").read_text()
    assert "(simulated, open loop)" in text
    assert "an oracle robot followed the truth" in text
    assert "4 recordings of the `paper` suite" in text
    assert "8 tracker runs" in text
    assert "Camera renderer: tiny (4 recordings)" in text
    assert "paper MIL sim 0.5" in text
    assert "alg1@c 0.9" in text
    assert "mu 95% bootstrap interval" in text
    df = pd.read_parquet(out / "results.parquet")
    assert sorted(df["tracker"]) == ["alg1"] * 4 + ["alg1@c"] * 4
    assert set(df["tracker_base"]) == {"alg1"}
    assert set(df["loop"]) == {"open"}
    assert (df["unit_cpu_s"] > 0).all()
    configs = {json.loads(p.read_text())["trackers"]["alg1"]["config"]["n0_columns"]
               for p in (out / "units").rglob("summary.json")}
    assert configs == {"all", "common"}
    marks = _markers(out)
    assert len(marks) == 8
    again = CliRunner().invoke(app, args)
    assert again.exit_code == 0, again.output
    assert _markers(out) == marks  # nothing was recomputed
    status = CliRunner().invoke(app, ["protocol", "--status", str(out)])
    assert "units: 8 of 8 (finished, report written)" in status.output, status.output
    other = CliRunner().invoke(app, [*args, "--closed-loop"])
    assert other.exit_code == 2
    assert "holds another protocol (loop 'open' -> 'closed')" in \
        other.output


def _replayed_table(recording: str, tracker: str, out: str) -> pd.DataFrame:
    """The tracker run again over a recording, in this (fresh) process."""
    from replay.runner import run_replay

    result = run_replay(recording, [tracker], ReplayConfig(), out_dir=Path(out), isolate=False)
    return pd.read_parquet(result.tables[tracker])


def test_closed_loop_protocol_drives_the_robot_with_each_tracker(tmp_path: Path) -> None:
    out = tmp_path / "closed"
    args = ["protocol", "--closed-loop", "--runs", "1", "--duration-s", "2", "--workers", "2",
            "--out", str(out), "-t", "mil", "-t", "fusion", "--renderer", "tiny"]
    first = CliRunner().invoke(app, args)
    assert first.exit_code == 0, first.output
    for col in ("mil", "fusion"):
        made = sorted(p.name for p in (out / "recordings" / col).iterdir() if p.is_dir())
        assert made == NAMES
    jobs = sim_jobs(out, loop=Loop.CLOSED, columns=[Column("mil", "mil")], runs=1, seed=0,
                    cfg=ReplayConfig())
    assert {j.scenario.robot.follow for j in jobs} == {"mil"}  # mil drove, not the oracle
    assert protocol_status(out).recordings_done == 8
    text = (out / "protocol.md").read_text()
    assert "(simulated, closed loop)" in text
    assert (out / "report" / "table1.md").read_text() == text
    assert "drove the robot" in text
    assert "Runs: 8 recordings, 8 tracker runs." in text  # a recording per column
    df = pd.read_parquet(out / "results.parquet")
    assert sorted(df["tracker"]) == ["fusion"] * 4 + ["mil"] * 4
    assert set(df["loop"]) == {"closed"}
    assert (df["recording_path"].map(lambda p: Path(p).parent.name) == df["tracker"]).all()
    # the steps that drove the robot are scored, and they are what a replay computes
    assert set(df["steps"]) == {"recorded"}
    for _, row in df[df["recording"].str.contains("v0.9")].iterrows():
        table = out / row["unit_dir"] / json.loads(row["tables"])[row["tracker"]]
        again = call_in_fresh_process(_replayed_table, row["recording_path"], row["tracker"],
                                      str(tmp_path / "again" / row["tracker"]))
        pd.testing.assert_frame_equal(pd.read_parquet(table), again)
    # steps that miss a frame are not scored: the unit runs its tracker instead
    row = df.iloc[0]
    kept = steps_file(Path(row["recording_path"]))
    data = pickle.loads(kept.read_bytes())
    kept.write_bytes(pickle.dumps({**data, "steps": data["steps"][:-1]}))
    shutil.rmtree(out / row["unit_dir"])
    rerun = CliRunner().invoke(app, args)
    assert rerun.exit_code == 0, rerun.output
    redone = pd.read_parquet(out / "results.parquet").set_index("unit_dir")
    assert redone.loc[row["unit_dir"], "steps"] == "replayed"
    assert (redone["steps"] == "recorded").sum() == 7
    assert all(math.isfinite(v) for v in df["robot_m"])
    marks = _markers(out)
    again = CliRunner().invoke(app, args)
    assert again.exit_code == 0, again.output
    assert _markers(out) == marks

    # another config for one column: its recordings are made again (the tracker drives), the
    # other column's are kept, and nothing fails on the stale recordings in the way
    sims = {p: p.stat().st_mtime_ns for p in (out / "recordings").rglob(".*.scenario")}
    changed = CliRunner().invoke(app, [*args, "--set", "mil.init.init_sector_deg=30"])
    assert changed.exit_code == 0, changed.output
    now = {p: p.stat().st_mtime_ns for p in (out / "recordings").rglob(".*.scenario")}
    assert now.keys() == sims.keys()
    assert {p.parent.name for p in sims if now[p] != sims[p]} == {"mil"}
    assert len(pd.read_parquet(out / "results.parquet")) == 8
    # --status counts only recordings the protocol's state expects: a run stopped after it
    # wrote another config's state leaves the old recordings stale, not done
    assert protocol_status(out).recordings_done == 8
    state_file = out / "protocol.json"
    state = json.loads(state_file.read_text())
    state["expected"] = {k: ("other" if k.startswith("recordings/mil/") else v)
                         for k, v in state["expected"].items()}
    state_file.write_text(json.dumps(state))
    assert protocol_status(out).recordings_done == 4


def test_a_closed_loop_recording_follows_the_code_an_open_loop_one_does_not(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A closed-loop recording is the tracker's drive: other code makes it again. An open-loop
    one is the simulator's alone and stays cached; its units follow the code (unit_key)."""
    from replay.protocol import _fingerprint
    from replay.sim.suites import suite

    sc = next(iter(suite("paper", runs=1, seed=0)))
    follow = ReplayConfig().tracker("mil")
    open_fp, closed_fp = _fingerprint(sc, None), _fingerprint(sc, None, follow)
    monkeypatch.setattr("replay.protocol.code_sha256", lambda: "0" * 64)
    assert _fingerprint(sc, None) == open_fp
    assert _fingerprint(sc, None, follow) != closed_fp


def test_parts_merge_into_the_table_of_one_protocol(tmp_path: Path) -> None:
    """Two seed ranges merged give the table, rows and manifest of the protocol run at once;
    parts of another protocol, or overlapping ones, are refused with one line."""
    def run(runs: int, seed: int, name: str, *more: str) -> Path:
        out = tmp_path / name
        result = CliRunner().invoke(app, [
            "protocol", "--runs", str(runs), "--seed", str(seed), "--duration-s", "2",
            "--workers", "2", "--renderer", "tiny", "-t", "legs", "--out", str(out), *more])
        assert result.exit_code == 0, result.output
        return out

    whole, a, b = run(2, 0, "whole"), run(1, 0, "a"), run(1, 1, "b")
    merged = CliRunner().invoke(app, ["protocol", "--merge", str(a), "--merge",
                                      str(b / "results.parquet"), "--out", str(tmp_path / "m")])
    assert merged.exit_code == 0, merged.output
    text = (tmp_path / "m" / "protocol.md").read_text()
    assert "Merged by `replay protocol --merge` from 2 parts" in text
    assert "for seeds 0, 1: 8 recordings" in text
    assert "Camera renderer: tiny (8 recordings)." in text
    assert "reduced protocol" in text  # 2 seeds of 50
    one = (whole / "protocol.md").read_text().splitlines()
    assert text.splitlines()[3:] == one[3:]  # the same table, intervals and causes included
    moving = ["recording_path", "unit_dir", "unit_cpu_s", "unit_wall_s"]
    expect = pd.read_parquet(whole / "results.parquet").sort_values(
        ["tracker", "recording"]).reset_index(drop=True).drop(columns=moving)
    got = pd.read_parquet(tmp_path / "m" / "results.parquet").drop(columns=moving)
    pd.testing.assert_frame_equal(got, expect)
    from replay.manifest import read_parquet_manifest

    man = read_parquet_manifest(tmp_path / "m" / "results.parquet")
    assert man is not None
    assert man["protocol"]["seeds"] == [0, 1]
    assert [p["seed"] for p in man["protocol"]["parts"]] == [0, 1]
    assert man["config_sha256"] == read_parquet_manifest(a / "results.parquet")["config_sha256"]

    import pyarrow.parquet as pq

    pq.write_table(pq.read_table(b / "results.parquet").slice(1), tmp_path / "b_short.parquet")
    short = CliRunner().invoke(app, ["protocol", "--merge", str(a), "--merge",
                                     str(tmp_path / "b_short.parquet"), "--out",
                                     str(tmp_path / "m2")])
    assert short.exit_code == 0, short.output
    assert "Missing (units that failed in their part): legs: 3 of 4 in" in \
        (tmp_path / "m2" / "protocol.md").read_text()

    def refused(*parts: Path) -> str:
        args = ["protocol", "--out", str(tmp_path / "x")]
        for p in parts:
            args += ["--merge", str(p)]
        result = CliRunner().invoke(app, args)
        assert result.exit_code == 2, result.output
        assert "Traceback" not in result.output
        assert not (tmp_path / "x" / "results.parquet").exists()
        return result.output

    assert "parts must be disjoint seed ranges" in refused(a, whole)
    # a column run again: -t merges only the columns kept from the part made before it
    old = run(1, 0, "old", "-t", "mil")
    assert "legs on paper_" in refused(old, a)
    cut = CliRunner().invoke(app, ["protocol", "--merge", str(old), "-t", "mil", "--out",
                                   str(tmp_path / "cut")])
    assert cut.exit_code == 0, cut.output
    both = CliRunner().invoke(app, ["protocol", "--merge", str(tmp_path / "cut"), "--merge",
                                    str(a), "--out", str(tmp_path / "both")])
    assert both.exit_code == 0, both.output
    rows = pd.read_parquet(tmp_path / "both" / "results.parquet")
    assert sorted(rows["tracker"]) == ["legs"] * 4 + ["mil"] * 4
    text = (tmp_path / "both" / "protocol.md").read_text()
    assert "Missing" not in text
    assert "for seeds 0 (legs), 0 (mil): " in text  # which seeds each column has
    assert "Camera renderer: tiny (4 recordings)." in text  # the two parts share them
    assert "Runs: 4 recordings, 8 tracker runs." in text
    assert "(1 per speed and clothing)" in text
    unknown = CliRunner().invoke(app, ["protocol", "--merge", str(old), "-t", "fusion",
                                       "--out", str(tmp_path / "y")])
    assert unknown.exit_code == 2
    assert "no such column in the parts" in unknown.output
    short = run(1, 1, "short", "--duration-s", "1")
    assert "duration_s 2.0 there, 1.0 here" in refused(a, short)
    assert "no results.parquet" in refused(a, tmp_path / "nowhere")
    pd.DataFrame({"x": [1]}).to_parquet(tmp_path / "plain.parquet")
    assert "no protocol settings" in refused(a, tmp_path / "plain.parquet")
