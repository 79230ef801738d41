"""The driver's part of an experiment sweep, shared by Experiment I and the preliminary one.

:func:`run_sweep` takes the planned :class:`~spcoae_torch.experiments.runner.Run` s and does,
in this order, what :func:`~spcoae_torch.experiments.exp1.run_exp1` and
:func:`~spcoae_torch.experiments.prelim.run_prelim` both do before they aggregate: check the
backend, refuse a run folder that holds other settings (before anything is written), write
``out/plan.json``, run the runs not yet finished (``out/failures.csv`` for those that failed
twice) and read back the finished ones.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from spcoae_torch.errors import UserError
from spcoae_torch.experiments.backends import check_backend
from spcoae_torch.experiments.results import RunResult, load_results
from spcoae_torch.experiments.runner import Run, run_all, status


def run_sweep(
    runs: Sequence[Run],
    out: Path,
    plan: dict[str, Any],
    *,
    aggregate_only: bool,
    workers: int | None,
    threads: int,
    progress: bool,
    backend: str,
    address: str | None,
    gpus_per_run: float,
    before_runs: Callable[[], None] | None = None,
) -> list[RunResult]:
    """Run (or resume) ``runs`` into ``out`` and return the finished ones' results.

    Args:
        runs: the planned runs, their folders below ``out``.
        out: the experiment's folder; ``plan.json`` is ``plan`` as JSON.
        plan: what was asked, written to ``out/plan.json``.
        aggregate_only: run nothing (and check no backend): only read back what is finished.
        workers, threads, progress, backend, address, gpus_per_run: as for
            :func:`~spcoae_torch.experiments.runner.run_all`.
        before_runs: called before ``plan.json`` is written and any run starts (also with
            ``aggregate_only``), e.g. to load every home once: its error leaves no folder.

    Raises:
        UserError: a folder holding other settings, or no finished run to aggregate.
        SweepFailed: runs failed twice (:func:`~spcoae_torch.experiments.runner.run_all`).
    """
    if not aggregate_only:
        check_backend(backend, address, gpus_per_run)  # e.g. Ray not installed: say how
    for run in runs:
        status(run)  # a folder holding other settings is refused before anything is written
    if before_runs is not None:
        before_runs()
    out.mkdir(parents=True, exist_ok=True)
    (out / "plan.json").write_text(json.dumps(plan, indent=2) + "\n", encoding="utf-8")
    if not aggregate_only:
        run_all(
            runs,
            workers=workers,
            threads=threads,
            progress=progress,
            backend=backend,
            address=address,
            gpus_per_run=gpus_per_run,
            failures=out / "failures.csv",
        )
    results = load_results(runs)
    if not results:
        raise UserError(f"{out}: no finished run to aggregate")
    return results
