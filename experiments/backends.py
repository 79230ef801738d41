"""Where the runs of a sweep execute: this process, a pool of local processes, or Ray.

A backend runs :class:`Task` s (a picklable function and its arguments, called as
``function(*args, tick=tick)`` where ``tick()`` reports one step done) and hands back an
:class:`Outcome` per task, its result or its error as text. It never retries and never
decides what is done: :func:`spcoae_torch.experiments.runner.run_all` does that the same way
for every backend. The interface is four calls, so that another engine (Dask, a Slurm array)
would be one more class:

- :attr:`Backend.slots`: how many tasks may be in flight at once;
- :meth:`Backend.submit`: start a task;
- :meth:`Backend.poll`: wait up to ``timeout`` seconds, pass the steps reported meanwhile to
  ``on_tick(key, steps)`` and return the tasks that ended (with a result or an error);
- :meth:`Backend.close` (leaving the ``with`` block): stop whatever still runs.

The backends:

- :class:`InProcess` (``local`` with one worker): one task after another in this process;
- :class:`LocalPool` (``local`` with W > 1 workers): W worker processes (``spawn``), each with
  its own pipe to the driver, so that a worker that dies (killed, out of memory) is seen at
  once, its task reported as failed, and a new worker takes its place;
- :class:`RayBackend` (``ray``): each task one Ray task with ``num_cpus = threads`` (1 by
  default: one torch thread) and ``num_gpus = gpus_per_run``; a small actor collects the steps
  for the driver's progress bar. Without ``address`` it starts a private local Ray instance
  (``num_cpus = workers * threads``; Ray's dashboard when its dependencies are installed,
  ``pip install 'ray[default]'``); with one (``auto``, ``ray://host:port``, ``host:port``) it
  connects to that cluster and, where ``workers`` is given, keeps at most that many tasks in
  flight. Ray itself is an optional extra: ``pip install -e '.[ray]'``.

Every worker (process or Ray task) runs with ``torch.set_num_threads(threads)`` and the
driver's data root, so that a run is the same run wherever it executes.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import multiprocessing.connection as mp_connection
import os
import signal
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from spcoae_torch.errors import UserError

#: The backends by name (``--backend``).
BACKENDS = ("local", "ray")
#: What ``--backend ray`` says where Ray is not installed.
RAY_MISSING = (
    "--backend ray needs Ray, an optional extra: pip install -e '.[ray]' (from a source "
    "checkout) or pip install 'ray>=2.6,<3'; add 'ray[default]' for its dashboard"
)

OnTick = Callable[[int, int], None]


@dataclass(frozen=True)
class Task:
    """One unit of work: ``function(*args, tick=tick)``, picklable, named by ``key``."""

    key: int
    function: Callable[..., Any]
    args: tuple[Any, ...]


@dataclass(frozen=True)
class Outcome:
    """How a task ended: its ``result``, or its ``error`` (text; None when it succeeded)."""

    key: int
    result: Any = None
    error: str | None = None


def describe(error: BaseException) -> str:
    """An error in one line: ``Type: message`` (a Ray error as its cause where it has one)."""
    cause = getattr(error, "cause", None)
    if isinstance(cause, BaseException) and cause is not error:
        error = cause
    text = str(error).strip().splitlines()
    return f"{type(error).__name__}: {text[0] if text else ''}".rstrip(": ")


def set_threads(threads: int) -> None:
    """``torch.set_num_threads(threads)`` (and one inter-op thread where still allowed)."""
    import torch

    torch.set_num_threads(threads)
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:  # already set, or parallel work already started in this process
        pass


def driver_data_root() -> str | None:
    """The data root this process uses (``--data-root``, ``$SPCOAE_DATA``, ...), as text."""
    from spcoae_torch.paths import data_root

    root = data_root()
    return None if root is None else str(root)


def _prepare_worker(threads: int, data_root: str | None) -> None:
    from spcoae_torch.allocator import retain_freed_memory

    retain_freed_memory()
    set_threads(threads)
    if data_root is not None:
        from spcoae_torch.paths import set_data_root

        set_data_root(data_root)


class Backend:
    """Runs tasks; see the module docstring. Use it as a context manager."""

    slots: int = 1

    def __init__(self, on_tick: OnTick | None = None) -> None:
        self.on_tick = on_tick or (lambda key, steps: None)

    def submit(self, task: Task) -> None:
        raise NotImplementedError

    def poll(self, timeout: float) -> list[Outcome]:
        raise NotImplementedError

    def close(self, interrupted: bool = False) -> None:
        """Stop what still runs (``interrupted``: at once, the sweep was stopped)."""

    def __enter__(self) -> Backend:
        return self

    def __exit__(self, kind: Any, *_: Any) -> None:
        self.close(interrupted=kind is not None)


class InProcess(Backend):
    """Each task in this process, one after another (``poll`` runs the next one)."""

    def __init__(self, on_tick: OnTick | None = None, *, threads: int = 1) -> None:
        super().__init__(on_tick)
        self._waiting: list[Task] = []
        set_threads(threads)  # the data root is this process's own

    def submit(self, task: Task) -> None:
        self._waiting.append(task)

    def poll(self, timeout: float) -> list[Outcome]:
        if not self._waiting:
            return []
        task = self._waiting.pop(0)

        def tick() -> None:
            self.on_tick(task.key, 1)

        try:
            return [Outcome(task.key, task.function(*task.args, tick=tick))]
        except Exception as error:  # noqa: BLE001 - the runner reports it
            return [Outcome(task.key, error=describe(error))]


def _pool_worker(conn: Any, threads: int, data_root: str | None) -> None:
    """A :class:`LocalPool` worker: tasks in, ``("tick", key)`` and ``("end", Outcome)`` out."""
    _prepare_worker(threads, data_root)
    try:
        while True:
            task = conn.recv()
            if task is None:
                return
            try:
                result = task.function(
                    *task.args, tick=lambda key=task.key: conn.send(("tick", key))
                )
                outcome = Outcome(task.key, result)
            except Exception as error:  # noqa: BLE001 - the driver reports it
                outcome = Outcome(task.key, error=describe(error))
            conn.send(("end", outcome))
    except (KeyboardInterrupt, EOFError, BrokenPipeError):
        return  # the sweep was stopped, or the driver is gone


@dataclass
class _Worker:
    process: Any
    conn: Any
    key: int | None = None  # the task it runs


class LocalPool(Backend):
    """``workers`` local processes started by ``context``; a dead worker fails its task only."""

    def __init__(
        self,
        on_tick: OnTick | None = None,
        *,
        workers: int = 2,
        threads: int = 1,
        context: str = "spawn",
        data_root: str | None = None,
    ) -> None:
        super().__init__(on_tick)
        self.slots = workers
        self._ctx = multiprocessing.get_context(context)
        self._args = (threads, data_root)
        self._workers: list[_Worker] = []

    def _start(self) -> _Worker:
        here, there = self._ctx.Pipe(duplex=True)
        process = self._ctx.Process(target=_pool_worker, args=(there, *self._args), daemon=True)
        process.start()
        there.close()
        worker = _Worker(process, here)
        self._workers.append(worker)
        return worker

    def submit(self, task: Task) -> None:
        for worker in [w for w in self._workers if w.key is None]:
            try:
                worker.conn.send(task)
            except OSError:  # it died while idle: let it go
                self._drop(worker)
                continue
            worker.key = task.key
            return
        worker = self._start()
        worker.conn.send(task)
        worker.key = task.key

    def _drop(self, worker: _Worker) -> None:
        worker.process.join(5)
        worker.conn.close()
        self._workers.remove(worker)

    def poll(self, timeout: float) -> list[Outcome]:
        busy = [w for w in self._workers if w.key is not None]
        if not busy:
            return []
        ready = mp_connection.wait([w.conn for w in busy], timeout)
        outcomes = []
        for worker in busy:
            if worker.conn not in ready:
                continue
            try:
                while worker.conn.poll():
                    kind, payload = worker.conn.recv()
                    if kind == "tick":
                        self.on_tick(payload, 1)
                    else:
                        outcomes.append(payload)
                        worker.key = None
                        break
            except (EOFError, OSError):  # the process died: its pipe closed
                worker.process.join(5)
                code = worker.process.exitcode
                why = f"killed by signal {-code}" if code is not None and code < 0 else code
                outcomes.append(
                    Outcome(worker.key, error=f"WorkerDied: the worker process died ({why})")
                )
                self._drop(worker)
        return outcomes

    def close(self, interrupted: bool = False) -> None:
        for worker in self._workers:
            with contextlib.suppress(OSError):
                if interrupted and worker.process.is_alive() and worker.process.pid:
                    os.kill(worker.process.pid, signal.SIGINT)  # explore stops cleanly
                else:
                    worker.conn.send(None)
        for worker in self._workers:
            worker.process.join(10)
            if worker.process.is_alive():
                worker.process.terminate()
                worker.process.join(5)
            worker.conn.close()
        self._workers = []


def import_ray() -> Any:
    """The ``ray`` module, or a :class:`UserError` that says how to install it."""
    try:
        import ray
    except ImportError:
        raise UserError(RAY_MISSING) from None
    return ray


def dashboard_available() -> bool:
    """Whether Ray's dashboard dependencies (``ray[default]``) are installed."""
    try:
        from ray._private.utils import check_dashboard_dependencies_installed
    except ImportError:  # another Ray layout: try the dashboard's own server
        import importlib.util

        return all(importlib.util.find_spec(m) is not None for m in ("aiohttp", "aiohttp_cors"))
    return bool(check_dashboard_dependencies_installed())


