"""Pictures of what was learned, and the TensorBoard log of a run.

:class:`TensorBoardMonitor` writes each row of ``steps.csv``
(:mod:`spcoae_torch.exploration.collectors`) as scalars, the IG over candidates as a histogram,
and every few steps and at the last one a picture of the map and the top-5 words of each
position distribution by PMI(s; i = k) = log p(s | i = k) − log p(s) (the paper's Fig. 10). The
pictures label each position distribution with its words of positive PMI only: a word of
negative PMI is *less* likely there than anywhere on average, so it does not name the place.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import torch

from spcoae_torch.exploration.explorer import Explorer, Step
from spcoae_torch.exploration.learned import heaviest_particle
from spcoae_torch.language.pmi import top_words
from spcoae_torch.models.bag_of_words import BagOfWords
from spcoae_torch.records.evaluation import padded_assignments
from spcoae_torch.records.figures import draw_learned


@dataclass
class LearnedView:
    """The best particle's learned model, ready to draw."""

    concepts: np.ndarray  # [A] padded concept of every candidate
    slots: list[int]  # the position distributions in use
    means: np.ndarray  # [K', 2]
    covariances: np.ndarray  # [K', 2, 2]
    slot_concepts: np.ndarray  # [K'] the most associated concept of each
    words: dict[int, list[tuple[str, float]]]  # top PMI words per slot (if words are learned)
    positions: np.ndarray  # [A] padded position distribution of every candidate

    def draw(
        self,
        ax: plt.Axes,
        env: Any,
        *,
        top: int = 5,
        path: np.ndarray | None = None,
        visited: np.ndarray | None = None,
        title: str = "",
        legend: bool = False,
    ) -> None:
        """Draw it on ``ax`` over ``env``'s map, each ellipse (2σ) labelled with its ``top``
        words of positive PMI (none when no word has; see the module)."""
        labels = {
            row: "\n".join(w for w, value in self.words.get(k, [])[:top] if value > 0)
            for row, k in enumerate(self.slots)
        }
        labels = {row: text for row, text in labels.items() if text}
        draw_learned(
            ax,
            env,
            self.concepts,
            self.means,
            self.covariances,
            self.slot_concepts,
            path=path,
            labels=labels,
            visited=visited,
            title=title,
            legend=legend,
        )


def learned_view(explorer: Explorer, top: int = 5) -> LearnedView:
    """The best particle's concepts, position distributions and PMI words (the best: the
    largest posterior mass, :func:`~spcoae_torch.exploration.learned.heaviest_particle`, the
    particle ``concepts.yaml`` holds)."""
    pf = explorer.filter
    best = heaviest_particle(pf)
    concepts, positions = padded_assignments(
        pf.model, pf.state, explorer.given_candidates, explorer.history
    )
    concepts, positions = concepts[best], positions[best]
    means = pf.posterior_means()
    n_ci = pf.state.n_ci[best]
    slots = torch.nonzero(n_ci.sum(0) > 0).flatten().tolist()
    mu = means[f"{explorer.given}.mu"][best, slots].cpu().numpy()
    sigma = means[f"{explorer.given}.Sigma"][best, slots].cpu().numpy()
    slot_concepts = n_ci[:, slots].argmax(0).cpu().numpy()
    words: dict[int, list[tuple[str, float]]] = {}
    for component in pf.model.components:
        if isinstance(component, BagOfWords) and component.vocabulary_size:
            words = top_words(
                means["pi"][best],
                means["phi"][best],
                means[f"{component.name}.W"][best],
                component.words,
                slots,
                top,
            )
            break
    return LearnedView(
        concepts.cpu().numpy(), slots, mu, sigma, slot_concepts, words, positions.cpu().numpy()
    )


