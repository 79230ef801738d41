"""Pictures of a concept map's answers: p(x | S) over the map for ``spcoae where``."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from spcoae_torch.concepts.concept_map import ConceptMap, Where
from spcoae_torch.records.figures import draw_density, printable


def where_figure(concept_map: ConceptMap, answer: Where) -> plt.Figure:
    """The map with p(x | S) of ``answer``'s words at every cell centre, the goal (a star)
    and the best candidates with their probabilities."""
    fig, ax = plt.subplots(figsize=(7.5, 7))
    candidates = np.array([c["position"] for c in answer.candidates]).reshape(-1, 2)
    probabilities = np.array([c["probability"] for c in answer.candidates])
    words = printable(" ".join(answer.words))
    draw_density(
        ax,
        concept_map.occupancy(),
        concept_map.density_grid(answer.words),
        goal=answer.goal,
        candidates=candidates,
        probabilities=probabilities,
        title=f"p(x | S = {words}): goal ({answer.goal[0]:.2f}, {answer.goal[1]:.2f}), "
        f"concept {answer.concept['id']} (p = {answer.concept['probability']:.2f})",
    )
    fig.tight_layout()
    return fig
