"""Sweeps: search space validation, TOML output, holdout split, a 3-trial sweep end to end."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from batch_corpus import write_corpus

pytest.importorskip("optuna")

from replay.batch import LocalExecutor, Recording
from replay.config import ReplayConfig, config_hash, load_config
from replay.errors import ConfigError
from replay.sweep import load_space, run_sweep, split_holdout, to_toml


def _space(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "space.toml"
    p.write_text(text)
    return p


def test_space_kinds_follow_the_config_fields(tmp_path: Path) -> None:
    params = load_space(_space(tmp_path, """
"alg1.lambda_6" = {low = 1, high = 30, log = true}
"alg1.theta" = {low = 20, high = 60}
"alg1.K" = {low = 50, high = 200, step = 10}
"alg1.n0_columns" = {choices = ["all", "common"]}
[alg1.lrf]
d = {low = 51, high = 99}
"""), ReplayConfig())
    kinds = {p.key: p.kind for p in params}
    assert kinds == {"alg1.lambda_6": "float", "alg1.theta": "float", "alg1.K": "int",
                     "alg1.n0_columns": "categorical", "alg1.lrf.d": "int"}


@pytest.mark.parametrize(("text", "message"), [
    ('"alg1.thetaa" = {low = 1, high = 2}', "alg1.thetaa: not a config field"),
    ('"alg1.theta" = {low = 60, high = 20}', r"low \(60\) must be below high \(20\)"),
    ('"alg1.theta" = {low = 0, high = 20}', "value 0.0 is not valid: .*theta must be > 0"),
    ('"alg1.lambda_1" = {low = 0, high = 2, log = true}', "a log range needs low > 0"),
    ('"alg1.K" = {low = 1.5, high = 20}', "integer field"),
    ('"alg1.theta" = {low = 1, hi = 2}', "unknown key 'hi'"),
    ('"alg1.theta" = {choices = []}', "non-empty list"),
    ('"alg1.lrf" = {low = 1, high = 2}', "is a section"),
    ('"alg1.theta" = 3', "expected a table"),
    ("", "the search space is empty"),
    ("this is = = not toml", "malformed TOML"),
])
def test_bad_spaces_name_the_file_and_key(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message) as err:
        load_space(_space(tmp_path, text), ReplayConfig())
    assert "space.toml" in str(err.value)


def test_best_config_toml_round_trips(tmp_path: Path) -> None:
    from replay.config import apply_overrides, to_dict

    cfg = apply_overrides(ReplayConfig(), ["alg1.theta=41.5", "alg1.lrf.d=61",
                                           "alg1.n0_columns=\"common\"", "alg1.lambda_6=1e-3"])
    path = tmp_path / "best.toml"
    path.write_text(to_toml(to_dict(cfg), "a header"))
    assert config_hash(load_config(path)) == config_hash(cfg)


def test_holdout_split_is_deterministic_and_disjoint() -> None:
    recs = [Recording(Path(f"r{i}.mcap"), f"r{i}", f"{i:064x}") for i in range(10)]
    search, held = split_holdout(recs, 0.3, seed=1)
    assert (len(search), len(held)) == (7, 3)
    assert not {r.path for r in search} & {r.path for r in held}
    assert split_holdout(list(reversed(recs)), 0.3, seed=1) == (search, held)
    assert split_holdout(recs, 0.3, seed=2) != (search, held)
    assert split_holdout(recs[:2], 0.9, seed=0)[0]  # always one recording left to search
    with pytest.raises(ConfigError):
        split_holdout(recs, 1.0)


def test_three_trial_sweep_writes_best_config_plot_and_holdout(tmp_path: Path) -> None:
    corpus = write_corpus(tmp_path / "corpus", n=3)
    space = _space(tmp_path, '"alg1.lambda_6" = {low = 1, high = 30, log = true}\n'
                             '"alg1.theta" = {low = 20, high = 60}\n')
    out = tmp_path / "sweep"
    ex = LocalExecutor(2)
    result = run_sweep(corpus, space, ReplayConfig(), out_dir=out, trials=3, executor=ex,
                       holdout=0.34, seed=0)
    summary = json.loads((out / "sweep.json").read_text())
    assert summary["trials"] == 3
    assert len(summary["search_recordings"]) == 2
    assert len(summary["holdout_recordings"]) == 1
    assert 0.0 <= result.search_value <= 1.0
    assert result.holdout_value is not None
    assert 0.0 <= result.holdout_value <= 1.0
    best = load_config(out / "best_config.toml").tracker("alg1")
    assert best.theta == result.best_params["alg1.theta"]
    assert best.lambda_6 == result.best_params["alg1.lambda_6"]
    assert (out / "trials.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import optuna

    study = optuna.load_study(study_name="replay-sweep", storage=f"sqlite:///{out / 'study.db'}")
    assert study.trials[0].params == {"alg1.lambda_6": 1.0, "alg1.theta": 34.0}  # the defaults

    # resumable: asking for 3 trials again runs none
    again = run_sweep(corpus, space, ReplayConfig(), out_dir=out, trials=3, executor=ex,
                      holdout=0.34, seed=0)
    assert again.trials == 3
    assert again.best_params == result.best_params
    with pytest.raises(ConfigError, match="holds a study over"):
        run_sweep(corpus, _space(tmp_path, '"alg1.K" = {low = 50, high = 100}'), ReplayConfig(),
                  out_dir=out, trials=3, executor=ex)


def test_cli_sweep_bad_space_is_one_line_exit_2(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from replay.cli import app

    rec = tmp_path / "a.mcap"
    rec.write_bytes(b"never read: the space is checked first")
    space = _space(tmp_path, '"alg1.theta" = {low = 60, high = 20}')
    result = CliRunner().invoke(app, ["batch", str(rec), "--sweep", str(space), "--trials", "3",
                                      "--out", str(tmp_path / "o")])
    assert result.exit_code == 2
    assert "space.toml: alg1.theta: low (60) must be below high (20)" in result.output
