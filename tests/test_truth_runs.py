"""Every truth type scores a run: time-based mu without a pose, distance with one, CLEAR MOT.

The example tracker (examples/nearest_tracker.py) follows the target of tests/truth_bags.py on
every frame and reports both people with stable ids, so every figure is known by hand.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from truth_bags import KINDS, TruthBag, write_truth_bag

import replay.config as config_mod
import replay.plugins as plugins
import replay.trackers.base as base
from replay.config import ReplayConfig
from replay.runner import run_replay
from replay.writers import BagFormat

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SINGLE = {"pose_stamped", "point_stamped", "pose", "point"}  # one person per message


@pytest.fixture(autouse=True)
def nearest(monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    monkeypatch.syspath_prepend(str(EXAMPLES))
    saved = (dict(base._REGISTRY), dict(config_mod.TRACKER_CONFIGS), dict(plugins._SPECS))
    yield plugins.resolve_tracker("nearest_tracker:NearestObject")
    for live, old in zip((base._REGISTRY, config_mod.TRACKER_CONFIGS, plugins._SPECS), saved,
                         strict=True):
        live.clear()
        live.update(old)  # type: ignore[attr-defined]


@pytest.mark.parametrize("fmt", [BagFormat.ROS1, BagFormat.MCAP], ids=lambda f: f.value)
@pytest.mark.parametrize("kind", sorted(KINDS))
def test_every_truth_type_scores_a_run(tmp_path: Path, nearest: str, kind: str,
                                       fmt: BagFormat) -> None:
    people = 1 if kind in SINGLE else 2
    spec = TruthBag(kind=kind, fmt=fmt, ids=(7, 9)[:people])
    bag = write_truth_bag(tmp_path / ("b.bag" if fmt is BagFormat.ROS1 else "b"), spec)
    res = run_replay(bag, [nearest], ReplayConfig(), out_dir=tmp_path / "runs", isolate=False)
    entry = res.summary["trackers"][nearest]
    assert entry["scored"] is True
    assert entry["paper"]["mu_basis"] == "time"
    assert entry["paper"]["L_s"] == pytest.approx(1.9)  # 20 scans at 10 Hz, all annotated
    assert entry["continuous"]["share_correct"] == 1.0
    mot = entry["clear_mot"]
    assert mot["others"] is (people == 2)
    assert (mot["objects"], mot["misses"], mot["false_positives"], mot["id_switches"]) == (
        20 * people, 0, 0, 0)


@pytest.mark.parametrize("frame", ["laser", "odom"])
def test_with_tf_the_basis_is_distance(tmp_path: Path, nearest: str, frame: str) -> None:
    spec = TruthBag(kind="spencer", fmt=BagFormat.ROS1, ids=(7, 9), frame=frame, tf=True,
                    robot_mps=0.5)
    res = run_replay(write_truth_bag(tmp_path / "b.bag", spec), [nearest], ReplayConfig(),
                     out_dir=tmp_path / "runs", isolate=False)
    entry = res.summary["trackers"][nearest]
    assert entry["paper"]["mu_basis"] == "distance"
    assert entry["paper"]["L_m"] == pytest.approx(19 * 0.5 / 10)
    assert entry["continuous"]["share_correct"] == 1.0
    assert entry["clear_mot"]["mota"] == 1.0
