"""Experiment I (paper, "Experiment I: Simulator environments"): methods x homes x trials.

Every run is :func:`spcoae_torch.exploration.session.explore` with the paper's settings
(R = 1000, J = 10, α = 1.0, β = 0.01, γ = 0.1, m0 = 0, κ0 = 0.001, V0 = diag(1.5, 1.5),
ν0 = 4.0, K = L = 10, η = 0.005, every candidate visited once), changed only where a method says so
(:mod:`spcoae_torch.experiments.methods`) or where asked (``particles``, ``pseudo``, ``steps``).

Seeds: trial k of every method on every home has seed k (k = 0 .. trials - 1), the seed of
the particle filter (the explorer's own generator, used by Random, gets k + 1). The methods
thus share their seeds trial by trial, as comparisons paired by trial need; homes differ by
their maps, not their seeds.

Outputs in ``out``: ``plan.json``, ``runs/<home>/<method>/trial<k>/`` (one explore folder
each) and everything :func:`spcoae_torch.experiments.aggregate.aggregate` writes.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from spcoae_torch.errors import UserError
from spcoae_torch.experiments.aggregate import aggregate
from spcoae_torch.experiments.ceiling import DEFAULT_CEILING, CeilingSettings
from spcoae_torch.experiments.homes import (
    PAPERS_DENSITY,
    Density,
    Home,
    check_homes,
    resolve_homes,
)
from spcoae_torch.experiments.methods import PAPER_METHODS, Method, parse_methods
from spcoae_torch.experiments.runner import Run, run_folder
from spcoae_torch.experiments.sweep import run_sweep
from spcoae_torch.exploration.config import EnvConfig

#: The paper's trials per home.
TRIALS = 10


def plan_exp1(
    out: str | Path,
    homes: Sequence[Home],
    methods: Sequence[Method],
    *,
    trials: int = TRIALS,
    mode: str = "grid",
    particles: int = 1000,
    pseudo: int = 10,
    steps: int | None = None,
    device: str = "cpu",
    settings: Sequence[str] = (),
    density: Density = PAPERS_DENSITY,
) -> list[Run]:
    """Every run of the experiment, home by home, method by method, trial by trial;
    ``settings`` (``PATH=VALUE``, ``--set``) change every run's configuration."""
    if trials < 1:
        raise UserError(f"--trials must be >= 1, got {trials}")
    runs = []
    for home in homes:
        for method in methods:
            for trial in range(trials):
                config = method.run_config(  # a method's @R= / @J= win
                    pseudo=pseudo,
                    particles=particles,
                    env=EnvConfig(
                        home.spec, mode, spacing=density.spacing, clearance=density.clearance
                    ),
                    steps=steps,
                    filter={"device": device},
                    seed=trial,
                ).replace(settings)
                folder = run_folder(out, home, method.folder, trial)
                runs.append(Run(home, method.folder, trial, folder, config))
    return runs


def run_exp1(
    out: str | Path,
    *,
    homes: str | Path | Sequence[Home],
    methods: str | Sequence[str] | Sequence[Method] = PAPER_METHODS,
    trials: int = TRIALS,
    mode: str = "grid",
    particles: int = 1000,
    pseudo: int = 10,
    steps: int | None = None,
    device: str = "cpu",
    workers: int | None = None,
    threads: int = 1,
    backend: str = "local",
    address: str | None = None,
    gpus_per_run: float = 0.0,
    progress: bool = True,
    aggregate_only: bool = False,
    pictures: bool = True,
    settings: Sequence[str] = (),
    density: Density = PAPERS_DENSITY,
    ceiling: CeilingSettings | None = DEFAULT_CEILING,
) -> list[dict[str, Any]]:
    """Run (or resume) Experiment I into ``out`` and write its outputs; returns the table rows.

    ``homes`` is an ``--homes`` value (:func:`~spcoae_torch.experiments.homes.resolve_homes`)
    or homes;
    ``methods`` method specs or :class:`Method` s. ``aggregate_only`` writes the outputs from
    the runs already finished without running anything. ``backend`` (``local`` or ``ray``),
    ``workers``, ``threads``, ``address`` and ``gpus_per_run`` say where the runs execute
    (:func:`~spcoae_torch.experiments.runner.run_all`); runs that failed twice are listed in
    ``out/failures.csv`` and raise :class:`~spcoae_torch.experiments.runner.SweepFailed`.
    ``ceiling`` sets the batch posterior per home (:mod:`~spcoae_torch.experiments.ceiling`);
    ``None`` leaves it out.
    """
    out = Path(out)
    home_list = resolve_homes(homes) if isinstance(homes, str | Path) else list(homes)
    method_list = as_methods(methods)
    runs = plan_exp1(
        out,
        home_list,
        method_list,
        trials=trials,
        mode=mode,
        particles=particles,
        pseudo=pseudo,
        steps=steps,
        device=device,
        settings=settings,
        density=density,
    )
    plan = {
        "homes": [vars(h) for h in home_list],
        "methods": [m.name for m in method_list],
        "trials": trials,
        "mode": mode,
        "particles": particles,
        "pseudo": pseudo,
        "steps": steps,
        "settings": list(settings),
        "spacing": density.spacing,
        "clearance": density.clearance,
        "seeds": "trial k has seed k for every method and home",
    }
    results = run_sweep(
        runs,
        out,
        plan,
        aggregate_only=aggregate_only,
        workers=workers,
        threads=threads,
        progress=progress,
        backend=backend,
        address=address,
        gpus_per_run=gpus_per_run,
        before_runs=lambda: check_homes(home_list, mode, density),
    )
    return aggregate(
        results,
        method_list,
        home_list,
        out,
        mode=mode,
        pictures=pictures,
        density=density,
        ceiling=ceiling,
    )


def as_methods(methods: str | Sequence[str] | Sequence[Method]) -> list[Method]:
    """Methods from a comma-separated string, specs or :class:`Method` s."""
    if isinstance(methods, str):
        return parse_methods(methods)
    if all(isinstance(m, Method) for m in methods):
        return list(methods)  # type: ignore[arg-type]
    return parse_methods([str(m) for m in methods])
