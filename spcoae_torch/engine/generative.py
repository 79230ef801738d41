"""The generative process of the model (paper, Eqs. (pi)-(x)) as a Pyro program.

Weak-limit approximation of the Dirichlet processes (Fox et al. 2011) as in the paper:

    π ~ Dir(α/L),  φ_l ~ Dir(γ/K),  W_l ~ Dir(β),  Σ_k ~ IW(V0, ν0),  μ_k ~ N(m0, Σ_k/κ0),
    C_n ~ Cat(π),  i_n ~ Cat(φ_{C_n}),  S_n ~ Mult(B, W_{C_n}),  x_n ~ N(μ_{i_n}, Σ_{i_n}).

Σ_k ~ IW(V0, ν0) is drawn as the inverse of a precision Λ_k ~ Wishart(ν0, V0⁻¹). Used to
simulate data from the prior for tests and demos.
"""

from __future__ import annotations

import warnings

import pyro
import pyro.distributions as dist
import torch
from torch import Tensor

from spcoae_torch.engine.hyperparams import Hyperparameters


def spatial_concept_program(
    num_observations: int,
    vocabulary_size: int,
    hyper: Hyperparameters | None = None,
    words_per_utterance: int = 1,
) -> dict[str, Tensor]:
    """Draw Θ and ``num_observations`` observations; returns every site's value.

    Shapes: ``pi [L]``, ``phi [L, K]``, ``W [L, G]``, ``Sigma [K, D, D]``, ``mu [K, D]``,
    ``C [N]``, ``i [N]``, ``S [N, G]`` (counts), ``x [N, D]``.
    """
    h = hyper or Hyperparameters()
    f64 = torch.float64
    m0 = torch.tensor(h.m0, dtype=f64)
    V0 = torch.tensor(h.V0, dtype=f64)
    pi = pyro.sample("pi", dist.Dirichlet(torch.full((h.L,), h.alpha / h.L, dtype=f64)))
    with pyro.plate("concepts", h.L):
        phi = pyro.sample("phi", dist.Dirichlet(torch.full((h.K,), h.gamma / h.K, dtype=f64)))
        W = pyro.sample("W", dist.Dirichlet(torch.full((vocabulary_size,), h.beta, dtype=f64)))
    with pyro.plate("position_distributions", h.K):
        precision = pyro.sample("precision", dist.Wishart(h.nu0, precision_matrix=V0))
        Sigma = torch.linalg.inv(precision)
        mu = pyro.sample("mu", dist.MultivariateNormal(m0, covariance_matrix=Sigma / h.kappa0))
    with pyro.plate("observations", num_observations):
        C = pyro.sample("C", dist.Categorical(pi))
        i = pyro.sample("i", dist.Categorical(phi[C]))
        S = pyro.sample("S", dist.Multinomial(words_per_utterance, W[C]))
        x = pyro.sample("x", dist.MultivariateNormal(mu[i], covariance_matrix=Sigma[i]))
    return {"pi": pi, "phi": phi, "W": W, "Sigma": Sigma, "mu": mu, "C": C, "i": i, "S": S, "x": x}


def simulate(
    num_observations: int,
    vocabulary_size: int,
    hyper: Hyperparameters | None = None,
    *,
    words_per_utterance: int = 1,
    seed: int = 0,
) -> dict[str, Tensor]:
    """Run :func:`spatial_concept_program` once with ``pyro.set_rng_seed(seed)``."""
    pyro.set_rng_seed(seed)
    with warnings.catch_warnings():
        # Dir(γ/K) with γ/K = 0.01 puts mass at exact zeros in float64: expected, harmless.
        warnings.filterwarnings("ignore", message="Singular sample detected")
        return spatial_concept_program(
            num_observations, vocabulary_size, hyper, words_per_utterance
        )
