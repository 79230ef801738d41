"""Where the shared data sets are read from at run time (never copied into the project)."""

from __future__ import annotations

import os
from pathlib import Path

#: The repository's root (the folder holding pyproject.toml) when run from a checkout.
REPO_ROOT = Path(__file__).resolve().parents[1]


def sigverse_root() -> Path:
    """The SIGVerse 3LDK folder: ``$SPCOAE_SIGVERSE`` or ``../shared/datasets/sigverse_3ldk``."""
    configured = os.environ.get("SPCOAE_SIGVERSE")
    if configured:
        return Path(configured)
    return REPO_ROOT.parent / "shared" / "datasets" / "sigverse_3ldk"


def room_sentences_root() -> Path:
    """The room-sentence corpus: ``$SPCOAE_SENTENCES`` or ``../shared/datasets/room_sentences``."""
    configured = os.environ.get("SPCOAE_SENTENCES")
    if configured:
        return Path(configured)
    return REPO_ROOT.parent / "shared" / "datasets" / "room_sentences"
