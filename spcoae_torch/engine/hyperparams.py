"""The paper's hyperparameters h = {α, β, γ, m0, κ0, V0, ν0} with K, L and R.

Defaults are Experiment I's ("Experiment I: Condition"); :meth:`Hyperparameters.experiment2`
gives Experiment II's. Any field can be changed with :func:`dataclasses.replace`, e.g.
``replace(Hyperparameters.experiment2(), R=300)``.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Hyperparameters:
    """Hyperparameters of the model and the number of particles."""

    alpha: float = 1.0
    beta: float = 0.01
    gamma: float = 0.1
    m0: tuple[float, ...] = (0.0, 0.0)
    kappa0: float = 0.001
    V0: tuple[tuple[float, ...], ...] = ((1.5, 0.0), (0.0, 1.5))
    nu0: float = 4.0
    K: int = 10
    L: int = 10
    R: int = 1000

    @classmethod
    def experiment1(cls) -> Hyperparameters:
        """Experiment I: α=1, β=0.01, γ=0.1, κ0=0.001, V0=diag(1.5, 1.5), ν0=4, K=L=10."""
        return cls()

    @classmethod
    def experiment2(cls) -> Hyperparameters:
        """Experiment II: β=0.1, γ=0.01, V0=diag(1, 1), ν0=5 (others as Experiment I)."""
        return cls(beta=0.1, gamma=0.01, V0=((1.0, 0.0), (0.0, 1.0)), nu0=5.0)
