"""Shared fixtures; the tests' own helpers (``reference``, ``shared_data``) importable by name.

The package itself is imported as installed (``pip install -e .``): ``spcoae_torch`` with
its ``models``, ``planners`` and ``experiments`` mapped into it.
"""

import sys
from pathlib import Path

TESTS = Path(__file__).resolve().parent
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))


import pytest  # noqa: E402 - after the path set-up above
from shared_data import need_sigverse  # noqa: E402


@pytest.fixture(scope="session")
def sigverse_dir() -> Path:
    """The SIGVerse 3LDK folder with its five homes; skips (or fails, when required) if it is
    missing."""
    return need_sigverse()
