"""Shared fixtures. Tests synthesise inputs; real recordings are read when ../shared exists."""

from __future__ import annotations

from pathlib import Path

import pytest

REAL = Path(__file__).resolve().parents[2] / "shared" / "recordings" / "real"


@pytest.fixture
def real_dir() -> Path:
    """The shared real recordings, or a clean skip when they are not beside the checkout."""
    if not REAL.is_dir():
        pytest.skip("../shared/recordings/real is not present")
    return REAL


@pytest.fixture(autouse=True)
def _replay_logs_reach_caplog():  # type: ignore[no-untyped-def]
    """The CLI stops ``replay`` logs propagating to the root; caplog listens there."""
    import logging

    yield
    logging.getLogger("replay").propagate = True
