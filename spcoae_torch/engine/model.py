"""The spatial concept model: the prior over (C, i) composed with pluggable components.

The engine never names a modality: it asks every component for its log predictive under every
slot, adds a component attached to ``C`` along the concept axis and one attached to ``i`` along
the position axis, and adds the prior over (C, i). That sum is the log of the terms of Eq. (qn):

    log q̃(l, k) = log p(C=l, i=k | counts) + Σ_{c on C} log p(x^c | l) + Σ_{c on i} log p(x^c | k).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Literal

import torch
from torch import Tensor

from spcoae_torch.engine.concept_prior import ConceptPrior
from spcoae_torch.engine.particles import Lineages, ParticleState, stats_rows
from spcoae_torch.models.base import Component, Stats
from spcoae_torch.rng import finite_or_zero, inverse_cdf, inverse_cdf_remainder, shifted_exp

Encoded = dict[str, Tensor]


class SpatialConceptModel:
    """Components (modalities) on C and on i, and the weak-limit prior over (C, i)."""

    def __init__(self, components: Sequence[Component], prior: ConceptPrior) -> None:
        names = [c.name for c in components]
        if len(set(names)) != len(names):
            raise ValueError(f"component names must be unique, got {names}")
        if not components:
            raise ValueError("a model needs at least one component")
        self.components = list(components)
        self.prior = prior

    @property
    def L(self) -> int:
        return self.prior.L

    @property
    def K(self) -> int:
        return self.prior.K

    def component(self, name: str) -> Component:
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(f"no component named {name!r}; the model has {self.names}")

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.components]

    def num_slots(self, component: Component) -> int:
        return self.L if component.attach == "C" else self.K

    # -- state ---------------------------------------------------------------------------------
    def init_state(
        self, num_particles: int, *, device: torch.device, dtype: torch.dtype
    ) -> ParticleState:
        R = num_particles
        return ParticleState(
            n_ci=torch.zeros(R, self.L, self.K, device=device, dtype=dtype),
            stats={
                c.name: c.init_stats(R, self.num_slots(c), device=device, dtype=dtype)
                for c in self.components
            },
            log_weights=torch.zeros(R, device=device, dtype=dtype),
            log_evidence=torch.zeros((), device=device, dtype=dtype),
        )

    # -- observations --------------------------------------------------------------------------
    def validate(self, observation: Mapping[str, Any]) -> None:
        """Raise ``ValueError`` naming what is wrong with ``observation``; change nothing."""
        if not isinstance(observation, Mapping):
            raise ValueError(f"an observation maps modality names to values, got {observation!r}")
        unknown = sorted(set(observation) - set(self.names))
        if unknown:
            raise ValueError(
                f"observation has modalities the model lacks: {unknown}; the model has {self.names}"
            )
        for c in self.components:
            if c.name in observation:
                c.validate(observation[c.name])

    def encode(
        self, observation: Mapping[str, Any], *, device: torch.device, dtype: torch.dtype
    ) -> Encoded:
        """Validate every modality first, then encode each (which may grow a vocabulary)."""
        self.validate(observation)
        return {
            c.name: c.encode(observation[c.name], device=device, dtype=dtype)
            for c in self.components
            if c.name in observation
        }

    # -- the terms of Eq. (qn) -----------------------------------------------------------------
    def side_log_predictives(
        self, stats: Mapping[str, Stats], encoded: Encoded
    ) -> tuple[Tensor | None, Tensor | None]:
        """The log predictives of the observed components summed per side: ``(on_C [*B, R, L],
        on_i [*B, R, K])``, ``None`` for a side with no observed component (a modality missing
        from ``encoded`` is unobserved and contributes nothing)."""
        sums: dict[str, Tensor] = {}
        for c in self.components:
            if c.name in encoded:
                lp = c.log_predictive(stats[c.name], encoded[c.name])
                sums[c.attach] = lp if c.attach not in sums else sums[c.attach] + lp
        return sums.get("C"), sums.get("i")

    def log_joint(self, n_ci: Tensor, stats: Mapping[str, Stats], encoded: Encoded) -> Tensor:
        """``log q̃(l, k)`` of Eq. (qn): encoded values ``[*B, R|1, *event]`` -> ``[*B, R, L, K]``:
        the prior plus :meth:`side_log_predictives` (on ``i``, then on ``C``)."""
        on_c, on_i = self.side_log_predictives(stats, encoded)
        total = self.prior.log_prob(n_ci)
        if on_i is not None:
            total = total + on_i.unsqueeze(-2)
        if on_c is not None:
            total = total + on_c.unsqueeze(-1)
        return total

    def sample_assignment(
        self,
        n_ci: Tensor,
        stats: Mapping[str, Stats],
        encoded: Encoded,
        generator: torch.Generator,
        *,
        lineages: Lineages | None = None,
    ) -> tuple[Tensor, Tensor, Tensor]:
        """Draw ``(C_n, i_n) ~ q_n(l, k) ∝ q̃(l, k)`` (Eq. qn) and return it with the log of
        the normaliser ``log Σ_{l,k} q̃(l, k)`` (Eq. weight_sum_ci): three ``[*B, R]`` tensors.

        Without the ``[*B, R, L, K]`` table of :meth:`log_joint`: with ``u_l`` (``v_k``) the
        summed log predictives of the components on ``C`` (on ``i``),

            Σ_k q̃(l, k) = e^{u_l} Σ_k p(C_n = l, i_n = k | counts) e^{v_k}

        (:meth:`ConceptPrior.log_concept_mass`). One uniform per particle (the same
        ``[*B, R, 1]`` draw as :func:`~spcoae_torch.rng.categorical` of the flattened table)
        picks the concept by the inverse CDF over ``l`` and, with what is left of it inside
        that concept (:func:`~spcoae_torch.rng.inverse_cdf_remainder`), the position by the
        inverse CDF over ``k`` of ``p(i_n = k | l, counts) e^{v_k}``: the (l, k) of the inverse
        CDF of the table in (l, k) order, up to rounding at the bin edges.

        ``lineages`` (the filter's, ``*B`` empty): the predictives, the concept masses and
        their CDF are computed once per lineage ``[U, ..]`` and read by each of its particles,
        the same floats as computing them per particle (copies hold the same statistics).
        """
        if lineages is not None and lineages.num_lineages == n_ci.shape[0]:
            lineages = None  # no copies: nothing to share
        rows_ci, rows_stats = n_ci, stats
        if lineages is not None:
            if n_ci.dim() != 3:
                raise ValueError("lineages are the filter's: no batch dims before the particles")
            rows_ci = n_ci.index_select(0, lineages.first)
            rows_stats = stats_rows(stats, lineages.first)
        on_concept, on_position = self.side_log_predictives(rows_stats, encoded)
        if on_position is not None:
            peak = on_position.amax(-1, keepdim=True)
            peak = finite_or_zero(peak)
            weights = (on_position - peak).exp_()  # e^{v_k − v*}: [*B, R, K]
        else:
            peak = torch.zeros((), dtype=n_ci.dtype, device=n_ci.device)
            weights = torch.ones(self.K, dtype=n_ci.dtype, device=n_ci.device)
        log_rows = self.prior.log_concept_mass(rows_ci, weights)  # [*B, R, L]
        if on_concept is not None:
            log_rows = log_rows + on_concept
        log_rows = log_rows + peak
        log_increment = torch.logsumexp(log_rows, -1)
        cdf = shifted_exp(log_rows).cumsum_(-1)
        if lineages is not None:
            inverse = lineages.inverse
            log_increment, cdf = log_increment[inverse], cdf.index_select(0, inverse)
            if weights.dim() > 1:
                weights = weights.index_select(0, inverse)
        uniforms = torch.rand(
            (*cdf.shape[:-1], 1), generator=generator, device=n_ci.device, dtype=n_ci.dtype
        )
        concept, rest = inverse_cdf_remainder(cdf, uniforms)
        within = self.prior.position_mass(n_ci, concept, weights)  # [*B, R, K]
        position = inverse_cdf(within.cumsum_(-1), rest).squeeze(-1)
        return concept, position, log_increment

    def map_assignment(
        self, n_ci: Tensor, stats: Mapping[str, Stats], encoded: Encoded
    ) -> tuple[Tensor, Tensor]:
        """The MAP ``(concept, position)`` of Eq. (qn), each ``[*B, R]``: the argmax of
        :meth:`log_joint` over its flattened ``[L, K]``, the first maximum in ``(l, k)`` order.

        One concept at a time: row ``l`` of the log joint is the same sum of the same floats
        as in :meth:`log_joint` (so equal maxima are equal here too), and a later row replaces
        the best only where it is strictly larger. Memory ``[*B, R, K]`` instead of
        ``[*B, R, L, K]``; 1.2x faster at A = 52, R = 1000 (one thread; the full tensor leaves the
        cache).
        """
        on_c, on_i = self.side_log_predictives(stats, encoded)
        prior = self.prior.log_prob(n_ci)  # [R, L, K]

        def row(concept: int) -> Tensor:  # log q̃(concept, ·): [*B, R, K]
            total = prior[..., concept, :]
            if on_i is not None:
                total = total + on_i
            if on_c is not None:
                total = total + on_c[..., concept, None]
            return total

        best_value, best_position = row(0).max(-1)  # the first maximum over k
        best_concept = torch.zeros_like(best_position)
        for concept in range(1, self.L):
            value, position = row(concept).max(-1)
            better = value > best_value
            best_value = torch.where(better, value, best_value)
            best_position = torch.where(better, position, best_position)
            best_concept = torch.where(better, concept, best_concept)
        return best_concept, best_position

    def assign(
        self,
        n_ci: Tensor,
        stats: Mapping[str, Stats],
        encoded: Encoded,
        concept: Tensor,
        position: Tensor,
    ) -> tuple[Tensor, dict[str, Stats]]:
        """Add an observation to concept ``concept [*B, R]`` and position ``position [*B, R]``."""
        n_ci = self.prior.add_cells(n_ci, concept, position, 1.0)
        return n_ci, self._per_component("update", stats, encoded, concept, position)

    def remove(
        self,
        n_ci: Tensor,
        stats: Mapping[str, Stats],
        encoded: Encoded,
        concept: Tensor,
        position: Tensor,
    ) -> tuple[Tensor, dict[str, Stats]]:
        """The downdate of :meth:`assign`: take an observation out of concept ``concept [*B,
        R]`` and position ``position [*B, R]`` (``t_lk -= 1`` and every observed component's
        :meth:`~spcoae_torch.models.base.Component.remove`). Afterwards :meth:`log_joint` of
        that observation is the filter's q̃ of Eq. (qn) with the observation left out."""
        n_ci = self.prior.add_cells(n_ci, concept, position, -1.0)
        return n_ci, self._per_component("remove", stats, encoded, concept, position)

    def _per_component(
        self,
        change: Literal["update", "remove"],
        stats: Mapping[str, Stats],
        encoded: Encoded,
        concept: Tensor,
        position: Tensor,
    ) -> dict[str, Stats]:
        """``stats`` after ``change`` (the component's ``update`` or ``remove``) of every
        observed component's encoded value at its slot: ``concept [*B, R]`` for a component on
        ``C``, ``position [*B, R]`` for one on ``i``."""
        new_stats = dict(stats)
        for c in self.components:
            if c.name in encoded:
                slot = concept if c.attach == "C" else position
                new_stats[c.name] = getattr(c, change)(stats[c.name], encoded[c.name], slot)
        return new_stats

    # -- parameters ----------------------------------------------------------------------------
    def posterior_means(self, state: ParticleState) -> dict[str, Tensor]:
        """Θ per particle (Appendix A.4): π, φ and every component's parameter means."""
        means = dict(self.prior.posterior_mean(state.n_ci))
        for c in self.components:
            for key, value in c.posterior_mean(state.stats[c.name]).items():
                means[f"{c.name}.{key}"] = value
        return means

    def parameter_entropy(self, n_ci: Tensor, stats: Mapping[str, Stats]) -> Tensor:
        """H[p(Θ | C, i, X)] per particle ``[.., R]``: Dirichlet and component entropies."""
        total = self.prior.entropy(n_ci)
        for c in self.components:
            total = total + c.entropy(stats[c.name]).sum(-1)
        return total

    # -- non-particle state --------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {c.name: c.state_dict() for c in self.components}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        for c in self.components:
            c.load_state_dict(state[c.name])
