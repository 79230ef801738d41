"""Time the filter update and the IG decision quiet and beside busy processes, in one run.

    python benchmarks/contention.py [--busy 1] [--repeats 3] [--json] [--no-exp2]

(``--repeats``: the quiet-loaded pairs of blocks per row.)

A robot runs SLAM, navigation and speech beside the learner. This script starts ``--busy``
processes of its own (each a Python loop that keeps one core busy), and for each kernel and
thread setting alternates blocks of timed calls without and with them (quiet, loaded, quiet,
loaded: load from outside hits both alike), and prints the median of each and their ratio
``loaded / quiet``. Kernels: one update at R = 1000 after 100 observations (benchmarks/
update.py's), the IG decision at Experiment I scale (A = 100, R = 1000, J = 10, one word) and,
unless ``--no-exp2``, at Experiment II scale (A = 53, R = 1000, J = 10, 200 words, 8 per
pseudo-utterance), both from benchmarks/decision.py's states. Thread settings: one thread,
one per core (torch's default) and ``auto`` (:mod:`spcoae_torch.threads`: before each call,
the cores no other task is running on).
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import torch
from common import WORDS, emit, learned_filter, parser
from decision import experiment_state

from spcoae_torch import threads
from spcoae_torch.observation import Observation
from spcoae_torch.planners import InformationGain

COLUMNS = ["kernel", "threads", "busy", "quiet_ms", "loaded_ms", "ratio"]
BUSY_LOOP = "while True: pass"


@contextmanager
def busy_processes(count: int) -> Iterator[None]:
    """``count`` processes, each keeping one core busy, for the ``with`` block."""
    procs = [subprocess.Popen([sys.executable, "-c", BUSY_LOOP]) for _ in range(count)]
    try:
        time.sleep(0.5)  # let them reach their loop
        yield
    finally:
        for proc in procs:
            proc.kill()
        for proc in procs:
            proc.wait()


def timed(run: Callable[[], object], setting: str, calls: int) -> list[float]:
    """Seconds of ``calls`` calls of ``run`` with the thread ``setting`` (a count or ``auto``,
    applied before each call as the explorer does)."""
    policy = threads.parse_threads(setting)
    times = []
    for _ in range(calls):
        policy.apply()
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return times


def row(kernel: str, run: Callable[[], object], setting: str, busy: int, calls: int, blocks: int):
    run()  # warm up
    quiet: list[float] = []
    loaded: list[float] = []
    for _ in range(blocks):
        quiet += timed(run, setting, calls)
        with busy_processes(busy):
            loaded += timed(run, setting, calls)
    q, lo = statistics.median(quiet), statistics.median(loaded)
    return {
        "kernel": kernel,
        "threads": setting,
        "busy": busy,
        "quiet_ms": q * 1e3,
        "loaded_ms": lo * 1e3,
        "ratio": lo / q,
    }


def kernels(exp2: bool) -> list[tuple[str, Callable[[], object], int]]:
    """``(name, call, calls per block)`` of every kernel."""
    cpu = torch.device("cpu")
    pf = learned_filter(100, 1000, cpu, torch.float64)
    obs = Observation(position=[0.5, -0.5], words=[WORDS[3]])
    found: list[tuple[str, Callable[[], object], int]] = [
        ("update, R = 1000", lambda: pf.update(obs), 10)
    ]
    generator = torch.Generator().manual_seed(0)
    scales: list[tuple[str, dict[str, Any], int]] = [
        ("IG decision, Exp I (A = 100, R = 1000, J = 10)", dict(A=100, G=10, words=1), 5)
    ]
    if exp2:
        scales.append(("IG decision, Exp II (A = 53, 200 words, 8 per utterance)",
                       dict(A=53, G=200, words=8), 1))  # fmt: skip
    for name, scale, calls in scales:
        experiment = 1 if scale["words"] == 1 else 2
        model, state, candidates = experiment_state(experiment, R=1000, device=cpu, **scale)
        planner = InformationGain()

        def decide(model=model, state=state, candidates=candidates, planner=planner) -> None:
            planner.score(model, state, candidates, generator=generator)

        found.append((name, decide, calls))
    return found


def main(argv: list[str] | None = None) -> None:
    p = parser(__doc__.splitlines()[0])
    p.set_defaults(repeats=3)
    p.add_argument("--busy", type=int, default=1, help="busy processes started (default 1)")
    p.add_argument("--no-exp2", dest="exp2", action="store_false", help="leave Exp II out")
    args = p.parse_args(argv)
    torch.set_grad_enabled(False)
    settings = ["1", str(os.cpu_count() or 1), "auto"]
    rows = [
        row(name, run, setting, args.busy, calls, args.repeats)
        for name, run, calls in kernels(args.exp2)
        for setting in settings
    ]
    emit(rows, COLUMNS, args.json)


if __name__ == "__main__":
    main()