class _Progress:
    """The Ray actor that counts the steps of every task, read by the driver."""

    def __init__(self) -> None:
        self.counts: dict[int, int] = {}

    def add(self, key: int, steps: int = 1) -> None:
        self.counts[key] = self.counts.get(key, 0) + steps

    def take(self) -> dict[int, int]:
        counts, self.counts = self.counts, {}
        return counts


def _ray_call(
    function: Callable[..., Any],
    args: tuple[Any, ...],
    threads: int,
    data_root: str | None,
    progress: Any,
    key: int,
) -> Any:
    """What a Ray task runs: the worker prepared like any other, steps sent to ``progress``."""
    _prepare_worker(threads, data_root)

    def tick() -> None:
        if progress is not None:
            progress.add.remote(key, 1)

    return function(*args, tick=tick)


class RayBackend(Backend):
    """Each task one Ray task; see the module docstring."""

    def __init__(
        self,
        on_tick: OnTick | None = None,
        *,
        address: str | None = None,
        workers: int | None = None,
        threads: int = 1,
        gpus_per_run: float = 0.0,
        data_root: str | None = None,
    ) -> None:
        super().__init__(on_tick)
        ray = self._ray = import_ray()
        self._owned = False
        if not ray.is_initialized():
            options: dict[str, Any] = {"log_to_driver": False}
            if address is None:  # a private instance on this machine (never another one's)
                os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # unless asked for
                options.update(
                    address="local",
                    num_cpus=None if workers is None else workers * threads,
                    include_dashboard=dashboard_available(),
                )
            else:
                options["address"] = address
            try:
                ray.init(**options)
            except (ConnectionError, RuntimeError, ValueError) as error:
                raise UserError(f"--address {address}: cannot reach Ray: {error}") from None
            self._owned = True
        self.slots = workers if (address is not None and workers) else sys.maxsize
        self._task = ray.remote(_ray_call).options(
            num_cpus=threads, num_gpus=gpus_per_run or 0, max_retries=0
        )
        self._progress = ray.remote(num_cpus=0)(_Progress).remote()
        self._threads, self._data_root = threads, data_root
        self._refs: dict[Any, int] = {}

    def submit(self, task: Task) -> None:
        ref = self._task.remote(
            task.function, task.args, self._threads, self._data_root, self._progress, task.key
        )
        self._refs[ref] = task.key

    def _ticks(self) -> None:
        for key, steps in self._ray.get(self._progress.take.remote()).items():
            self.on_tick(key, steps)

    def poll(self, timeout: float) -> list[Outcome]:
        if not self._refs:
            return []
        ready, _ = self._ray.wait(list(self._refs), num_returns=len(self._refs), timeout=timeout)
        self._ticks()
        outcomes = []
        for ref in ready:
            key = self._refs.pop(ref)
            try:
                outcomes.append(Outcome(key, self._ray.get(ref)))
            except Exception as error:  # noqa: BLE001 - a task's error, a dead worker or node
                outcomes.append(Outcome(key, error=describe(error)))
        return outcomes

    def close(self, interrupted: bool = False) -> None:
        ray = self._ray
        if interrupted:  # stop the tasks still running, so that none writes on after us
            for ref in self._refs:
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)
        self._refs = {}
        with contextlib.suppress(Exception):
            ray.kill(self._progress)
        if self._owned:
            ray.shutdown()


