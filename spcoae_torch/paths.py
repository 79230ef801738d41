"""Where the shared data sets are read from at run time (never copied into the project).

The data root holds ``datasets/sigverse_3ldk`` (the five SIGVerse homes) and
``datasets/room_sentences`` (Experiment II's corpus). It is, first found:

1. the folder set by :func:`set_data_root` (the commands' ``--data-root``);
2. ``$SPCOAE_DATA``;
3. in a source checkout only (a ``pyproject.toml`` beside the package), ``../shared`` next to
   the checkout.

``$SPCOAE_SIGVERSE`` and ``$SPCOAE_SENTENCES`` point at one data set directly and win over the
root. :func:`data_root_search` says where it looked, for error messages.
"""

from __future__ import annotations

import os
from pathlib import Path

#: The folder above the package: the repository's root in a source checkout.
PACKAGE_PARENT = Path(__file__).resolve().parents[1]

_explicit_root: Path | None = None


def set_data_root(root: str | Path | None) -> None:
    """Use ``root`` as the data root from now on (``None``: back to the environment)."""
    global _explicit_root
    _explicit_root = None if root is None else Path(root).expanduser().resolve()


def source_checkout() -> bool:
    """Whether the package runs from a source checkout (its ``pyproject.toml`` beside it)."""
    return (PACKAGE_PARENT / "pyproject.toml").is_file()


def data_root() -> Path | None:
    """The data root (see the module docstring), or ``None`` where none is configured."""
    if _explicit_root is not None:
        return _explicit_root
    configured = os.environ.get("SPCOAE_DATA")
    if configured:
        return Path(configured).expanduser().resolve()
    if source_checkout():
        return PACKAGE_PARENT.parent / "shared"
    return None


def data_root_search() -> str:
    """Where the data root was looked for, in words (for messages about missing data)."""
    places = []
    if _explicit_root is not None:
        places.append(f"--data-root {_explicit_root}")
    places.append(f"$SPCOAE_DATA ({os.environ.get('SPCOAE_DATA') or 'unset'})")
    if source_checkout():
        places.append(f"the checkout's ../shared ({PACKAGE_PARENT.parent / 'shared'})")
    else:
        places.append("no source checkout to fall back on")
    return "looked at " + ", ".join(places)


def _dataset(variable: str, name: str) -> Path:
    configured = os.environ.get(variable)
    if configured:
        return Path(configured)
    root = data_root()
    if root is None:
        # A path that does not exist; the callers report it with data_root_search().
        return Path(f"<no data root: set --data-root or $SPCOAE_DATA>/datasets/{name}")
    return root / "datasets" / name


def sigverse_root() -> Path:
    """The SIGVerse 3LDK folder: ``$SPCOAE_SIGVERSE`` or ``DATA_ROOT/datasets/sigverse_3ldk``."""
    return _dataset("SPCOAE_SIGVERSE", "sigverse_3ldk")


def room_sentences_root() -> Path:
    """The room-sentence corpus: ``$SPCOAE_SENTENCES`` or ``DATA_ROOT/datasets/room_sentences``."""
    return _dataset("SPCOAE_SENTENCES", "room_sentences")
