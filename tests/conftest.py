import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_YCB = Path(os.environ.get("MST_SHARED_YCB", REPO.parent / "shared" / "ycb"))


@pytest.fixture(scope="session")
def shared_ycb() -> Path:
    """The real YCB meshes in ../shared/ycb (official google_16k layout); skips when absent."""
    if not (SHARED_YCB / "005_tomato_soup_can" / "google_16k" / "textured.obj").is_file():
        pytest.skip(f"real YCB meshes not found at {SHARED_YCB}")
    return SHARED_YCB