def make_backend(
    name: str,
    on_tick: OnTick | None = None,
    *,
    workers: int | None = None,
    threads: int = 1,
    context: str = "spawn",
    address: str | None = None,
    gpus_per_run: float = 0.0,
) -> Backend:
    """The backend ``name`` (``local`` or ``ray``) with these settings; see the module docstring.

    Raises:
        UserError: an unknown backend, settings the backend does not take, or Ray missing.
    """
    check_backend(name, address, gpus_per_run)
    if workers is not None and workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")
    if threads < 1:
        raise UserError(f"--threads must be >= 1, got {threads}")
    if name == "ray":
        return RayBackend(
            on_tick,
            address=address,
            workers=workers,
            threads=threads,
            gpus_per_run=gpus_per_run,
            data_root=driver_data_root(),
        )
    if (workers or 1) <= 1:
        return InProcess(on_tick, threads=threads)
    return LocalPool(
        on_tick, workers=workers, threads=threads, context=context, data_root=driver_data_root()
    )


def check_backend(name: str, address: str | None = None, gpus_per_run: float = 0.0) -> None:
    """Refuse a backend that cannot start, before anything is planned or written."""
    if name not in BACKENDS:
        raise UserError(f"--backend must be one of {', '.join(BACKENDS)}, got {name!r}")
    if gpus_per_run < 0:
        raise UserError(f"--gpus-per-run must be >= 0, got {gpus_per_run}")
    if name == "ray":
        import_ray()
    elif address is not None:
        raise UserError("--address names a Ray cluster: it needs --backend ray")
    elif gpus_per_run:
        raise UserError(
            "--gpus-per-run reserves GPUs for Ray tasks: it needs --backend ray (locally every "
            "worker uses --device as it is)"
        )


