"""Many runs of :func:`spcoae_torch.exploration.session.explore`, in parallel processes, resumable.

A :class:`Run` is one exploration (a home, a group -- a method or a pattern --, a trial) with
its full configuration and its folder ``<out>/runs/<home>/<group>/trial<k>/`` (``config.json``,
``observations.jsonl``, ``checkpoint.pt``, ``steps.csv``, ``summary.json``, ``final.png``).
:func:`run_all` runs the runs not yet finished over a pool of worker processes, each with
``torch.set_num_threads(threads)`` (1 by default: torch's OpenMP threads collapse when the
cores are shared), showing one progress bar over all steps. A finished run (its
``summary.json`` written with the same settings) is not run again; an interrupted one is
resumed from its checkpoint and observation log (exactly the uninterrupted run).
"""

from __future__ import annotations

import concurrent.futures as cf
import functools
import json
import multiprocessing
import queue as queue_module
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from spcoae_torch.errors import UserError
from spcoae_torch.experiments.homes import Density, Home, quiet_environment
from spcoae_torch.exploration.config import RunConfig
from spcoae_torch.exploration.run_store import CONFIG, LOG, RunFolder

#: Settings that may differ between a stored run and the plan without making it another run.
_FREE_KEYS = {
    "env.name",
    "env.data_root",
    "filter.device",
    "steps",
    "checkpoint_every",
    "image_every",
}

_TICK: Callable[[], None] | None = None  # called after every step (progress)


@dataclass(frozen=True)
class Run:
    """One planned exploration."""

    home: Home
    group: str
    trial: int
    folder: Path
    config: RunConfig = field(compare=False)

    @property
    def label(self) -> str:
        return f"{self.home.name}/{self.group}/trial{self.trial}"


def run_folder(out: str | Path, home: Home, group: str, trial: int) -> Path:
    """``<out>/runs/<home>/<group>/trial<trial>``."""
    return Path(out) / "runs" / home.name / group / f"trial{trial}"


def status(run: Run) -> str:
    """``done`` (finished with these settings), ``partial`` (to resume) or ``new``.

    Raises:
        UserError: the folder holds a run with other settings, or with more steps than asked.
    """
    folder = RunFolder(run.folder)
    if not (run.folder / CONFIG).exists():
        return "new"
    stored = RunConfig.from_dict(folder.config()).flat()
    asked_config = run.config.flat()
    differ = sorted(
        k for k, v in asked_config.items() if k in stored and k not in _FREE_KEYS and stored[k] != v
    )
    if differ:
        details = ", ".join(f"{k}: stored {stored[k]!r}, asked {asked_config[k]!r}" for k in differ)
        raise UserError(
            f"{run.folder} holds a run with other settings ({details}); use another --out"
        )
    asked, had = run.config.steps, stored.get("steps")
    if asked is not None and (had is None or had > asked):
        raise UserError(
            f"{run.folder} was run with more steps ({had or 'all'}) than asked ({asked}); use "
            "another --out"
        )
    if (run.folder / "summary.json").exists() and asked == had:
        return "done"
    return "partial"


def execute(folder: str, config: RunConfig, state: str) -> dict[str, Any]:
    """Run (``new``) or resume (``partial``) one exploration; returns its summary.

    This is what a worker process runs; per-step progress goes to the worker's queue.
    """
    from spcoae_torch.envs import EnvironmentWarning
    from spcoae_torch.exploration.session import explore, load_run_environment

    def on_step(*_: Any) -> None:
        if _TICK is not None:
            _TICK()

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EnvironmentWarning)  # shown once by the main process
        if state == "partial":
            steps = config.steps
            if steps is None:  # every candidate: explore's resume needs the number
                steps = load_run_environment(config).n_candidates
            summary = explore(
                folder,
                resume=True,
                steps=steps,
                progress=False,
                tensorboard=False,
                on_step=on_step,
            )
            stored = RunFolder(folder).config()
            if stored.get("steps") != config.steps:  # extended: record the new length
                RunFolder(folder).write_json(CONFIG, {**stored, "steps": config.steps})
        else:
            summary = explore(
                folder,
                config,
                overwrite=True,
                progress=False,
                tensorboard=False,
                on_step=on_step,
            )
    return summary


def _init_worker(channel: Any, threads: int) -> None:
    global _TICK
    _TICK = functools.partial(channel.put, 1)
    set_threads(threads)


