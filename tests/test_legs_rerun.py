"""What the legs tracker logs to Rerun: clusters by P(leg), leg and person tracks, the grid."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rerun.chunk import RrdReader
from synth import SynthSpec, write_recording

from replay.config import ReplayConfig
from replay.rerun_legs import p_colours
from replay.rerun_log import RerunSink
from replay.runner import run_replay


def test_p_leg_colours_run_from_blue_to_red() -> None:
    assert p_colours(np.array([0.0, 1.0, 0.5])).tolist() == [
        [40, 90, 240], [240, 40, 40], [140, 65, 140]]


def test_legs_entities_are_in_the_rrd(tmp_path: Path) -> None:
    rec = write_recording(tmp_path / "walk", SynthSpec(images=False)).path
    rrd = tmp_path / "legs.rrd"
    run_replay(rec, ["legs"], ReplayConfig(), out_dir=tmp_path / "runs", isolate=False,
               sinks=[RerunSink(rrd_path=rrd)])
    store = RrdReader(rrd).stream().collect()
    chunks: dict[str, list] = {}
    for chunk in store.stream():
        chunks.setdefault(chunk.entity_path, []).append(chunk)
    for leaf in ("clusters", "leg_tracks", "leg_tracks/velocity", "people", "people/velocity",
                 "grid"):
        assert f"/lrf/legs/{leaf}" in chunks, leaf
    # the person is found: some frame logs a labelled target person
    labels = [v for c in chunks["/lrf/legs/people"]
              for col in [c.to_record_batch()] for name in col.schema.names
              if name.endswith(":labels")
              for v in col.column(name).to_pylist() if v]
    assert any(any(s.endswith(" *") for s in v) for v in labels)
