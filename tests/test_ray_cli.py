"""`replay batch --ray local` through the CLI gives the same results table as local workers."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from batch_corpus import comparable, write_corpus
from typer.testing import CliRunner

from replay.cli import app

ray = pytest.importorskip("ray")


def test_cli_ray_local_matches_local_workers(tmp_path: Path) -> None:
    if ray.is_initialized():
        ray.shutdown()
    corpus = write_corpus(tmp_path / "corpus", n=1)
    runner = CliRunner()
    local = runner.invoke(app, ["batch", *map(str, corpus), "-t", "mil", "--workers", "1",
                                "--out", str(tmp_path / "local")])
    assert local.exit_code == 0, local.output
    remote = runner.invoke(app, ["batch", *map(str, corpus), "-t", "mil", "--ray", "local",
                                 "--out", str(tmp_path / "ray")])
    assert remote.exit_code == 0, remote.output
    assert "units: 1 run, 0 cached, 0 failed" in remote.output
    pd.testing.assert_frame_equal(
        comparable(pd.read_parquet(tmp_path / "ray" / "results.parquet")),
        comparable(pd.read_parquet(tmp_path / "local" / "results.parquet")))
    assert not ray.is_initialized()  # the private local Ray is shut down again
