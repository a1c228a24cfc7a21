"""Shared test helpers. Reference data lives in ../shared/data (next to the repo) and is never copied in."""
from pathlib import Path

import pytest

SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
SUBJECT19 = SHARED_DATA / "hamner2013" / "subject19"

needs_shared = pytest.mark.skipif(
    not SUBJECT19.is_dir(), reason=f"shared reference data absent: {SUBJECT19} (see ../shared/data/README.md)")
