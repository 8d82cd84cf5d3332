"""docs/screenshots.py's cut of a replay .rrd at a stamp: nothing after it, every event once."""

from __future__ import annotations

import dataclasses
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest
from test_rerun_follow import write_rrd
from test_rerun_log import DT_NS, FP_EPISODE, T0_NS, Rrd, _frames

from replay.attribution import Episode

SCRIPT = Path(__file__).resolve().parents[1] / "docs" / "screenshots.py"
#: Logged when the run closes, not in time order: a loss from frame 3, then the FP at frame 1.
LOST = Episode("lost", 3, 4, T0_NS + 3 * DT_NS, T0_NS + 5 * DT_NS, 2, "scoring", "n0 37.0",
               then="correct")
FP = dataclasses.replace(FP_EPISODE, start_frame=1, end_frame=1, start_ns=T0_NS + DT_NS,
                         end_ns=T0_NS + 2 * DT_NS, then="lost")


def _script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("screenshots", SCRIPT)
    assert spec is not None
    assert spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["screenshots"] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def rrd(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_rrd(tmp_path_factory.mktemp("shots") / "replay.rrd", _frames(),
                     {"trackers": {"alg1": {"episodes": [LOST.to_dict(), FP.to_dict()]}}})


def _texts(r: Rrd, entity: str) -> list[tuple[float, str]]:
    tab = r.table(entity)
    name = next(n for n in tab.column_names if n.endswith("text"))
    times = tab.column("time").to_pylist() if "time" in tab.column_names else [None] * len(tab)
    return sorted((t.total_seconds(), v[0]) for t, v in zip(times, tab.column(name).to_pylist(),
                                                            strict=True)
                  if t is not None and v is not None)


def test_cut_keeps_every_event_before_the_stamp_once(rrd: Path, tmp_path: Path) -> None:
    shots = _script()
    out = shots.cut(rrd, 0.35, tmp_path / "cut.rrd", set())
    before = [e for e in _texts(Rrd(rrd), "/events/alg1") if e[0] <= 0.35]
    after = _texts(Rrd(out), "/events/alg1")
    # init at 0 s, the FP at 0.1 s (then lost: no reacquired line), the camera re-init at
    # 0.2 s, the loss at 0.3 s; its reacquired line at 0.5 s is after the cut
    assert [round(t, 2) for t, _ in after] == [0.0, 0.1, 0.2, 0.3]
    assert after == before
    assert "alg1 false positive" in after[1][1]
    assert "alg1 reinit" in after[2][1]
    assert "alg1 lost for 0.2 s" in after[3][1]


def test_cut_drops_later_rows_and_old_images_but_keeps_the_plots(rrd: Path, tmp_path: Path,
                                                                  monkeypatch: pytest.MonkeyPatch
                                                                  ) -> None:
    shots = _script()
    monkeypatch.setattr(shots, "RECENT_S", 0.15)
    out = shots.cut(rrd, 0.35, tmp_path / "cut.rrd", {"/camera/alg1/c_p"})
    r = Rrd(out)
    # frames 0..3 are before 0.35 s; the plots keep all four, the image the last 0.15 s (2, 3)
    assert r.column("/metrics/alg1/rho", "scalars") == [[3.0], [4.0], [5.0], [6.0]]
    images = r.table("/camera/image").column("frame").to_pylist()
    assert sorted(f for f in images if f is not None) == [2, 3]
    assert "/camera/alg1/c_p" not in r.chunks
    # the trail keeps its whole history up to the cut
    assert len(r.column("/follow/odom/path/robot", "positions")) == 4
