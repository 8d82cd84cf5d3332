"""The examples folder on sys.path, with the tracker registries restored after each test.

Tests that load user trackers (``-t module:Class``, entry points) register them process-wide;
``examples_importable`` puts every registry back as it was.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

import replay.config as config_mod
import replay.plugins as plugins
import replay.trackers.base as base

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture(autouse=True)
def examples_importable(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    monkeypatch.syspath_prepend(str(EXAMPLES))
    saved = (dict(base._REGISTRY), dict(config_mod.TRACKER_CONFIGS), dict(plugins._SPECS))
    yield
    for live, old in zip((base._REGISTRY, config_mod.TRACKER_CONFIGS, plugins._SPECS), saved,
                         strict=True):
        live.clear()
        live.update(old)  # type: ignore[attr-defined]
