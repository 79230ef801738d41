"""Many runs of :func:`spcoae_torch.exploration.session.explore`, on a backend, resumable.

A :class:`Run` is one exploration (a home, a group -- a method or a pattern --, a trial) with
its full configuration and its folder ``<out>/runs/<home>/<group>/trial<k>/`` (``config.json``,
``observations.jsonl``, ``checkpoint.pt``, ``steps.csv``, ``summary.json``, ``final.png``).
:func:`run_all` runs the runs not yet finished on a backend
(:mod:`spcoae_torch.experiments.backends`: this process, local worker processes or Ray tasks),
each with ``torch.set_num_threads(threads)`` (1 by default: torch's OpenMP threads collapse
when the cores are shared), showing one progress bar over all steps on the driver.

- Resume: :func:`status` decides from the folders alone: a finished run (its ``summary.json``
  written with the same settings) is not run again; an interrupted one is resumed from its
  checkpoint and observation log (exactly the uninterrupted run); the others start anew.
- Failures: a run whose task fails (an error, a worker process killed, a Ray node lost) is
  run again once, resumed from what it had written; a run that fails twice is reported with its
  errors, in ``failures.csv`` (where asked) and in the :class:`SweepFailed` raised after
  every other run has finished. Nothing is dropped silently: a run that needed its second try
  is listed there too (``recovered``).

The tasks write their folders themselves, on a file system the driver sees too: the driver
decides what to run from those folders, and a task killed mid-run leaves a checkpoint from
which its retry (on any node) resumes.
"""

from __future__ import annotations

import csv
import json
import sys
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from spcoae_torch.errors import UserError
from spcoae_torch.experiments.backends import Task, absolute, make_backend, set_threads
from spcoae_torch.experiments.homes import Density, Home, quiet_environment
from spcoae_torch.exploration.config import RunConfig
from spcoae_torch.exploration.run_store import CONFIG, LOG, RunFolder

__all__ = [
    "ATTEMPTS",
    "CHECKPOINT_EVERY",
    "IMAGE_EVERY",
    "FAILURE_COLUMNS",
    "Run",
    "SweepFailed",
    "execute",
    "expected_steps",
    "logged_steps",
    "run_all",
    "run_folder",
    "run_steps",
    "set_threads",
    "status",
]

#: Tries per run: the first and one retry.
ATTEMPTS = 2
#: Steps between an experiment run's checkpoints: writing one costs about 20 ms at R = 1000
#: (an eighth of a 0.8 m run's time at one per step); a resumed run replays at most 9 logged
#: steps, which gives the same run.
CHECKPOINT_EVERY = 10
#: Steps between an experiment run's TensorBoard pictures (besides the first and the last):
#: one costs about 0.4 s (matplotlib's drawing and rendering), which at every 5 steps was
#: more than the decisions and updates of a 0.8 m run together (cProfile of one run on
#: 3LDK_05, 52 steps, R = 1000: 12 pictures 4.7 s, decisions 1.2 s, updates 0.9 s of 10.3 s).
IMAGE_EVERY = 25
#: The columns of ``failures.csv``.
FAILURE_COLUMNS = ["run", "folder", "outcome", "attempts", "error", "first_error"]

#: Settings that may differ between a stored run and the plan without making it another run.
_FREE_KEYS = {
    "env.name",
    "env.data_root",
    "filter.device",
    "steps",
    "checkpoint_every",
    "image_every",
}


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


def execute(
    folder: str, config: RunConfig, state: str, tick: Callable[[], None] | None = None
) -> dict[str, Any]:
    """Run (``new``) or resume (``partial``) one exploration; returns its summary.

    This is what each task of a backend runs (:mod:`spcoae_torch.experiments.backends`), in
    this process, a worker process or a Ray task; ``tick()`` is called after every step.
    """
    from spcoae_torch.envs import EnvironmentWarning
    from spcoae_torch.exploration.session import explore, load_run_environment

    def on_step(*_: Any) -> None:
        if tick is not None:
            tick()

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


