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
  for ``patience`` consecutive steps), the step at which learning stopped (the padded ARI of C
  within 0.05 of its final value from then on, :func:`learning_stopped_step`), where the rules
  of :data:`STOPPING_RULES` would have stopped, the step each area was first visited, and
  whether the bathroom and the toilet ended in different concepts (:func:`apart`), and which
  areas' position distributions have a word of the area's room-type name among their top-5
  words by PMI (:func:`named_areas`; ``areas_named`` counts them).

Optional modalities (``modalities=["embedding"]``, ``spcoae exp2 --modality embedding``): the
teacher (:class:`Speaker`) gives each modality whose source is the sentence (the embedding)
the sentence it said; ``words=False`` withholds the bag of words (the words component stays in
the model but is never observed: its predictive is 1 under every concept and its
pseudo-utterances are empty, so it changes nothing). :func:`run_seeds` runs several seeds and
writes their means and spreads (``seeds.json``) and their per-step curves (``curves.csv``,
``curves.png``); :func:`sweeps_figure` draws the curves of several such folders together.
"""

from __future__ import annotations

import csv
import functools
import json
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from spcoae_torch.envs.environment import Environment  # noqa: E402
from spcoae_torch.experiments.curves import (  # noqa: E402
    METRICS,
    curve_columns,
    curve_rows,
    curves_figure,
)
from spcoae_torch.experiments.homes import PAPERS_DENSITY, Density  # noqa: E402
from spcoae_torch.experiments.results import RunResult, read_result, write_csv  # noqa: E402
from spcoae_torch.experiments.runner import CHECKPOINT_EVERY, IMAGE_EVERY  # noqa: E402
from spcoae_torch.exploration.config import configure  # noqa: E402
from spcoae_torch.exploration.explorer import Explorer, Step  # noqa: E402
from spcoae_torch.exploration.modalities import SENTENCE, parse_modality  # noqa: E402
from spcoae_torch.exploration.monitor import LearnedView, learned_view  # noqa: E402
from spcoae_torch.exploration.run_store import RunFolder  # noqa: E402
from spcoae_torch.exploration.session import explore  # noqa: E402
from spcoae_torch.language.sentences import SentenceTeacher, load_sentences  # noqa: E402
from spcoae_torch.observation import Observation  # noqa: E402
from spcoae_torch.records.evaluation import padded_assignments  # noqa: E402
from spcoae_torch.records.figures import figure_grid  # noqa: E402

SNAPSHOTS = (5, 20, 25, 80)
#: The IG stopping rules measured against :func:`learning_stopped_step`: (fraction of the
#: running maximum, patience); the first is the default rule.
STOPPING_RULES = ((0.1, 3), (0.25, 3), (0.25, 5), (0.5, 5), (0.5, 10))
#: The room types whose concepts :func:`apart` compares (the bag of words merged them).
APART = ("bathroom", "toilet/restroom")
#: Words of a room type's name that say no room on their own (:func:`naming_words`).
GENERIC_WORDS = frozenset({"room"})
#: What :func:`run_seeds` averages over the seeds.
SEED_KEYS = (
    "ari_C_padded",
    "ari_i_padded",
    "areas_visited",
    "all_areas_step",
    "apart",
    "areas_named",
    "learning_stopped_step",
    "stopping_step",
)


class Speaker(SentenceTeacher):
    """A :class:`SentenceTeacher` whose answer also carries the sentence itself, under each
    observation key in ``sentence_keys`` (the modalities whose source is the sentence), and
    the bag of words only if ``words``.

    Args:
        env: the environment.
        sentence_keys: the observation keys that get the sentence (``("embedding",)``).
        words: whether the answer carries the bag of words (default True).
        **options: those of :class:`SentenceTeacher`.
    """

    def __init__(
        self,
        env: Environment,
        *,
        sentence_keys: Sequence[str] = (),
        words: bool = True,
        **options: Any,
    ) -> None:
        super().__init__(env, **options)
        self.sentence_keys, self.speak_words = tuple(sentence_keys), bool(words)

    def answer(self, a: int) -> Observation:
        """``position``, ``words`` (unless withheld) and the sentence under each key."""
        values = dict(super().answer(a))  # draws the sentence: it is now last_sentence
        values.update({key: self.last_sentence for key in self.sentence_keys})
        if not self.speak_words:
            del values["words"]
        return Observation(values)


def with_corpus(modalities: Sequence[str], sentences: str | Path | None) -> list[str]:
    """``modalities`` with ``corpus=<sentences>`` added to each whose source is the sentence
    and that takes a corpus but names none, so that its PCA is fitted on the corpus the
    teacher speaks from (and a resumed run's ``config.json`` names it)."""
    out = []
    for text in modalities:
        modality, options = parse_modality(text)
        if (
            sentences is not None
            and modality.source == SENTENCE
            and "corpus" in modality.options
            and "corpus" not in options
        ):
            text = f"{text}:corpus={Path(sentences).resolve()}"
        out.append(text)
    return out


def learning_stopped_step(ari: Sequence[float], tolerance: float = 0.05) -> int:
    """The first step (1-based) from which the score ``ari`` stays within ``tolerance`` of
    its final value: when learning stopped, seen from the end of the run (a rule that needs
    the ground truth and the future; the IG rules are measured against it)."""
    values = np.asarray(ari, dtype=float)
    far = np.flatnonzero(np.abs(values - values[-1]) > tolerance)
    return int(far[-1]) + 2 if far.size else 1


def areas_first_visited(explorer: Explorer) -> dict[str, int | None]:
    """Place name -> the step (1-based) the robot first observed it, None if never."""
    first: dict[str, int | None] = dict.fromkeys(explorer.env.place_names)
    for step, a in enumerate(explorer.history, 1):
        name = explorer.env.place_names[int(explorer.env.place_of[a])]
        if first[name] is None:
            first[name] = step
    return first


def apart(explorer: Explorer, places: Sequence[int]) -> float:
    """How far two places ended in different concepts: the particles' weight in which the
    most frequent concept of place ``places[0]``'s candidates differs from that of
    ``places[1]``'s (every candidate through the predictive padding: its latest observation's
    concept, or the MAP concept given its position)."""
    pf = explorer.filter
    concepts, _ = padded_assignments(
        pf.model, pf.state, explorer.given_candidates, explorer.history
    )  # [R, A]
    place_of = torch.as_tensor(explorer.env.place_of, device=concepts.device)
    first, second = (concepts[:, place_of == p].mode(-1).values for p in places)
    return float((pf.weights() * (first != second).to(pf.weights().dtype)).sum())


def naming_words(room_type: str) -> set[str]:
    """The words of a room type's own name that say which room it is (lowercase, split at
    anything but a letter, :data:`GENERIC_WORDS` left out): ``"toilet/restroom"`` -> toilet,
    restroom; ``"living_room"`` -> living."""
    return {w for w in re.split(r"[^a-z]+", room_type.lower()) if w and w not in GENERIC_WORDS}


def named_areas(explorer: Explorer, room_types: Sequence[str], top: int = 5) -> dict[str, bool]:
    """Place name -> whether the ``top`` words by PMI of its position distribution in the best
    particle (the one :func:`learned_view` draws; the distribution most of the place's
    candidates get through the predictive padding) include a word naming its room type
    (:func:`naming_words` of ``room_types[place]``). A place whose distribution has no words
    is not named."""
    view = learned_view(explorer, top)
    named = {}
    for place, name in enumerate(explorer.env.place_names):
        slots = view.positions[explorer.env.place_of == place]
        if slots.size == 0:
            continue
        words = {w for w, _ in view.words.get(int(np.bincount(slots).argmax()), [])[:top]}
        named[name] = bool(words & naming_words(room_types[place]))
    return named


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
    modalities: Sequence[str] = (),
    words: bool = True,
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
    ``"new"`` draws a new sentence at every visit. ``modalities`` are added to position + words
    (``"embedding"``: the sentence embedding, its PCA fitted on ``sentences``); ``words=False``
    withholds the bag of words (see the module). The run is not resumable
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
            modalities=tuple(modalities),
            words=words,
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
    corpus = load_sentences(sentences, fallback=sentences is None)  # named: no replacement
    modalities = with_corpus(modalities, sentences)
    keys = [m.name for m, _ in map(parse_modality, modalities) if m.source == SENTENCE]
    teachers: list[Speaker] = []

    def teacher(env: Environment) -> Speaker:
        made = Speaker(
            env, sentence_keys=keys, words=words, sentences=corpus, seed=seed, revisit=revisit
        )
        teachers.append(made)
        return made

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
        modalities=tuple(modalities),
        pseudo_length="observed",
        spacing=density.spacing,
        clearance=density.clearance,
        checkpoint_every=CHECKPOINT_EVERY,
        image_every=IMAGE_EVERY,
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
    explorer = seen[0]
    room_types = teachers[0].room_types
    pair = [room_types.index(t) for t in APART] if set(APART) <= set(room_types) else None
    first = areas_first_visited(explorer)
    named = named_areas(explorer, room_types) if words else {}
    result = {
        **summary,
        "stop_below": stop_below if stop_below is not None else "10% of the running max",
        "patience": patience,
        "stopping_step": stopping_step(ig_max, stop_below, patience),
        "learning_stopped_step": learning_stopped_step([r["ari_C_padded"] for r in rows]),
        "stopping_rules": {
            f"{fraction:g} of max, {wait} steps": stopping_step(ig_max, None, wait, fraction)
            for fraction, wait in STOPPING_RULES
        },
        "areas_first_visited": first,
        "areas_visited": sum(v is not None for v in first.values()),
        "all_areas_step": None if None in first.values() else max(first.values()),
        "apart": None if pair is None else apart(explorer, pair),
        "named_areas": named,
        "areas_named": None if not words else sum(named.values()),
        "words_heard": words,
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


def run_seeds(out: str | Path, seeds: Sequence[int], **options: Any) -> dict[str, Any]:
    """:func:`run_experiment2` once per seed, into ``out/seed-<s>``, and ``out/seeds.json``:
    every seed's result and the mean and standard deviation (over the seeds where it is
    defined) of each of :data:`SEED_KEYS`, with how many seeds define it; ``apart`` is also
    counted as the seeds where it is above 0.5. Returns what ``seeds.json`` holds. Also
    ``out/curves.csv`` and ``out/curves.png``: mean and standard deviation over the seeds, per
    step, of the ARIs and the travel (:mod:`spcoae_torch.experiments.curves`).

    A seed whose folder already holds its ``experiment2.json`` is not run again (unless
    ``overwrite``): an interrupted sweep goes on where it stopped when the same command is run
    again, and a seed cut off mid-run starts over in its folder."""
    out = Path(out)
    overwrite = bool(options.pop("overwrite", False))
    results = {}
    for s in map(int, seeds):
        done = out / f"seed-{s}" / "experiment2.json"
        if done.exists() and not overwrite:
            results[s] = json.loads(done.read_text(encoding="utf-8"))
        else:  # not run yet, or cut off: (re)started in the sweep's own folder
            results[s] = run_experiment2(
                out / f"seed-{s}", seed=s, **{**options, "overwrite": True}
            )
    summary: dict[str, Any] = {"seeds": list(results)}
    for key in SEED_KEYS:
        values = np.array([r[key] for r in results.values() if r.get(key) is not None], dtype=float)
        summary[key] = {
            "mean": float(values.mean()) if values.size else None,
            "std": float(values.std(ddof=1)) if values.size > 1 else None,
            "seeds": int(values.size),
        }
    summary["apart_seeds"] = sum(
        1 for r in results.values() if r.get("apart") is not None and r["apart"] > 0.5
    )
    summary["runs"] = {str(s): r for s, r in results.items()}
    out.mkdir(parents=True, exist_ok=True)
    RunFolder(out).write_json("seeds.json", summary)
    runs = seed_results(out, list(results))
    if runs:  # the seeds' folders are here (not on another machine's disk)
        write_csv(
            out / "curves.csv",
            curve_rows(runs[0].home, out.name, out.name, runs, list(METRICS), False),
            curve_columns(list(METRICS)),
        )
        fig = curves_figure([(out.name, runs)], seeds_title([runs]))
        fig.savefig(out / "curves.png", dpi=100)
        plt.close(fig)
    return summary


def seed_results(
    out: str | Path, seeds: Sequence[int] | None = None, label: str | None = None
) -> list[RunResult]:
    """The finished seeds of a :func:`run_seeds` folder as
    :class:`~spcoae_torch.experiments.results.RunResult` of group ``label`` (default: the
    folder's name) for :mod:`spcoae_torch.experiments.curves`: ``seeds`` in the order given
    (default: every ``seed-<s>`` folder, in seed order); a seed is finished when its folder
    holds ``experiment2.json``, as for :func:`run_seeds`."""
    out = Path(out)
    if seeds is None:
        found = [p.name.removeprefix("seed-") for p in out.glob("seed-*")]
        seeds = sorted(int(s) for s in found if s.lstrip("-").isdigit())
    done = [s for s in seeds if (out / f"seed-{s}" / "experiment2.json").exists()]
    found = (read_result(out / f"seed-{s}", None, label or out.name, s) for s in done)
    return [result for result in found if result is not None]


def sweeps_figure(
    folders: Sequence[str | Path],
    labels: Sequence[str] | None = None,
    seeds: Sequence[int] | None = None,
) -> plt.Figure:
    """The per-step curves (ARI step by step and padded of C and i, cumulative travel; mean
    ± standard deviation over the seeds) of one or more :func:`run_seeds` folders, one
    colour each (``labels``, default the folders' names)."""
    labels = list(labels) if labels is not None else [Path(f).name for f in folders]
    groups = []
    for folder, label in zip(folders, labels, strict=True):
        runs = seed_results(folder, seeds, label)
        if not runs:
            raise ValueError(f"{folder}: no finished seed (seed-<s>/experiment2.json)")
        groups.append((label, runs))
    return curves_figure(groups, seeds_title([runs for _, runs in groups]))


def seeds_title(groups: Sequence[Sequence[RunResult]]) -> str:
    """The figures' title: how many seeds each curve averages."""
    counts = sorted({len(runs) for runs in groups})
    seeds = " or ".join(map(str, counts))
    return f"Experiment II, mean ± sd over {seeds} seed{'s' if counts != [1] else ''}"