def learned_figure(
    explorer: Explorer, title: str = "", legend: bool = True, view: LearnedView | None = None
) -> plt.Figure:
    """The map with the best particle's concepts, position distributions (2σ ellipses
    labelled with their words of positive PMI), the path and the robot, with a legend
    (``view``: the explorer's :func:`learned_view`, if the caller has it already)."""
    fig, ax = plt.subplots(figsize=(7, 7.6 if legend else 7))
    (view or learned_view(explorer)).draw(
        ax,
        explorer.env,
        top=3,
        path=np.asarray(explorer.state.path),
        visited=explorer.state.visited,
        title=title,
        legend=legend,
    )
    fig.tight_layout()
    return fig


def pmi_text(view: LearnedView) -> str:
    """The top PMI words of each position distribution in use, one Markdown line each."""
    return "\n".join(
        f"- i={k}: " + ", ".join(f"{w} ({v:.2f})" for w, v in view.words[k])
        for k in view.slots
        if k in view.words
    )


#: Summary values that are settings of a run rather than results: TensorBoard's hparams.
SETTINGS = ("seed", "candidates")


class TensorBoardMonitor:
    """Writes each step's metrics to TensorBoard (``torch.utils.tensorboard``).

    Tags: ``metrics/<column>`` scalars, ``ig/candidates`` histogram, ``map/learned`` image
    and ``words/pmi`` text at step 1, every ``image_every`` steps and at the last step
    (:meth:`finish` with the explorer), and the run's hparams at the end (its settings, the
    seed and the number of candidates among them; the final results as metrics).
    """

    def __init__(self, log_dir: Path, image_every: int = 5, purge_step: int | None = None):
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(log_dir=str(log_dir), purge_step=purge_step)
        self.image_every = image_every
        self.pictured: int | None = None  # the last step whose picture was logged

    def record(self, explorer: Explorer, step: Step, row: dict[str, float]) -> None:
        n = step.number
        for key, value in row.items():
            if key not in ("step", "candidate") and np.isfinite(value):
                self.writer.add_scalar(f"metrics/{key}", value, n)
        d = step.decision
        if d.information_gain is not None:
            ig = d.information_gain[torch.as_tensor(d.allowed)]
            self.writer.add_histogram("ig/candidates", ig.double().cpu().numpy(), n)
        if n % self.image_every == 0 or n == 1:
            self.picture(explorer, n)
        self.writer.flush()

    def picture(self, explorer: Explorer, n: int) -> None:
        """Log the learned map (``map/learned``) and the PMI words (``words/pmi``) at step
        ``n``."""
        view = learned_view(explorer)
        self.writer.add_figure("map/learned", learned_figure(explorer, f"step {n}", view=view), n)
        text = pmi_text(view)
        if text:
            self.writer.add_text("words/pmi", text, n)
        self.pictured = n

    def note(self, tag: str, text: str) -> None:
        """A line of text about the run (e.g. that it has no ground truth to score)."""
        self.writer.add_text(tag, text, 0)
        self.writer.flush()

    def finish(
        self,
        hparams: dict[str, Any],
        final: dict[str, float],
        explorer: Explorer | None = None,
    ) -> None:
        """Log the last step's picture (given the ``explorer``, unless it was logged) and the
        hparams: ``hparams`` with the :data:`SETTINGS` found in ``final``, against the rest of
        ``final`` as ``final/<key>`` metrics; then close the log."""
        if explorer is not None and explorer.state.steps and self.pictured != explorer.state.steps:
            self.picture(explorer, explorer.state.steps)
        settings = {**hparams, **{k: final[k] for k in SETTINGS if k in final}}
        clean = {
            k: (v if isinstance(v, int | float | str | bool) else str(v))
            for k, v in settings.items()
        }
        metrics = {
            f"final/{k}": float(v)
            for k, v in final.items()
            if k not in SETTINGS and isinstance(v, int | float) and np.isfinite(v)
        }
        self.writer.add_hparams(clean, metrics, run_name="hparams")
        self.writer.close()
