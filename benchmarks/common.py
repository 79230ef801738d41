"""Helpers shared by the benchmark scripts: timing, tables and JSON rows."""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable, Sequence

import torch


def median_seconds(
    run: Callable[[], object], *, repeats: int, warmup: int = 2, device: torch.device | None = None
) -> float:
    """Median wall time of ``run()`` over ``repeats`` calls after ``warmup`` calls."""

    def synchronise() -> None:
        if device is not None and device.type == "cuda":
            torch.cuda.synchronize(device)

    for _ in range(warmup):
        run()
    synchronise()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        synchronise()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def devices() -> list[torch.device]:
    """The CPU, and the first CUDA device when there is one."""
    found = [torch.device("cpu")]
    if torch.cuda.is_available():
        found.append(torch.device("cuda"))
    return found


def parser(description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--json", action="store_true", help="print a JSON list of rows")
    p.add_argument("--repeats", type=int, default=20, help="timed runs per row (median)")
    return p


def emit(rows: Sequence[dict], columns: Sequence[str], as_json: bool) -> None:
    """Print ``rows`` as a Markdown table (or JSON when ``as_json``)."""
    if as_json:
        print(json.dumps(list(rows), indent=1))
        return
    print("| " + " | ".join(columns) + " |")
    print("|" + "|".join("---" for _ in columns) + "|")
    for row in rows:
        cells = []
        for c in columns:
            value = row[c]
            cells.append(f"{value:.3g}" if isinstance(value, float) else str(value))
        print("| " + " | ".join(cells) + " |")
