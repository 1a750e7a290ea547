import os
from pathlib import Path

import pytest
from hypothesis import settings

# Property tests draw from a fixed seed so every run (and CI) explores the same examples; set
# HYPOTHESIS_PROFILE=explore to search with fresh randomness.
settings.register_profile("repeatable", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("OMNITRACK_SHARED_DATA", REPO.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Path of the real reference data (../shared/data). Absent in a user's clone: those tests skip, saying why."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"reference data not found at {SHARED_DATA} (it ships with the CI machine, not with the repo; "
                    f"set OMNITRACK_SHARED_DATA to point at it)")
    return SHARED_DATA


@pytest.fixture
def rng():
    import numpy as np

    return np.random.default_rng(12345)
