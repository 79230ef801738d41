"""The distinct particles of a state: what the information planners compute once each.

After resampling most of the ``R`` particles are copies (the paper resamples every step: at
R = 1000 the final states of Experiment I's runs, trial 0, hold 14 to 386 distinct states), and
particles that differ only by the labels of their concepts and position distributions predict
the same observation at every position (the weak-limit priors are symmetric in the labels, a
component's empty slots are all alike). A planner that reads the particles only through their
weighted predictives may compute each distinct particle once:

- a sum over the particles of a per-particle term weighted by ``ω_r`` (every exact utility,
  Eq. draw_Z_X_a's mixture ``Σ_r ω_r p(x_a, S | Z^r)``) is the same sum over the ``D``
  distinct ones with their weights summed;
- ``J`` independent draws from each of the ``n_g`` equal particles of a group with equal
  weights (Algorithm 2's pseudo-observations) are ``n_g J`` independent draws from one of
  them: the group keeps its count (``copies``) so that a sampler draws that many.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from spcoae_torch.engine.model import SpatialConceptModel
from spcoae_torch.engine.particles import ParticleState
from spcoae_torch.models.base import first_rows, unique_rows


@dataclass(frozen=True)
class DistinctParticles:
    """``D`` distinct particles standing for ``R``.

    Attributes:
        state: the first particle of each group, ``[D]`` in every tensor.
        weights: ``[D]`` the summed weights of each group.
        copies: ``[D]`` long, how many particles each group merges (sums to ``R``).
        inverse: ``[R]`` long, the group of each particle.
    """

    state: ParticleState
    weights: Tensor
    copies: Tensor
    inverse: Tensor

    def draw_rows(self) -> Tensor:
        """:func:`draw_rows` of :attr:`copies`."""
        return draw_rows(self.copies)


def draw_rows(copies: Tensor) -> Tensor:
    """``[R]``: each group's index repeated ``copies [D]`` times (groups in order), the rows of
    a sampler that draws per original particle."""
    return torch.arange(copies.shape[0], device=copies.device).repeat_interleave(copies)


def distinct_particles(
    model: SpatialConceptModel,
    state: ParticleState,
    weights: Tensor,
    *,
    equal_weights: bool = False,
) -> DistinctParticles:
    """The distinct particles of ``state`` up to relabelling, with weights ``[R]``.

    Two particles are the same when one is the other with its concepts and its position
    distributions relabelled: their counts ``t_lk`` and their components' distinct slots
    (``Component.unique_slots``) agree once the rows (concepts) and the columns (position
    distributions) of each are sorted by their slots' ids and counts. Slots that tie in the
    sort keep their order (two used slots with equal statistics and counts): such particles
    may stay apart, which is exact too (merging is never required, only allowed).
    ``equal_weights=True`` also keeps particles of different weights apart (what a sampler
    that draws ``copies · J`` pseudo-observations of a group needs).
    """
    copies_of = _exact_copies(state, weights, equal_weights)
    exact, exact_weights = state, weights
    if copies_of is not None:
        exact, exact_weights = state.select(copies_of[1]), weights[copies_of[1]]
    n = exact.n_ci
    ids = {c.name: c.unique_slots(exact.stats[c.name])[1] for c in model.components}
    rows = _label_order([ids[c.name] for c in model.components if c.attach == "C"], n.sum(-1))
    cols = _label_order([ids[c.name] for c in model.components if c.attach == "i"], n.sum(-2))
    L, K = n.shape[1:]
    canonical = n.gather(1, rows[:, :, None].expand(-1, -1, K))
    canonical = canonical.gather(2, cols[:, None, :].expand(-1, L, -1))
    keys = [canonical.flatten(1)]
    for c in model.components:
        order = rows if c.attach == "C" else cols
        keys.append(ids[c.name].gather(1, order).to(n.dtype))
    if equal_weights:
        keys.append(exact_weights.to(n.dtype).unsqueeze(1))
    inverse = unique_rows(torch.cat(keys, 1))[0]
    if copies_of is not None:
        inverse = inverse.index_select(0, copies_of[0])
    first = first_rows(inverse)
    D = first.shape[0]
    summed = torch.zeros(D, device=weights.device, dtype=weights.dtype)
    copies = torch.bincount(inverse, minlength=D)
    return DistinctParticles(
        state.select(first), summed.index_add_(0, inverse, weights), copies, inverse
    )


def _exact_copies(
    state: ParticleState, weights: Tensor, equal_weights: bool
) -> tuple[Tensor, Tensor] | None:
    """``(copy_of [R], first [E])``: the groups of particles equal to the bit, found among the
    state's lineages (:meth:`ParticleState.distinct_rows`), and the first particle of each;
    ``None`` when the state has no lineages, or when ``equal_weights`` and two copies have
    different weights (then every particle is compared)."""
    if state.lineages is None:
        return None
    copy_of, first = state.distinct_rows()
    if equal_weights and not torch.equal(weights, weights[first][copy_of]):
        return None
    return copy_of, first


def _label_order(ids: list[Tensor], counts: Tensor) -> Tensor:
    """``[R, S]``: each particle's slots sorted by their components' distinct-slot ids, then by
    their counts (stable: ties keep their order)."""
    order = torch.arange(counts.shape[1], device=counts.device).expand_as(counts)
    for key in reversed([*ids, counts]):  # the first key sorted last: it decides
        order = order.gather(1, torch.argsort(key.gather(1, order), dim=1, stable=True))
    return order
