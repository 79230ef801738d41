"""The shared data the tests read at run time (never copied here): skip with a reason when it is
absent, fail instead when ``SPCOAE_REQUIRE_DATA`` is set (as ``.ci/run`` does)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from spcoae_torch.paths import sigverse_root

HOMES = ("3LDK_01", "3LDK_02", "3LDK_03", "3LDK_04", "3LDK_05")


def data_required() -> bool:
    """Whether CI asked for the shared data (``SPCOAE_REQUIRE_DATA`` set and not 0)."""
    return os.environ.get("SPCOAE_REQUIRE_DATA", "").strip() not in ("", "0", "false", "no")


def need(path: Path, what: str) -> Path:
    """``path``, or a skip (a failure when the data is required) when it is absent."""
    if not path.exists():
        reason = f"{what} is not at {path}"
        if data_required():
            pytest.fail(f"{reason} -- required because SPCOAE_REQUIRE_DATA is set")
        pytest.skip(reason)
    return path


def need_sigverse() -> Path:
    """The SIGVerse 3LDK folder with its five homes (maps and image features)."""
    root = sigverse_root()
    for home in HOMES:
        for part in ("map", "googlenet_prob"):
            need(root / home / part, "the SIGVerse 3LDK data (set SPCOAE_SIGVERSE to its folder)")
    return root
