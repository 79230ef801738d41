"""Finished runs read back: their summary and their per-step columns, and mean ± std."""

from __future__ import annotations

import csv
import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from spcoae_torch.experiments.runner import Run


@dataclass
class RunResult:
    """One finished run: ``summary.json`` and ``steps.csv`` (column -> ``[T]`` float64)."""

    home: str
    group: str
    trial: int
    folder: Path
    summary: dict[str, Any]
    steps: dict[str, np.ndarray]

    def final(self, key: str) -> float:
        """A summary value as a float (NaN when missing)."""
        value = self.summary.get(key)
        return float("nan") if value is None else float(value)

    def seconds(self) -> np.ndarray:
        """``[T]`` computation time of each step: decision plus update, in seconds."""
        return self.steps["seconds_decision"] + self.steps["seconds_update"]


def read_steps(path: str | Path) -> dict[str, np.ndarray]:
    """The columns of a ``steps.csv`` as float arrays (empty cells are NaN)."""
    with open(path, newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    if not rows:
        return {}
    return {
        key: np.array([float(r[key]) if r[key] not in ("", None) else np.nan for r in rows])
        for key in rows[0]
    }


def read_result(folder: Path, home: str | None, group: str, trial: int) -> RunResult | None:
    """The result stored in a run's ``folder`` (``None`` without its ``summary.json``);
    ``home=None`` takes the environment its summary names."""
    summary_path = folder / "summary.json"
    if not summary_path.exists():
        return None
    summary = json.loads(summary_path.read_text(encoding="utf-8"))
    steps = read_steps(folder / "steps.csv")
    return RunResult(home or summary["env"], group, trial, folder, summary, steps)


def load_results(runs: Iterable[Run]) -> list[RunResult]:
    """The results of runs that finished (a run without ``summary.json`` is left out)."""
    found = (read_result(run.folder, run.home.name, run.group, run.trial) for run in runs)
    return [result for result in found if result is not None]


def mean_std(values: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof 1; 0 for one value; NaN for none)."""
    array = np.asarray(values, dtype=float)
    array = array[np.isfinite(array)]
    if array.size == 0:
        return float("nan"), float("nan")
    return float(array.mean()), float(array.std(ddof=1)) if array.size > 1 else 0.0


def select(
    results: Iterable[RunResult], *, home: str | None = None, group: str | None = None
) -> list[RunResult]:
    """The results of one home and/or one group."""
    return [
        r
        for r in results
        if (home is None or r.home == home) and (group is None or r.group == group)
    ]


def write_csv(path: Path, rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> None:
    """Rows as CSV (floats with 6 significant digits, NaN as an empty cell)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(columns), extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: _cell(row.get(k)) for k in columns})


def _cell(value: Any) -> Any:
    if isinstance(value, float | np.floating):
        return "" if not np.isfinite(value) else f"{float(value):.6g}"
    return value
