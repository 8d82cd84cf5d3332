"""Config: TOML loading, overrides, strict keys and types, stable hashing."""

from __future__ import annotations

from pathlib import Path

import pytest

from replay.config import (
    Alg1Config,
    Clock,
    N0Columns,
    ReplayConfig,
    apply_overrides,
    config_hash,
    load_config,
    to_dict,
)
from replay.errors import ConfigError


def test_defaults_are_the_papers_values() -> None:
    a = ReplayConfig().tracker("alg1")
    assert (a.lrf.n, a.lrf.side_m, a.lrf.d) == (500, 5.0, 75)
    assert (a.K, a.epsilon, a.theta, a.sigma_tau, a.sigma_1, a.sigma_2) == (
        100,
        75.0,
        34,
        7,
        0.9,
        0.8,
    )
    assert a.lambdas == (1.0,) * 8
    assert a.n0_columns is N0Columns.ALL
    assert a.ego_motion is False
    m = ReplayConfig().tracker("mil").mil
    assert (m.samplerInitInRadius, m.samplerSearchWinSize, m.samplerInitMaxNegNum) == (3, 25, 65)
    assert (m.samplerTrackInRadius, m.samplerTrackMaxPosNum, m.samplerTrackMaxNegNum) == (
        4,
        100000,
        65,
    )
    assert m.featureSetNumFeatures == 250


def test_toml_and_overrides(tmp_path: Path) -> None:
    f = tmp_path / "c.toml"
    f.write_text(
        'seed = 7\n[frames]\nclock = "log"\n[frames.topics]\nscan = "/scan"\n'
        "[alg1]\ntheta = 30\n[alg1.lrf]\nd = 61\n"
    )
    cfg = load_config(f, ["alg1.lambda_6=25", "alg1.n0_columns=common", "scoring.fp_radius_m=0.5"])
    a: Alg1Config = cfg.tracker("alg1")
    assert cfg.seed == 7
    assert cfg.frames.clock is Clock.LOG
    assert cfg.frames.topics.scan == "/scan"
    assert (a.theta, a.lrf.d, a.epsilon, a.lambda_6) == (30.0, 61, 61.0, 25.0)
    assert a.n0_columns is N0Columns.COMMON
    assert cfg.scoring.fp_radius_m == 0.5


@pytest.mark.parametrize(
    ("override", "fragment"),
    [
        ("alg1.thta=3", "unknown key 'alg1.thta'"),
        ("alg1.theta=abc", "expected a number"),
        ("alg1.K=0", "K must be >= 1"),
        ("alg1.ego_motion=1", "expected true or false"),
        ("alg1.n0_columns=some", "not one of all, common"),
        ("nosuch.x=1", "unknown section"),
        ("theta", "expected section.field=value"),
    ],
)
def test_bad_overrides_are_one_clear_line(override: str, fragment: str) -> None:
    with pytest.raises(ConfigError) as info:
        apply_overrides(ReplayConfig(), [override])
    assert fragment in str(info.value)
    assert "\n" not in str(info.value)


def test_bad_files_name_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[alg1\n")
    with pytest.raises(ConfigError, match=r"bad\.toml: malformed TOML"):
        load_config(bad)
    unknown = tmp_path / "unknown.toml"
    unknown.write_text("[alg1]\nlambda_9 = 2\n")
    with pytest.raises(ConfigError, match=r"unknown\.toml: .*unknown key 'lambda_9'"):
        load_config(unknown)
    with pytest.raises(ConfigError, match="no such config file"):
        load_config(tmp_path / "missing.toml")


def test_round_trip_and_hash_are_stable() -> None:
    cfg = apply_overrides(ReplayConfig(), ["alg1.theta=30"])
    again = apply_overrides(ReplayConfig(), ["alg1.theta=30.0"])
    assert to_dict(cfg) == to_dict(again)
    assert config_hash(cfg) == config_hash(again)
    assert config_hash(cfg) != config_hash(ReplayConfig())


def test_fusion_defaults_are_the_committed_sweeps_best_trial() -> None:
    """The swept fields of [fusion] are the best trial of benchmarks/fusion_sweep/sweep.json at 4
    significant digits, and the space file searched exactly those fields."""
    import json
    import tomllib

    from replay.fusion_config import FusionConfig

    root = Path(__file__).resolve().parents[1] / "benchmarks" / "fusion_sweep"
    best = json.loads((root / "sweep.json").read_text())["best_params"]
    space = tomllib.loads((root / "space.toml").read_text())
    assert set(best) == set(space)
    defaults = FusionConfig()
    for key, value in best.items():
        field = key.removeprefix("fusion.")
        assert getattr(defaults, field) == float(f"{value:.4g}"), field