def set_threads(threads: int) -> None:
    """``torch.set_num_threads(threads)`` (and one inter-op thread where still allowed)."""
    import torch

    torch.set_num_threads(threads)
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:  # already set, or parallel work already started in this process
        pass


def expected_steps(runs: Sequence[Run]) -> int:
    """The steps of all ``runs`` (each candidate once, or the ``steps`` cap)."""
    sizes: dict[tuple[str, str, float, float], int] = {}
    total = 0
    for run in runs:
        env = run.config.env
        key = (run.home.spec, env.mode, env.spacing, env.clearance)
        if key not in sizes:
            sizes[key] = quiet_environment(
                key[0], key[1], Density(env.spacing, env.clearance)
            ).n_candidates
        cap = run.config.steps
        total += sizes[key] if cap is None else min(cap, sizes[key])
    return total


def logged_steps(run: Run) -> int:
    """The steps an interrupted run has logged (its resume starts about there)."""
    log = run.folder / LOG
    return sum(1 for _ in open(log, encoding="utf-8")) if log.exists() else 0


def run_all(
    runs: Sequence[Run],
    *,
    workers: int = 1,
    threads: int = 1,
    progress: bool = True,
    context: str = "spawn",
) -> dict[Run, dict[str, Any]]:
    """Run every run not yet done; returns the summary of every run (done ones read back).

    ``workers`` <= 1 runs them one after another in this process (with ``threads`` torch
    threads); otherwise a :class:`~concurrent.futures.ProcessPoolExecutor` of ``workers``
    processes started by ``context`` (``spawn`` by default; ``fork`` starts faster).

    Raises:
        UserError: a run folder does not fit the plan (before anything runs), or some runs
            failed (after the others finished; rerunning resumes them).
    """
    states = {run: status(run) for run in runs}  # raises before anything runs
    todo = [run for run in runs if states[run] != "done"]
    summaries: dict[Run, dict[str, Any]] = {}
    failures: list[str] = []
    bar = tqdm(
        total=expected_steps(todo) if todo else 0,
        initial=sum(logged_steps(run) for run in todo if states[run] == "partial"),
        disable=not progress or not todo,
        unit="step",
        desc=f"{len(todo)} run(s) of {len(runs)}",
        smoothing=0.05,
    )
    if todo and workers <= 1:
        global _TICK
        set_threads(threads)
        _TICK = functools.partial(bar.update, 1)
        try:
            for run in todo:
                bar.set_postfix_str(run.label)
                try:
                    summaries[run] = execute(str(run.folder), run.config, states[run])
                except Exception as error:  # noqa: BLE001 - reported with the others
                    failures.append(f"{run.label}: {type(error).__name__}: {error}")
        finally:
            _TICK = None
    elif todo:
        ctx = multiprocessing.get_context(context)
        channel = ctx.Queue()
        with cf.ProcessPoolExecutor(
            max_workers=workers,
            mp_context=ctx,
            initializer=_init_worker,
            initargs=(channel, threads),
        ) as pool:
            futures = {
                pool.submit(execute, str(run.folder), run.config, states[run]): run for run in todo
            }
            pending = set(futures)
            while pending:
                done, pending = cf.wait(pending, timeout=0.5, return_when=cf.FIRST_COMPLETED)
                _drain(channel, bar)
                for future in done:
                    run = futures[future]
                    try:
                        summaries[run] = future.result()
                    except Exception as error:  # noqa: BLE001 - reported with the others
                        failures.append(f"{run.label}: {type(error).__name__}: {error}")
                    bar.set_postfix_str(run.label)
        _drain(channel, bar)
    bar.close()
    if failures:
        raise UserError(
            f"{len(failures)} run(s) failed (rerun to retry them; finished runs are kept):\n  "
            + "\n  ".join(failures)
        )
    for run in runs:
        if run not in summaries:
            summaries[run] = _read_summary(run.folder)
    return summaries


def _drain(channel: Any, bar: tqdm) -> None:
    count = 0
    while True:
        try:
            count += channel.get_nowait()
        except queue_module.Empty:
            break
    if count:
        bar.update(count)


def _read_summary(folder: Path) -> dict[str, Any]:
    return json.loads((folder / "summary.json").read_text(encoding="utf-8"))
