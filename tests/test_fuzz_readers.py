"""Mutated recordings (synthetic and real): readers and decoders only ever raise ReplayError."""

from __future__ import annotations

import contextlib
import json
import logging
import shutil
import tempfile
from pathlib import Path

import pytest
from bags import BagSpec, tiago_bag
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from replay.config import FramesConfig
from replay.errors import ReplayError
from replay.frames import open_frames
from replay.info import recording_info
from replay.writers import BagFormat

SPEC = BagSpec(duration_s=0.3, image_size=(32, 24))
SEEDS: dict[str, bytes] = {}
REAL = Path(__file__).resolve().parents[2] / "shared" / "recordings" / "real"


def _seeds() -> dict[str, bytes]:
    if not SEEDS:
        tmp = Path(tempfile.mkdtemp())
        for name, fmt in (("a.bag", BagFormat.ROS1), ("b.mcap", BagFormat.MCAP),
                          ("c.db3", BagFormat.SQLITE3), ("d.mcap", BagFormat.ROS1)):
            SEEDS[name] = tiago_bag(tmp / name, fmt, SPEC).read_bytes()
        real = REAL / "leg_tracker" / "positive_1.bag"
        if real.is_file():
            SEEDS["real.bag"] = real.read_bytes()[:200_000]
        shutil.rmtree(tmp)
    return SEEDS


def _info_json(path: Path) -> None:
    json.dumps(recording_info(path).to_dict(), allow_nan=False)


def _read_all(path: Path) -> None:
    with open_frames(path, FramesConfig()) as stream:
        for frame in stream:
            if frame.image is not None:
                with contextlib.suppress(ReplayError):
                    _ = frame.image.bgr


mutation = st.tuples(st.floats(0, 1), st.integers(1, 64), st.binary(min_size=1, max_size=64),
                     st.sampled_from(["flip", "cut", "splice"]))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=st.sampled_from(["a.bag", "b.mcap", "c.db3", "d.mcap", "real.bag"]),
       mutations=st.lists(mutation, min_size=1, max_size=4))
def test_mutated_recordings_raise_only_replay_errors(
        name: str, mutations: list[tuple[float, int, bytes, str]]) -> None:
    seeds = _seeds()
    if name not in seeds:
        name = "a.bag"
    data = bytearray(seeds[name])
    for where, length, junk, kind in mutations:
        at = int(where * (len(data) - 1))
        if kind == "flip":
            for i in range(at, min(at + length, len(data))):
                data[i] ^= 0xFF
        elif kind == "cut":
            del data[at:]
        else:
            data[at:at + len(junk)] = junk
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / name
        path.write_bytes(bytes(data))
        logging.getLogger("replay").setLevel(logging.CRITICAL)
        try:
            for run in (_read_all, _info_json):
                message = ""
                try:
                    run(path)
                except ReplayError as err:
                    message = str(err)
                assert "\n" not in message
        finally:
            logging.getLogger("replay").setLevel(logging.NOTSET)


@pytest.mark.parametrize("size", [0, 7, 100])
def test_tiny_prefixes(tmp_path: Path, size: int) -> None:
    for name, data in _seeds().items():
        path = tmp_path / name
        path.write_bytes(data[:size])
        with pytest.raises(ReplayError):
            _read_all(path)