def absolute(path: str | Path) -> str:
    """``path`` made absolute here: a worker's current folder may be another."""
    return str(Path(path).expanduser().resolve())


def run_one(
    name: str,
    function: Callable[..., Any],
    *,
    steps: int | None = None,
    progress: bool = True,
    desc: str | None = None,
    **options: Any,
) -> Any:
    """``function(tick=...)`` as one task of the backend ``name`` (``options`` as for
    :func:`make_backend`), with a progress bar of ``steps`` here; returns its result.

    Not retried: for a run that cannot resume (Experiment II's figures need every step in one
    process), where a second try would have to overwrite the first.

    Raises:
        UserError: the task failed (the message is its error).
    """
    from tqdm import tqdm

    bar = tqdm(total=steps, disable=not progress, unit="step", desc=desc)

    def on_tick(key: int, count: int) -> None:
        bar.update(count if steps is None else max(0, min(count, steps - bar.n)))

    outcomes: list[Outcome] = []
    try:
        with make_backend(name, on_tick, **options) as engine:
            engine.submit(Task(0, function, ()))
            while not outcomes:
                outcomes = engine.poll(0.5)
    finally:
        bar.close()
    error = outcomes[0].error
    if error is not None:
        raise UserError(error.removeprefix("UserError: "))
    return outcomes[0].result
