"""What two run folders must share to be the same run: the per-step table and the summary
without their timings, the particles (the checkpoint's tensors) and the observation log."""

from __future__ import annotations

import csv
import json
import warnings
from pathlib import Path
from typing import Any

import torch

from spcoae_torch.exploration.run_files import TornLogWarning, read_log


def table(folder: Path) -> list[dict[str, str]]:
    """``steps.csv`` without the ``seconds_*`` timing columns."""
    with open(folder / "steps.csv", newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    return [{k: v for k, v in row.items() if not k.startswith("seconds_")} for row in rows]


def summary(folder: Path) -> dict[str, Any]:
    """``summary.json`` without its timing."""
    values = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    values.pop("seconds_per_step")
    return values


def particles(folder: Path) -> dict[str, Any]:
    """The checkpoint (explorer, filter and RNG state; the metric rows without timings)."""
    state = torch.load(folder / "checkpoint.pt", map_location="cpu", weights_only=True)
    state["rows"] = [
        {k: v for k, v in row.items() if not k.startswith("seconds_")} for row in state["rows"]
    ]
    return state


def records(folder: Path) -> list[dict[str, Any]]:
    """The complete records of the observation log (a torn last line left out)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TornLogWarning)
        return read_log(folder / "observations.jsonl").records


def assert_equal(a: Any, b: Any, where: str = "") -> None:
    """Nested dicts/lists with tensors: the same keys, equal tensors (values and dtype),
    equal leaves (a NaN equals a NaN)."""
    if isinstance(a, torch.Tensor) or isinstance(b, torch.Tensor):
        assert isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor), where
        assert a.dtype == b.dtype and a.shape == b.shape, where
        assert torch.equal(a, b) or torch.allclose(a, b, rtol=0, atol=0, equal_nan=True), where
    elif isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), f"{where}: {set(a) ^ set(b)}"
        for key in a:
            assert_equal(a[key], b[key], f"{where}[{key!r}]")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), f"{where}: lengths differ"
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_equal(x, y, f"{where}[{k}]")
    elif isinstance(a, float) and a != a:
        assert isinstance(b, float) and b != b, where
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def assert_same_run(folder: Path, reference: Path) -> None:
    """``folder`` holds exactly the run of ``reference`` (timings aside)."""
    assert table(folder) == table(reference)
    assert summary(folder) == summary(reference)
    assert_equal(particles(folder), particles(reference), "checkpoint")
    assert records(folder) == records(reference)
