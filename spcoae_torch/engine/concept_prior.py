"""The prior over (C_n, i_n): weak-limit Dirichlet-process priors (paper, Appendix A.3).

With ``t_lk`` the number of observations assigned to concept ``l`` and position distribution
``k``, ``t_l = Σ_k t_lk`` and ``t = Σ_l t_l``:

    p(C_n = l, i_n = k | C_1:n-1, i_1:n-1) = (t_lk + γ/K) / (t_l + γ) · (t_l + α/L) / (t + α).

The posterior of π and φ_l (Eq. param) is Dir(t_l + α/L) and Dir(t_lk + γ/K). The product
of these terms over a sequence (in any order: the Dirichlet-multinomial is exchangeable) is the
collapsed prior of a whole assignment, :meth:`ConceptPrior.log_marginal`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from spcoae_torch.models.base import add_to_slot


@dataclass(frozen=True)
class ConceptPrior:
    """Weak-limit priors: π ~ Dir(α/L), φ_l ~ Dir(γ/K), with ``L`` concepts, ``K`` positions."""

    alpha: float = 1.0
    gamma: float = 0.1
    L: int = 10
    K: int = 10

    def __post_init__(self) -> None:
        if not (self.alpha > 0 and self.gamma > 0):
            raise ValueError(f"alpha and gamma must be > 0, got {self.alpha}, {self.gamma}")
        if not (self.L >= 1 and self.K >= 1):
            raise ValueError(f"L and K must be >= 1, got {self.L}, {self.K}")

    def log_prob(self, n_ci: Tensor) -> Tensor:
        """``log p(C_n = l, i_n = k | counts)``: ``n_ci [.., L, K]`` -> ``[.., L, K]``."""
        t_l = n_ci.sum(-1)
        t = t_l.sum(-1)
        log_i_given_c = (
            torch.log(n_ci + self.gamma / self.K) - torch.log(t_l + self.gamma)[..., None]
        )
        log_c = torch.log(t_l + self.alpha / self.L) - torch.log(t + self.alpha)[..., None]
        return log_i_given_c + log_c.unsqueeze(-1)

    def log_concept_mass(self, n_ci: Tensor, position_weights: Tensor) -> Tensor:
        """``log Σ_k p(C_n = l, i_n = k | counts) w_k`` per concept: ``n_ci [.., L, K]`` and
        weights ``w [.., K] >= 0`` -> ``[.., L]``.

        With :meth:`log_prob`'s terms, Σ_k (t_lk + γ/K) w_k / (t_l + γ) · (t_l + α/L) / (t + α):
        one matrix-vector product per particle instead of the ``[.., L, K]`` table.
        """
        t_l = n_ci.sum(-1)
        t = t_l.sum(-1, keepdim=True)
        mass = torch.matmul(n_ci, position_weights.unsqueeze(-1)).squeeze(-1)
        mass = mass + (self.gamma / self.K) * position_weights.sum(-1, keepdim=True)
        ratio = mass * (t_l + self.alpha / self.L) / (t_l + self.gamma)
        return ratio.log_() - (t + self.alpha).log_()

    def position_mass(self, n_ci: Tensor, concept: Tensor, position_weights: Tensor) -> Tensor:
        """``(t_lk + γ/K) w_k`` of concept ``l = concept [..]`` (long) for weights ``w [.., K]``:
        ``[.., K]``, proportional to ``p(i_n = k | C_n = l, counts) w_k``."""
        L, K = n_ci.shape[-2:]
        index = concept[..., None, None].expand(*concept.shape, 1, K)
        row = n_ci.expand(*concept.shape, L, K).gather(-2, index).squeeze(-2)
        return (row + self.gamma / self.K) * position_weights

    def log_marginal(self, n_ci: Tensor) -> Tensor:
        """``log p(C_1:N, i_1:N)`` from the counts alone: ``n_ci [.., L, K]`` -> ``[..]``.

        The product over n of :meth:`log_prob` (the terms of Eq. (qn)), in any order, is the
        Dirichlet-multinomial sequence probability of C times one of i per concept:

            log Γ(α) − log Γ(t + α) + Σ_l [log Γ(t_l + α/L) − log Γ(α/L)]
            + Σ_l [log Γ(γ) − log Γ(t_l + γ) + Σ_k (log Γ(t_lk + γ/K) − log Γ(γ/K))].
        """
        a, g = self.alpha / self.L, self.gamma / self.K
        t_l = n_ci.sum(-1)
        t = t_l.sum(-1)
        log_c = (
            math.lgamma(self.alpha)
            - torch.lgamma(t + self.alpha)
            + (torch.lgamma(t_l + a) - math.lgamma(a)).sum(-1)
        )
        log_i = (
            math.lgamma(self.gamma)
            - torch.lgamma(t_l + self.gamma)
            + (torch.lgamma(n_ci + g) - math.lgamma(g)).sum(-1)
        ).sum(-1)
        return log_c + log_i

    def cells(self, concept: Tensor, position: Tensor, dtype: torch.dtype) -> Tensor:
        """One-hot ``[.., L, K]`` of the cells ``(concept, position)`` (both ``[..]`` long):
        what an observation adds to ``n_ci`` (and what its removal takes away)."""
        flat = torch.nn.functional.one_hot(concept * self.K + position, self.L * self.K)
        return flat.to(dtype).unflatten(-1, (self.L, self.K))

    def add_cells(self, n_ci: Tensor, concept: Tensor, position: Tensor, sign: float) -> Tensor:
        """``n_ci [.., L, K] + sign ·`` :meth:`cells` ``(concept, position)`` (``[*B, R]`` long):
        ``[*B, R, L, K]``, by one scatter into a copy (the same floats)."""
        flat = add_to_slot(n_ci.flatten(-2), concept * self.K + position, sign)
        return flat.unflatten(-1, (self.L, self.K))

    def posterior_mean(self, n_ci: Tensor) -> dict[str, Tensor]:
        """``pi [.., L]`` and ``phi [.., L, K]``, the means of their Dirichlet posteriors."""
        t_l = n_ci.sum(-1)
        pi = (t_l + self.alpha / self.L) / (t_l.sum(-1, keepdim=True) + self.alpha)
        phi = (n_ci + self.gamma / self.K) / (t_l + self.gamma).unsqueeze(-1)
        return {"pi": pi, "phi": phi}

    def entropy(self, n_ci: Tensor) -> Tensor:
        """Entropy of the posterior of (π, φ_1..φ_L), summed: ``n_ci [.., L, K]`` -> ``[..]``."""
        t_l = n_ci.sum(-1)
        h_pi = torch.distributions.Dirichlet(t_l + self.alpha / self.L).entropy()
        h_phi = torch.distributions.Dirichlet(n_ci + self.gamma / self.K).entropy().sum(-1)
        return h_pi + h_phi
