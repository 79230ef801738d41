"""What the robot has learned, measured against the ground truth at every step.

- ARI (step-by-step): the observations so far, each particle's C_n (or i_n) against the place
  of the candidate where it was heard, weighted over particles.
- ARI (predictive padding): every candidate. A candidate already observed keeps the assignment
  of its latest observation; an unobserved one gets, under each particle, the MAP (C, i) of the
  posterior predictive given its position alone, p(C=l, i=k | x_a, Z^r) ∝ p(C=l, i=k | Z^r)
  p(x_a | k, Z^r), the terms of Eq. (qn) without the words (Θ integrated out, as everywhere in
  the filter).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch
from torch import Tensor

from spcoae_torch.engine.model import SpatialConceptModel
from spcoae_torch.engine.particles import ParticleState
from spcoae_torch.records.metrics import weighted_ari


def predictive_assignments(
    model: SpatialConceptModel,
    state: ParticleState,
    given: Mapping[str, Tensor],
    chunk: int = 32,
) -> tuple[Tensor, Tensor]:
    """MAP (C, i) of every candidate under every particle: ``given`` ``[A, *event]`` ->
    ``(concepts [R, A], positions [R, A])`` (:meth:`SpatialConceptModel.map_assignment`).

    Computed once per distinct particle: particles whose counts and statistics are equal to
    the bit (copies after resampling; not relabellings, whose MAP labels differ) have the same
    MAP. Memory: ``chunk · D · K`` values for the position alone, ``chunk · D · L · K``
    otherwise, for the ``D`` distinct particles."""
    A = next(iter(given.values())).shape[0]
    inverse, first = state.distinct_rows()
    distinct = state.select(first)
    concepts, positions = [], []
    for start in range(0, A, chunk):
        part = {name: x[start : start + chunk].unsqueeze(1) for name, x in given.items()}
        concept, position = model.map_assignment(distinct.n_ci, distinct.stats, part)  # [a, D]
        concepts.append(concept)
        positions.append(position)
    return torch.cat(concepts).T[inverse], torch.cat(positions).T[inverse]


def padded_assignments(
    model: SpatialConceptModel,
    state: ParticleState,
    given: Mapping[str, Tensor],
    observed_candidates: list[int],
) -> tuple[Tensor, Tensor]:
    """Predictive padding: ``(concepts [R, A], positions [R, A])`` of every candidate.

    A candidate already observed keeps the assignment of its latest observation
    (``observed_candidates`` is the candidate of each observation, in order); the others get
    :func:`predictive_assignments` (computed for those only).
    """
    A = next(iter(given.values())).shape[0]
    device = state.concepts.device
    latest: dict[int, int] = {a: n for n, a in enumerate(observed_candidates)}
    cand = torch.tensor(list(latest), dtype=torch.long, device=device)
    obs = torch.tensor(list(latest.values()), dtype=torch.long, device=device)
    unseen = torch.ones(A, dtype=torch.bool, device=device).index_fill_(0, cand, False)
    pad_c = torch.empty(state.num_particles, A, dtype=torch.long, device=device)
    pad_i = torch.empty_like(pad_c)
    if unseen.any():
        part = {name: x[unseen] for name, x in given.items()}
        pad_c[:, unseen], pad_i[:, unseen] = predictive_assignments(model, state, part)
    pad_c[:, cand] = state.concepts[:, obs]
    pad_i[:, cand] = state.positions[:, obs]
    return pad_c, pad_i


def learning_scores(
    model: SpatialConceptModel,
    state: ParticleState,
    weights: Tensor,
    given: Mapping[str, Tensor],
    truth: np.ndarray,
    observed_candidates: list[int],
) -> dict[str, float]:
    """Weighted ARIs of C and i, step-by-step and padded.

    Args:
        given: the candidates' given modalities ``[A, *event]``.
        truth: ``[A]`` the ground-truth place of each candidate (ideal C and ideal i).
        observed_candidates: the candidate of each observation so far, in order (``N``).
    """
    truth_t = torch.as_tensor(truth, device=weights.device)
    observed = torch.as_tensor(observed_candidates, device=weights.device, dtype=torch.long)
    pad_c, pad_i = padded_assignments(model, state, given, observed_candidates)
    return {
        "ari_C": weighted_ari(truth_t[observed], state.concepts, weights),
        "ari_i": weighted_ari(truth_t[observed], state.positions, weights),
        "ari_C_padded": weighted_ari(truth_t, pad_c, weights),
        "ari_i_padded": weighted_ari(truth_t, pad_i, weights),
    }
