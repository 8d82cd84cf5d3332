"""The legs tracker over every real laser recording in ../shared (skipped when absent)."""

from __future__ import annotations

from pathlib import Path

import pytest

from replay.config import ReplayConfig
from replay.errors import RoleError
from replay.frames import open_frames
from replay.trackers import create

pytestmark = pytest.mark.real


def person_shares(real: Path) -> dict[str, float]:
    """Share of scans with at least one person track, per recording with a laser scan."""
    cfg = ReplayConfig()
    paths = sorted([*real.glob("*/*.bag"), *(p for p in (real / "rosbag2").glob("*")
                                              if p.is_dir())])
    out = {}
    for path in paths:
        try:
            stream = open_frames(path, cfg.frames)
            stream.__enter__()
        except RoleError:
            continue  # no LaserScan in it
        try:
            tracker = create("legs")
            tracker.reset(stream.meta.rig, cfg.tracker("legs"))
            n = with_person = 0
            for frame in stream:
                step = tracker.step(frame)
                n += 1
                with_person += bool(step.tracks)
        finally:
            stream.__exit__(None, None, None)
        out[path.name] = with_person / max(n, 1)
    return out


def test_legs_runs_on_every_real_laser_recording(real_dir: Path) -> None:
    shares = person_shares(real_dir)
    assert {"demo_stationary_simple_environment.bag", "positive_1.bag",
            "rms_1xxx_lms_1xx_movement_off.bag"} <= set(shares)
    # people walk around the robot in the leg_tracker demo nearly all the time
    assert shares["demo_stationary_simple_environment.bag"] >= 0.8
    assert shares["positive_1.bag"] > 0.2
    # a static scene with nobody in it (a SICK test bag): nothing ever becomes a person
    assert shares["rms_1xxx_lms_1xx_movement_off.bag"] == 0.0
