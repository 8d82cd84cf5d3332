"""A tiny corpus for the batch, sweep and Ray tests: short synthetic recordings, suite names."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
from synth import SynthSpec, Walker, write_recording

#: Seconds per recording: enough frames for both trackers to lock on, short enough for CI.
DURATION_S = 2.0


def write_corpus(folder: Path, n: int = 3) -> list[Path]:
    """``n`` short recordings with different speeds and sways (so their results differ)."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(n):
        speed = (0.5, 0.9)[i % 2]
        path = folder / f"synth_trousers_v{speed}_s{i:03d}.mcap"
        spec = SynthSpec(duration_s=DURATION_S, seed=i,
                         target=Walker((1.0, 0.0), (speed, 0.0), sway_m=0.1 + 0.1 * i))
        write_recording(path, spec)
        paths.append(path)
    return paths


def comparable(df: pd.DataFrame) -> pd.DataFrame:
    """A results table in a canonical row and column order, for equality checks."""
    return df.sort_values(["recording", "tracker"]).reset_index(drop=True)[sorted(df.columns)]
