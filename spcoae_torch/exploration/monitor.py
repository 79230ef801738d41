"""Pictures of what was learned, and the TensorBoard log of a run.

:class:`TensorBoardMonitor` writes each row of ``steps.csv``
(:mod:`spcoae_torch.exploration.collectors`) as scalars, the IG over candidates as a histogram,
and every few steps a picture of the map and the top-5 words of each position distribution by
PMI.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import torch

from spcoae_torch.exploration.explorer import Explorer, Step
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

    def draw(
        self,
        ax: plt.Axes,
        env: Any,
        *,
        top: int = 5,
        path: np.ndarray | None = None,
        visited: np.ndarray | None = None,
        title: str = "",
    ) -> None:
        """Draw it on ``ax`` over ``env``'s map, each ellipse labelled with ``top`` words."""
        labels = {
            row: "\n".join(w for w, _ in self.words.get(k, [])[:top])
            for row, k in enumerate(self.slots)
        }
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
        )


def learned_view(explorer: Explorer, top: int = 5) -> LearnedView:
    """The best particle's concepts, position distributions and PMI words."""
    pf = explorer.filter
    best = pf.best_particle()
    concepts, _ = padded_assignments(
        pf.model, pf.state, explorer.given_candidates, explorer.history
    )
    concepts = concepts[best]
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
    return LearnedView(concepts.cpu().numpy(), slots, mu, sigma, slot_concepts, words)


def learned_figure(explorer: Explorer, title: str = "") -> plt.Figure:
    """The map with the best particle's concepts, position distributions and the path."""
    fig, ax = plt.subplots(figsize=(7, 7))
    learned_view(explorer).draw(
        ax,
        explorer.env,
        top=3,
        path=np.asarray(explorer.state.path),
        visited=explorer.state.visited,
        title=title,
    )
    fig.tight_layout()
    return fig


class TensorBoardMonitor:
    """Writes each step's metrics to TensorBoard (``torch.utils.tensorboard``).

    Tags: ``metrics/<column>`` scalars, ``ig/candidates`` histogram, ``map/learned`` image
    every ``image_every`` steps, ``words/pmi`` text, and the run's hparams at the end.
    """

    def __init__(self, log_dir: Path, image_every: int = 5, purge_step: int | None = None):
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(log_dir=str(log_dir), purge_step=purge_step)
        self.image_every = image_every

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
            self.writer.add_figure("map/learned", learned_figure(explorer, f"step {n}"), n)
            view = learned_view(explorer)
            lines = [
                f"- i={k}: " + ", ".join(f"{w} ({v:.2f})" for w, v in view.words[k])
                for k in view.slots
                if k in view.words
            ]
            if lines:
                self.writer.add_text("words/pmi", "\n".join(lines), n)
        self.writer.flush()

    def note(self, tag: str, text: str) -> None:
        """A line of text about the run (e.g. that it has no ground truth to score)."""
        self.writer.add_text(tag, text, 0)
        self.writer.flush()

    def finish(self, hparams: dict[str, Any], final: dict[str, float]) -> None:
        clean = {
            k: (v if isinstance(v, int | float | str | bool) else str(v))
            for k, v in hparams.items()
        }
        metrics = {
            f"final/{k}": float(v)
            for k, v in final.items()
            if isinstance(v, int | float) and np.isfinite(v)
        }
        self.writer.add_hparams(clean, metrics, run_name="hparams")
        self.writer.close()
