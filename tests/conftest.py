"""Shared fixtures."""

from __future__ import annotations

import pytest
from hypothesis import settings

from scanvib.config.params import PRESETS, Config

# The first call of a numba function compiles it (or loads it from the cache),
# which can exceed hypothesis' per-example deadline; timing is not under test.
settings.register_profile("scanvib", deadline=None)
settings.load_profile("scanvib")


@pytest.fixture
def paper() -> Config:
    """The paper's Section 4 design (Table 2, β = 160)."""
    return PRESETS["paper"]
