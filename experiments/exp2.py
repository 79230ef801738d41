"""Experiment II (paper, "Experiment II: Real environment"): sentences, revisits, 100 steps.

The person answers every visit with a different real sentence about the room type of the place
(:class:`~spcoae_torch.language.sentences.SentenceTeacher`, through the paper's five preprocessing
steps); the robot may come back to a candidate; Experiment II's hyperparameters; the IG
planner with pseudo-utterances as long as utterances seen so far. Composes
:func:`spcoae_torch.exploration.session.explore` and adds:

- ``learning.png``: the learned model at steps 5, 20, 25 and 80 (position distributions as
  ellipses, each labelled with its top-5 words by PMI), like the paper's figure;
- ``ig.png``: IG per step over the candidates (max, min, mean ± standard deviation);
- ``pmi.json``: the top words of every position distribution of the best particle, per step;
- ``experiment2.json``: the summary plus the step at which the IG stopping rule would have
  stopped (the largest IG below ``stop_below``, by default 10 % of the largest IG seen so far,
  for ``patience`` consecutive steps).
"""

from __future__ import annotations

import csv
import functools
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from spcoae_torch.experiments.homes import PAPERS_DENSITY, Density  # noqa: E402
from spcoae_torch.exploration.config import configure  # noqa: E402
from spcoae_torch.exploration.explorer import Explorer, Step  # noqa: E402
from spcoae_torch.exploration.monitor import LearnedView, learned_view  # noqa: E402
from spcoae_torch.exploration.run_store import RunFolder  # noqa: E402
from spcoae_torch.exploration.session import explore  # noqa: E402
from spcoae_torch.language.sentences import SentenceTeacher, load_sentences  # noqa: E402
from spcoae_torch.records.figures import figure_grid  # noqa: E402

SNAPSHOTS = (5, 20, 25, 80)


def stopping_step(
    ig_max: Sequence[float],
    threshold: float | None = None,
    patience: int = 3,
    fraction: float = 0.1,
) -> int | None:
    """The step (1-based) at which the IG stopping rule stops, or None if it never would.

    The rule stops at the ``patience``-th consecutive step whose largest IG is below the
    threshold: ``threshold`` if given, else ``fraction`` of the largest IG seen so far (an
    online rule: it needs nothing from the future).
    """
    streak, peak = 0, -np.inf
    for step, value in enumerate(ig_max, 1):
        peak = max(peak, value)
        limit = threshold if threshold is not None else fraction * peak
        streak = streak + 1 if value < limit else 0
        if streak >= patience:
            return step
    return None


def ig_figure(rows: Sequence[dict[str, float]]) -> plt.Figure:
    """IG over the candidates per step: max, min, mean ± std (the paper's IG figure)."""
    steps = np.array([r["step"] for r in rows])
    get = {
        k: np.array([r[k] for r in rows], dtype=float)
        for k in ("ig_max", "ig_min", "ig_mean", "ig_std")
    }
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(steps, get["ig_max"], label="max", color="#d62728")
    ax.plot(steps, get["ig_min"], label="min", color="#1f77b4")
    ax.plot(steps, get["ig_mean"], label="mean", color="black")
    ax.fill_between(
        steps,
        get["ig_mean"] - get["ig_std"],
        get["ig_mean"] + get["ig_std"],
        color="grey",
        alpha=0.3,
        label="mean ± std",
    )
    ax.set_xlabel("step")
    ax.set_ylabel("IG over candidates")
    ax.legend()
    fig.tight_layout()
    return fig


def learning_figure(
    explorer: Explorer, views: dict[int, LearnedView], paths: dict[int, np.ndarray]
) -> plt.Figure:
    """The learned model at each snapshot step, ellipses labelled with top-5 PMI words."""
    fig, axes = figure_grid(len(views))
    for ax, (step, view) in zip(axes, sorted(views.items()), strict=True):
        view.draw(ax, explorer.env, path=paths[step], title=f"step {step}")
    fig.tight_layout()
    return fig


