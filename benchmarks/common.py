"""Helpers shared by the benchmark scripts: timing, tables and JSON rows, a learned filter.

Importing it keeps large freed buffers for reuse as the command line does
(:func:`spcoae_torch.allocator.retain_freed_memory`); ``SPCOAE_MALLOC=default`` before a
script times glibc's default instead.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

import torch

from spcoae_torch.allocator import retain_freed_memory
from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.factory import paper_model
from spcoae_torch.observation import Observation

retain_freed_memory()

#: The words of the learned filter's 10 places, one each.
WORDS = [f"place{g}" for g in range(10)]


def learned_filter(
    n: int, R: int, device: torch.device, dtype: torch.dtype, **options: Any
) -> ParticleFilter:
    """A filter of ``R`` particles (seed 0; ``options``: more :class:`ParticleFilter`
    keywords, e.g. the rejuvenation) that has learned ``n`` observations of 10 places with 10
    words: observation ``t`` is place ``t % 10`` said with :data:`WORDS` ``[t % 10]``, at the
    place's centre (drawn once, ``N(0, 3²)`` per axis) plus ``N(0, 0.3²)`` noise."""
    pf = ParticleFilter(paper_model(), R, device=device, dtype=dtype, seed=0, **options)
    g = torch.Generator().manual_seed(0)
    centres = torch.randn(10, 2, generator=g, dtype=torch.float64) * 3
    for step in range(n):
        place = step % 10
        x = centres[place] + 0.3 * torch.randn(2, generator=g, dtype=torch.float64)
        pf.update(Observation(position=x.tolist(), words=[WORDS[place]]))
    return pf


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
