"""What the tests of the miniature sweeps (Experiment I, the preliminary experiment) share."""

from __future__ import annotations

import csv
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import torch


def rows_of(path: str | Path) -> list[dict[str, str]]:
    """The rows of a CSV file written by a sweep, each ``{column: text}``."""
    with open(path, newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def run_once(
    tmp_path_factory: pytest.TempPathFactory,
    name: str,
    sweep: Callable[..., list[dict[str, Any]]],
    **options: Any,
) -> tuple[Path, list[dict[str, Any]]]:
    """``sweep(out, **options)`` into a fresh folder ``out`` named after ``name``, with one
    torch thread (for a module-scoped fixture): ``(out, the table's rows)``."""
    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp(name)
    return out, sweep(out, **options)
