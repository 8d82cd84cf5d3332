"""Batch: path expansion, cache keys, hash cache, identical results for 1 and 2 workers, resume."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from batch_corpus import comparable, write_corpus
from typer.testing import CliRunner

from replay.batch import (
    UNIT_MARKER,
    LocalExecutor,
    Recording,
    execute_unit,
    expand_paths,
    hash_recordings,
    make_units,
    process_alive,
    run_batch,
    unit_key,
)
from replay.config import ReplayConfig, apply_overrides
from replay.errors import SourceError

TRACKERS = ["alg1", "mil"]


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    return write_corpus(tmp_path_factory.mktemp("corpus"), n=2)


@pytest.fixture(scope="module")
def one_worker(corpus: list[Path], tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("w1")
    return run_batch(corpus, TRACKERS, ReplayConfig(), out_dir=out, executor=LocalExecutor(1),
                     report=False)


# --------------------------------------------------------------------------- paths and keys


def test_expand_paths_finds_files_bag_folders_and_globs(tmp_path: Path) -> None:
    (tmp_path / "a.mcap").write_bytes(b"x")
    (tmp_path / "b.bag").write_bytes(b"y")
    (tmp_path / "notes.txt").write_text("not a recording")
    bag = tmp_path / "sub" / "bag2"
    bag.mkdir(parents=True)
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}")
    (bag / "bag2_0.db3").write_bytes(b"z")  # part of the bag folder, not a recording of its own
    assert expand_paths([tmp_path]) == sorted([tmp_path / "a.mcap", tmp_path / "b.bag", bag])
    assert expand_paths([bag]) == [bag]
    assert expand_paths([str(tmp_path / "*.mcap"), tmp_path / "a.mcap"]) == [tmp_path / "a.mcap"]
    with pytest.raises(SourceError, match="no such file"):
        expand_paths([tmp_path / "missing.mcap"])
    with pytest.raises(SourceError, match="matches nothing"):
        expand_paths([str(tmp_path / "*.db3")])
    with pytest.raises(SourceError, match="no recording here"):
        expand_paths([tmp_path / "notes.txt"])


def test_hash_cache_reuses_unchanged_recordings(tmp_path: Path) -> None:
    rec = tmp_path / "a.mcap"
    rec.write_bytes(b"first")
    cache = tmp_path / "hashes.json"
    [first] = hash_recordings([rec], cache)
    data = json.loads(cache.read_text())
    data[str(rec.resolve())]["sha256"] = "cached"  # proves the next call does not rehash
    cache.write_text(json.dumps(data))
    assert hash_recordings([rec], cache)[0].sha256 == "cached"
    rec.write_bytes(b"second, longer")  # size and mtime change: hashed again
    assert hash_recordings([rec], cache)[0].sha256 not in ("cached", first.sha256)


def test_recordings_of_one_stem_keep_their_file_names(tmp_path: Path) -> None:
    for name in ("x.bag", "x.mcap", "y.mcap"):
        (tmp_path / name).write_bytes(name.encode())
    recs = hash_recordings([tmp_path / "x.bag", tmp_path / "x.mcap", tmp_path / "y.mcap"], None)
    assert [r.name for r in recs] == ["x.bag", "x.mcap", "y"]


def test_unit_key_follows_tracker_config_scoring_and_recording() -> None:
    cfg = ReplayConfig()
    key = unit_key("abc", "alg1", cfg)
    assert unit_key("abc", "alg1", ReplayConfig()) == key
    assert unit_key("abd", "alg1", cfg) != key
    assert unit_key("abc", "mil", cfg) != key
    assert unit_key("abc", "alg1", apply_overrides(cfg, ["alg1.theta=30"])) != key
    assert unit_key("abc", "alg1", apply_overrides(cfg, ["scoring.fp_radius_m=0.5"])) != key
    assert unit_key("abc", "alg1", cfg, annotations_sha256="f00") != key
    # another tracker's parameters do not touch this tracker's units
    assert unit_key("abc", "mil", apply_overrides(cfg, ["alg1.theta=30"])) == \
        unit_key("abc", "mil", cfg)


def test_unit_key_follows_the_code(monkeypatch: pytest.MonkeyPatch) -> None:
    """The version does not change between commits; a cached unit of other code is not reused."""
    key = unit_key("abc", "alg1", ReplayConfig())
    monkeypatch.setattr("replay.batch.code_sha256", lambda: "0" * 64)
    assert unit_key("abc", "alg1", ReplayConfig()) != key


def test_a_failing_unit_is_reported_and_never_marked_done(tmp_path: Path) -> None:
    bad = tmp_path / "broken.mcap"
    bad.write_bytes(b"not an mcap file")
    recs = [Recording(bad, "broken", "0" * 64)]
    [unit] = make_units(recs, ["mil"], ReplayConfig(), tmp_path / "units")
    record = execute_unit(unit)
    assert "broken.mcap" in record["error"]
    assert not Path(unit.out_dir).exists()
    assert not list((tmp_path / "units").glob(".tmp-*"))


# --------------------------------------------------------------------------- real batches


def test_one_batch_row_per_unit_with_paper_fields(one_worker, corpus: list[Path]) -> None:
    df = one_worker.results
    assert one_worker.errors == []
    assert (one_worker.computed, one_worker.cached) == (4, 0)
    assert len(df) == len(corpus) * len(TRACKERS)
    for col in ("recording", "tracker", "config_hash", "speed", "clothing", "scenario",
                "l_m", "L_m", "robot_m", "fp", "ended_by", "share_correct"):
        assert col in df.columns, col
    assert sorted(df["speed"].unique()) == ["0.5", "0.9"]
    assert set(df["clothing"]) == {"trousers"}
    assert pd.read_parquet(one_worker.results_path).shape == df.shape
    for unit_dir in df["unit_dir"]:
        assert (one_worker.out_dir / unit_dir / UNIT_MARKER).is_file()


def test_results_table_carries_the_batch_manifest(one_worker, corpus: list[Path]) -> None:
    from replay.config import config_hash
    from replay.manifest import read_parquet_manifest, recording_hash

    man = read_parquet_manifest(one_worker.results_path)
    assert man is not None
    assert man["config_sha256"] == config_hash(ReplayConfig())
    assert man["seed"] == ReplayConfig().seed
    assert sorted(man["recordings"].values()) == sorted(recording_hash(p) for p in corpus)
    assert man["dependencies"]["opencv"]
    assert man["dependencies"]["numpy"]


def test_two_workers_give_results_identical_to_one(one_worker, corpus: list[Path],
                                                   tmp_path: Path) -> None:
    two = run_batch(corpus, TRACKERS, ReplayConfig(), out_dir=tmp_path,
                    executor=LocalExecutor(2), report=False)
    pd.testing.assert_frame_equal(comparable(two.results), comparable(one_worker.results))
    assert_same_tables(two, one_worker)


def assert_same_tables(a, b) -> None:
    """Every tracker table of batch ``a`` equals the same unit's table in batch ``b``."""
    for unit_dir, tables in zip(a.results["unit_dir"], a.results["tables"], strict=True):
        for rel in json.loads(tables).values():
            pd.testing.assert_frame_equal(pd.read_parquet(a.out_dir / unit_dir / rel),
                                          pd.read_parquet(b.out_dir / unit_dir / rel))


