"""Shared fixtures: where the real data live, and a fresh plugin registry."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

# Property tests explore a fixed, reproducible set of examples, so that a CI run is never
# red by the luck of the draw; SEGPOSE_HYPOTHESIS=explore draws new ones (for hunting bugs).
settings.register_profile("reproducible", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(
    "explore" if os.environ.get("SEGPOSE_HYPOTHESIS") == "explore" else "reproducible"
)

REPO = Path(__file__).resolve().parents[1]
#: Real motion-capture data beside the project (never copied into it).
SHARED_DATA = REPO.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Path of ``../shared/data``; skips the test with a clear message where it is absent."""
    if not (SHARED_DATA / "real").is_dir():
        pytest.skip(f"real data not found at {SHARED_DATA} (../shared/data beside the project)")
    return SHARED_DATA


@pytest.fixture(scope="session")
def real_data(shared_data: Path) -> Path:
    """Path of ``../shared/data/real``."""
    return shared_data / "real"