def run_steps(runs: Sequence[Run]) -> dict[Run, int]:
    """The steps of each run (each candidate once, or the ``steps`` cap)."""
    sizes: dict[tuple[str, str, float, float], int] = {}
    steps = {}
    for run in runs:
        env = run.config.env
        key = (run.home.spec, env.mode, env.spacing, env.clearance)
        if key not in sizes:
            sizes[key] = quiet_environment(
                key[0], key[1], Density(env.spacing, env.clearance)
            ).n_candidates
        cap = run.config.steps
        steps[run] = sizes[key] if cap is None else min(cap, sizes[key])
    return steps


def expected_steps(runs: Sequence[Run]) -> int:
    """The steps of all ``runs`` (each candidate once, or the ``steps`` cap)."""
    return sum(run_steps(runs).values())


def logged_steps(run: Run) -> int:
    """The steps an interrupted run has logged (its resume starts about there)."""
    log = run.folder / LOG
    return sum(1 for _ in open(log, encoding="utf-8")) if log.exists() else 0


class SweepFailed(UserError):
    """Some runs failed twice; the others finished. ``failures`` holds one row per run that
    failed at least once (:data:`FAILURE_COLUMNS`)."""

    def __init__(self, message: str, failures: list[dict[str, Any]]) -> None:
        super().__init__(message)
        self.failures = failures


def run_all(
    runs: Sequence[Run],
    *,
    workers: int | None = None,
    threads: int = 1,
    progress: bool = True,
    context: str = "spawn",
    backend: str = "local",
    address: str | None = None,
    gpus_per_run: float = 0.0,
    failures: str | Path | None = None,
    task: Callable[..., dict[str, Any]] = execute,
) -> dict[Run, dict[str, Any]]:
    """Run every run not yet done; returns the summary of every run (done ones read back).

    ``backend="local"``: with ``workers`` <= 1 (the default) one run after another in this
    process, otherwise ``workers`` processes started by ``context`` (``spawn`` by default;
    ``fork`` starts faster). ``backend="ray"``: each run one Ray task (``num_cpus=threads``,
    ``num_gpus=gpus_per_run``) on the cluster at ``address`` (``auto``, ``ray://host:port``)
    or, without one, on a private local Ray instance of ``workers`` CPUs (default: all).

    A failed run is tried once more (resumed); ``failures`` (a path: ``<out>/failures.csv``)
    receives every run that failed at least once, and is removed when none did. ``task`` is
    what runs each run, ``task(folder, config, state, tick=...)`` (:func:`execute`; a test
    passes a wrapper); it must be picklable for worker processes and Ray.

    Raises:
        UserError: a run folder does not fit the plan (before anything runs), or the backend
            cannot start.
        SweepFailed: some runs failed twice (after the others finished; rerunning resumes
            them).
        KeyboardInterrupt: the sweep was stopped (the running tasks are stopped too; rerunning
            resumes).
    """
    states = {run: status(run) for run in runs}  # raises before anything runs
    todo = [run for run in runs if states[run] != "done"]
    sweep = _Sweep(todo, states, progress, f"{len(todo)} run(s) of {len(runs)}")
    try:
        if todo:
            with make_backend(
                backend,
                sweep.tick,
                workers=workers,
                threads=threads,
                context=context,
                address=address,
                gpus_per_run=gpus_per_run,
            ) as engine:
                sweep.run(engine, task)
    except KeyboardInterrupt:
        sweep.bar.close()
        finished = sum(1 for run in todo if (run.folder / "summary.json").exists())
        print(
            f"interrupted: {len(runs) - len(todo) + finished} of {len(runs)} run(s) are "
            "finished; the same command resumes the others",
            file=sys.stderr,
        )
        raise
    sweep.bar.close()
    rows = sweep.failure_rows()
    if failures is not None:
        _write_failures(Path(failures), rows)
    failed = [r for r in rows if r["outcome"] == "failed"]
    if failed:
        where = f" (also in {failures})" if failures is not None else ""
        raise SweepFailed(
            f"{len(failed)} run(s) of {len(runs)} failed twice{where}; the others finished, "
            "rerun the same command to try the failed ones again:\n" + _failure_table(failed),
            rows,
        )
    summaries = dict(sweep.summaries)
    for run in runs:
        if run not in summaries:
            summaries[run] = _read_summary(run.folder)
    return summaries