def test_units_forked_from_the_fork_server_equal_spawned_units(one_worker, corpus: list[Path],
                                                               tmp_path: Path) -> None:
    """The preload shares imports only: a spawned interpreter per unit gives the same tables."""
    spawned = run_batch(corpus, TRACKERS, ReplayConfig(), out_dir=tmp_path,
                        executor=LocalExecutor(1, preload=False), report=False)
    assert_same_tables(spawned, one_worker)


def test_the_fork_server_preload_leaves_one_thread() -> None:
    """Forking is safe only from a single-threaded process: the preload must start no thread."""
    code = "import replay.worker_preload as w; print(w.thread_count())"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={k: v for k, v in os.environ.items()
                                          if k != "JE_ARROW_MALLOC_CONF"})
    assert int(out.stdout.strip()) in (0, 1)


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs procfs")
def test_a_zombie_worker_counts_as_gone() -> None:
    """A killed batch's workers may stay zombies (an init that never reaps): their temp folders
    must still be cleared."""
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    deadline = time.monotonic() + 30
    while Path(f"/proc/{child.pid}/stat").read_text().rpartition(")")[2].split()[0] != "Z":
        assert time.monotonic() < deadline
        time.sleep(0.02)
    try:
        assert not process_alive(child.pid)
        assert process_alive(os.getpid())
    finally:
        child.wait()
    assert not process_alive(child.pid)


def finished(out: Path) -> list[Path]:
    """Markers of units renamed into place (a unit writes its marker in ``.tmp-*`` first)."""
    return [p for p in out.glob(f"units/*/{UNIT_MARKER}") if not p.parent.name.startswith(".")]


