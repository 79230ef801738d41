"""The prior over (C_n, i_n): weak-limit Dirichlet-process priors (paper, Appendix A.3).

With ``t_lk`` the number of observations assigned to concept ``l`` and position distribution
``k``, ``t_l = Σ_k t_lk`` and ``t = Σ_l t_l``:

    p(C_n = l, i_n = k | C_1:n-1, i_1:n-1) = (t_lk + γ/K) / (t_l + γ) · (t_l + α/L) / (t + α).

The posterior of π and φ_l (Eq. param) is Dir(t_l + α/L) and Dir(t_lk + γ/K).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor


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