class _Sweep:
    """The driver's side of :func:`run_all`: the queue, the tries, the progress bar."""

    def __init__(
        self, todo: Sequence[Run], states: dict[Run, str], progress: bool, desc: str
    ) -> None:
        self.runs = dict(enumerate(todo))
        self.states = states
        self.steps = run_steps(todo)
        self.done = {  # steps counted on the bar, per run
            run: min(self.steps[run], logged_steps(run)) if states[run] == "partial" else 0
            for run in todo
        }
        self.attempts = dict.fromkeys(todo, 0)
        self.errors: dict[Run, list[str]] = {run: [] for run in todo}
        self.summaries: dict[Run, dict[str, Any]] = {}
        self.bar = tqdm(
            total=sum(self.steps.values()),
            initial=sum(self.done.values()),
            disable=not progress or not todo,
            unit="step",
            desc=desc,
            smoothing=0.05,
        )

    def tick(self, key: int, steps: int) -> None:
        run = self.runs[key]
        self._count(run, self.done[run] + steps)

    def _count(self, run: Run, steps: int) -> None:
        steps = min(self.steps[run], steps)
        self.bar.update(steps - self.done[run])
        self.done[run] = steps

    def run(self, engine: Any, task: Callable[..., dict[str, Any]]) -> None:
        waiting = list(self.runs)
        in_flight: set[int] = set()
        while waiting or in_flight:
            while waiting and len(in_flight) < engine.slots:
                key = waiting.pop(0)
                run = self.runs[key]
                self.attempts[run] += 1
                args = (absolute(run.folder), run.config, self.states[run])
                engine.submit(Task(key, task, args))
                in_flight.add(key)
            for outcome in engine.poll(0.5):
                in_flight.discard(outcome.key)
                run = self.runs[outcome.key]
                self.bar.set_postfix_str(run.label)
                if outcome.error is None:
                    self._finished(run, outcome.result)
                elif self._retry(run, outcome.error):
                    waiting.insert(0, outcome.key)

    def _finished(self, run: Run, summary: dict[str, Any]) -> None:
        self.summaries[run] = summary
        self._count(run, self.steps[run])

    def _retry(self, run: Run, error: str) -> bool:
        """Record the error; whether the run goes round again."""
        self.errors[run].append(error)
        if self.attempts[run] >= ATTEMPTS:
            return False
        try:
            self.states[run] = status(run)  # what the failed try left: resume from there
        except UserError as bad:
            self.errors[run].append(str(bad))
            return False
        if self.states[run] == "done":  # it finished, then its worker died
            self._finished(run, _read_summary(run.folder))
            return False
        self.bar.write(f"{run.label} failed ({error}); trying it once more", file=sys.stderr)
        self._count(run, logged_steps(run))
        return True

    def failure_rows(self) -> list[dict[str, Any]]:
        return [
            {
                "run": run.label,
                "folder": str(run.folder),
                "outcome": "recovered" if run in self.summaries else "failed",
                "attempts": self.attempts[run],
                "error": errors[-1],
                "first_error": errors[0],
            }
            for run, errors in self.errors.items()
            if errors
        ]


def _write_failures(path: Path, rows: list[dict[str, Any]]) -> None:
    if not rows:
        path.unlink(missing_ok=True)  # an earlier sweep's failures were resumed since
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=FAILURE_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)


def _failure_table(rows: list[dict[str, Any]]) -> str:
    lines = ["| run | attempts | error |", "|---|---:|---|"]
    lines += [f"| {r['run']} | {r['attempts']} | {r['error']} |" for r in rows]
    return "\n".join(lines)


def _read_summary(folder: Path) -> dict[str, Any]:
    return json.loads((folder / "summary.json").read_text(encoding="utf-8"))