def test_a_killed_batch_resumes_without_recomputing(one_worker, corpus: list[Path],
                                                    tmp_path: Path) -> None:
    out = tmp_path / "out"
    code = ("import sys; from replay.cli import main;"
            " sys.argv = ['replay', 'batch', *sys.argv[1:]]; main()")
    args = [sys.executable, "-c", code, *map(str, corpus), "--out", str(out), "--workers", "1",
            "--no-report"]
    proc = subprocess.Popen(args, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    try:
        while not finished(out):
            assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
            assert time.monotonic() < deadline, "no unit finished"
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        gone_by = time.monotonic() + 30  # its unit processes die a moment after, not with it
        while time.monotonic() < gone_by:
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                break
            time.sleep(0.05)
    done = {p: p.stat().st_mtime_ns for p in finished(out)}
    assert 1 <= len(done) < 4
    assert not (out / "results.parquet").exists()

    resumed = run_batch(corpus, TRACKERS, ReplayConfig(), out_dir=out,
                        executor=LocalExecutor(2), report=False)
    assert (resumed.cached, resumed.computed) == (len(done), 4 - len(done))
    assert {p: p.stat().st_mtime_ns for p in done} == done  # finished units were not rewritten
    assert not list(out.glob("units/.tmp-*"))
    pd.testing.assert_frame_equal(comparable(resumed.results), comparable(one_worker.results))

    again = run_batch(corpus, TRACKERS, ReplayConfig(), out_dir=out,
                      executor=LocalExecutor(2), report=False)
    assert (again.cached, again.computed) == (4, 0)


def _group(pgid: int) -> list[int]:
    """The live processes of a process group (zombies count as gone)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rpartition(")")[2].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and process_alive(int(stat.parent.name)):
            out.append(int(stat.parent.name))
    return out


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs procfs")
def test_sigterm_stops_the_running_workers_too() -> None:
    """``kill PID`` of a running batch or protocol must not leave its workers computing (they
    would go on writing units beside a resumed run); here two units that would sleep 120 s."""
    code = ("import time; from replay.cli import install_stop_handler;"
            " from replay.batch import LocalExecutor; install_stop_handler();"
            " [None for _ in LocalExecutor(2).map(time.sleep, [(120,), (120,)])]")
    proc = subprocess.Popen([sys.executable, "-c", code], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while len(_group(proc.pid)) < 4:  # itself, the fork server and two workers (at least)
            assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
            assert time.monotonic() < deadline, "the workers never started"
            time.sleep(0.05)
        time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)  # the main process only, as `kill PID` does
        assert proc.wait(timeout=60) == 128 + signal.SIGTERM
        assert proc.stderr is not None
        assert "stopped by signal" in proc.stderr.read().decode()
        gone_by = time.monotonic() + 60
        while _group(proc.pid) and time.monotonic() < gone_by:
            time.sleep(0.05)
        assert _group(proc.pid) == []
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)


def test_cli_batch_prints_mu_and_writes_results(one_worker, corpus: list[Path]) -> None:
    from replay.cli import app

    # the same folder: everything is cached, so this only checks the command's glue
    result = CliRunner().invoke(app, ["batch", str(corpus[0].parent), "--out",
                                      str(one_worker.out_dir), "--workers", "2"])
    assert result.exit_code == 0, result.output
    assert "4 cached" in result.output
    assert "results:" in result.output
    assert (one_worker.out_dir / "report").is_dir()


def test_cli_batch_bad_input_is_one_line_exit_2(tmp_path: Path) -> None:
    from replay.cli import app

    result = CliRunner().invoke(app, ["batch", str(tmp_path / "none.mcap"), "--out",
                                      str(tmp_path / "o")])
    assert result.exit_code == 2
    assert "none.mcap: no such file" in result.output
    both = CliRunner().invoke(app, ["batch", str(tmp_path), "--out", str(tmp_path / "o"),
                                    "--workers", "2", "--ray", "auto"])
    assert both.exit_code == 2
    assert "either --workers or --ray" in both.output


def test_batch_tables_equal_a_plain_run(one_worker, corpus: list[Path], tmp_path: Path) -> None:
    from replay.runner import run_replay

    plain = run_replay(corpus[0], TRACKERS, ReplayConfig(), out_dir=tmp_path)
    df = one_worker.results
    for tracker in TRACKERS:
        [row] = df[(df["recording"] == corpus[0].stem) & (df["tracker"] == tracker)].itertuples()
        rel = json.loads(row.tables)[tracker]
        pd.testing.assert_frame_equal(pd.read_parquet(one_worker.out_dir / row.unit_dir / rel),
                                      pd.read_parquet(plain.tables[tracker]))


def test_protocol_markdown_says_how_to_make_the_full_table() -> None:
    from replay.protocol import PAPER_RUNS, protocol_markdown

    table = "# Accuracy\n\n| | alg1 0.5 |\n|---|---|\n"
    reduced = protocol_markdown(table, runs=2, duration_s=30, seed=0, recordings=8, units=16)
    assert "`replay protocol --runs 2 --duration-s 30 --out DIR`" in reduced
    assert "reduced protocol" in reduced
    assert "`replay protocol --out DIR`" in reduced
    assert reduced.endswith("| | alg1 0.5 |\n|---|---|\n")
    assert "# Accuracy" not in reduced
    full = protocol_markdown(table, runs=PAPER_RUNS, duration_s=None, seed=0, recordings=200,
                             units=400)
    assert "reduced" not in full
    assert "200 recordings" in full