def run_experiment2(
    out: str | Path,
    *,
    home: str = "flat6",
    mode: str = "grid",
    sentences: str | Path | None = None,
    steps: int = 100,
    planner: str = "ig",
    ig_form: str = "paper",
    particles: int = 1000,
    pseudo: int = 10,
    seed: int = 0,
    snapshots: Sequence[int] = SNAPSHOTS,
    stop_below: float | None = None,
    patience: int = 3,
    revisit: str = "same",
    overwrite: bool = False,
    progress: bool = True,
    tensorboard: bool = True,
    settings: Sequence[str] = (),
    density: Density = PAPERS_DENSITY,
    backend: str = "local",
    address: str | None = None,
    threads: int | None = None,
    gpus_per_run: float = 0.0,
    tick: Callable[[], None] | None = None,
) -> dict[str, Any]:
    """Run Experiment II into ``out`` and write its figures; returns ``experiment2.json``.

    ``stop_below`` defaults to 10 % of the largest IG seen so far. ``revisit="same"`` (the
    default) gives each candidate its own sentence, said again on a revisit, which is how we
    read the paper's "a different sentence is provided for each candidate point";
    ``"new"`` draws a new sentence at every visit. The run is not resumable
    here (the per-step figures need every step in one process); use ``spcoae explore
    --resume`` on the folder to continue the exploration itself.

    ``backend="ray"`` runs all of it as one Ray task (``num_cpus=threads`` or 1,
    ``num_gpus=gpus_per_run``; on the cluster at ``address``, else on a private local
    instance) that writes ``out`` itself (a path the task's node can write), with the progress
    bar here; it is not retried (a second try would overwrite the first). ``tick()`` is called
    after every step.
    """
    if backend != "local":
        from spcoae_torch.experiments.backends import absolute, run_one

        here = dict(
            out=absolute(out),  # the task's current folder may be another
            home=home,
            mode=mode,
            sentences=None if sentences is None else absolute(sentences),
            steps=steps,
            planner=planner,
            ig_form=ig_form,
            particles=particles,
            pseudo=pseudo,
            seed=seed,
            snapshots=tuple(snapshots),
            stop_below=stop_below,
            patience=patience,
            revisit=revisit,
            overwrite=overwrite,
            tensorboard=tensorboard,
            settings=tuple(settings),
            density=density,
        )
        return run_one(
            backend,
            functools.partial(run_experiment2, **here, progress=False),
            steps=steps,
            progress=progress,
            desc=f"Experiment II ({backend})",
            threads=threads or 1,
            address=address,
            gpus_per_run=gpus_per_run,
        )
    corpus = load_sentences(sentences)
    teacher = functools.partial(SentenceTeacher, sentences=corpus, seed=seed, revisit=revisit)
    views: dict[int, LearnedView] = {}
    paths: dict[int, np.ndarray] = {}
    pmi: dict[int, dict[str, list[list[Any]]]] = {}
    seen: list[Explorer] = []

    def on_step(explorer: Explorer, step: Step, row: dict[str, float]) -> None:
        view = learned_view(explorer)
        pmi[step.number] = {str(k): [[w, v] for w, v in words] for k, words in view.words.items()}
        if step.number in snapshots:
            views[step.number] = view
            paths[step.number] = np.asarray(explorer.state.path)
        if not seen:
            seen.append(explorer)
        if tick is not None:
            tick()

    config = configure(
        env=home,
        mode=mode,
        planner=planner,
        ig_form=ig_form,
        particles=particles,
        pseudo=pseudo,
        seed=seed,
        steps=steps,
        hyper="experiment2",
        revisits=True,
        pseudo_length="observed",
        spacing=density.spacing,
        clearance=density.clearance,
    ).replace(settings)
    summary = explore(
        out,
        config,
        overwrite=overwrite,
        teacher=teacher,
        progress=progress,
        tensorboard=tensorboard,
        on_step=on_step,
    )
    folder = RunFolder(out)
    rows = [
        {k: float(v) if v not in ("", None) else np.nan for k, v in r.items()}
        for r in csv.DictReader(open(folder.path / "steps.csv"))
    ]
    ig_max = [r["ig_max"] for r in rows]
    result = {
        **summary,
        "stop_below": stop_below if stop_below is not None else "10% of the running max",
        "patience": patience,
        "stopping_step": stopping_step(ig_max, stop_below, patience),
        "revisit": revisit,
        "vocabulary": seen[0].filter.model.component("words").vocabulary_size,
        "sentences": corpus.source,
        "snapshots": sorted(views),
    }
    fig = ig_figure(rows)
    fig.savefig(folder.path / "ig.png", dpi=110)
    plt.close(fig)
    if views:
        fig = learning_figure(seen[0], views, paths)
        fig.savefig(folder.path / "learning.png", dpi=100)
        plt.close(fig)
    folder.write_json("pmi.json", pmi)
    folder.write_json("experiment2.json", result)
    return result
