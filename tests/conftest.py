"""Shared fixtures: make the repository importable as in an installed checkout."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for path in (ROOT, ROOT / "tests"):
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))


import pytest  # noqa: E402 - after the path set-up above
from shared_data import need_sigverse  # noqa: E402


@pytest.fixture(scope="session")
def sigverse_dir() -> Path:
    """The SIGVerse 3LDK folder with its five homes; skips (or fails, when required) if it is
    missing."""
    return need_sigverse()
