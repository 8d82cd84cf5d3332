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
