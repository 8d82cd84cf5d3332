"""Ray: a local cluster gives results identical to local processes."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pandas as pd
import pytest
from batch_corpus import comparable, write_corpus

ray = pytest.importorskip("ray")

from replay.batch import LocalExecutor, RayExecutor, run_batch  # noqa: E402
from replay.config import ReplayConfig  # noqa: E402

TRACKERS = ["alg1", "mil"]


@pytest.fixture(scope="module")
def ray_cluster() -> Iterator[None]:
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        yield
    finally:
        ray.shutdown()


def test_ray_results_are_identical_to_local_processes(ray_cluster: None, tmp_path: Path) -> None:
    corpus = write_corpus(tmp_path / "corpus", n=1)
    local = run_batch(corpus, TRACKERS, ReplayConfig(), out_dir=tmp_path / "local",
                      executor=LocalExecutor(2), report=False)
    executor = RayExecutor(None)  # uses the fixture's cluster and leaves it running
    remote = run_batch(corpus, TRACKERS, ReplayConfig(), out_dir=tmp_path / "ray",
                       executor=executor, report=False)
    executor.close()
    assert ray.is_initialized()
    assert remote.errors == []
    assert remote.computed == 2
    pd.testing.assert_frame_equal(comparable(remote.results), comparable(local.results))
