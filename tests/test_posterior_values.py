"""Θ by value (Appendix A.4) and the prior over (C, i), against numpy from the counts.

``ParticleFilter.posterior_means()`` gives per particle π, φ, W_l, μ_k and Σ_k. Here every one
is recomputed in numpy from that particle's own assignment history (``state.concepts`` and
``state.positions``) and the raw observations, with the textbook formulas written out:

- π_l = (t_l + α/L) / (t + α), φ_lk = (t_lk + γ/K) / (t_l + γ) (means of Dir(t_l + α/L) and
  Dir(t_lk + γ/K), Eq. param);
- W_lg = (t_lg + β) / (Σ_g' t_lg' + G β) (the mean of Dir(t_l + β));
- μ_k = m_k = (κ0 m0 + Σ x) / (κ0 + t_k) and Σ_k = V_k / (ν_k − D − 1), the inverse-Wishart
  mean, with V_k in its scatter form V0 + Σ (x − x̄)(x − x̄)ᵀ + κ0 t_k/(κ0 + t_k) (x̄ − m0)(x̄ − m0)ᵀ
  (Murphy 2012, Eq. 4.214), not the raw-moment form the package uses.

L = 3 and K = 4 differ, m0 is not 0 and V0 has a correlation, so α/L, γ/K, κ0 m0 m0ᵀ and a
transposed V0 all show. The weak-limit prior ``ConceptPrior.log_prob`` is checked the same way.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.concept_prior import ConceptPrior
from spcoae_torch.engine.model import SpatialConceptModel
from spcoae_torch.models.bag_of_words import BagOfWords
from spcoae_torch.models.gaussian_position import GaussianPosition

ALPHA, GAMMA, BETA = 1.7, 0.6, 0.3
L, K = 3, 4
M0 = np.array([0.7, -0.4])
KAPPA0, NU0 = 0.3, 4.5
V0 = np.array([[1.0, 0.3], [0.3, 0.7]])
OBSERVATIONS = [
    {"position": [0.1, 0.2], "words": ["kitchen"]},
    {"position": [3.0, 2.5], "words": ["bedroom", "bed"]},
    {"position": [0.3, -0.1], "words": ["kitchen", "sink", "kitchen"]},
    {"position": [3.3, 2.2], "words": ["bedroom"]},
    {"position": [-2.0, 1.0], "words": []},
    {"position": [0.0, 0.4], "words": ["sink"]},
    {"position": [-1.8, 1.4], "words": ["toilet"]},
]


def model() -> SpatialConceptModel:
    return SpatialConceptModel(
        [
            GaussianPosition(m0=M0.tolist(), kappa0=KAPPA0, V0=V0.tolist(), nu0=NU0),
            BagOfWords(BETA),  # the vocabulary grows online
        ],
        ConceptPrior(alpha=ALPHA, gamma=GAMMA, L=L, K=K),
    )


@pytest.fixture(scope="module")
def learned():
    pf = ParticleFilter(model(), 64, seed=3, resampling="systematic", ess_threshold=0.5)
    for observation in OBSERVATIONS:
        pf.update(observation)
    words = pf.model.component("words").words
    return pf, words


def numpy_means(concepts: np.ndarray, positions: np.ndarray, words: list[str]) -> dict:
    """Θ of one particle from its assignments ``concepts [N]``, ``positions [N]``."""
    xs = np.array([o["position"] for o in OBSERVATIONS], dtype=float)
    G, D = len(words), xs.shape[1]
    t_lk = np.zeros((L, K))
    t_lg = np.zeros((L, G))
    for n, (c, i) in enumerate(zip(concepts, positions, strict=True)):
        t_lk[c, i] += 1
        for word in OBSERVATIONS[n]["words"]:
            t_lg[c, words.index(word)] += 1
    t_l = t_lk.sum(1)
    pi = (t_l + ALPHA / L) / (t_l.sum() + ALPHA)
    phi = (t_lk + GAMMA / K) / (t_l[:, None] + GAMMA)
    W = (t_lg + BETA) / (t_lg.sum(1, keepdims=True) + G * BETA)
    mu, Sigma = np.zeros((K, D)), np.zeros((K, D, D))
    for k in range(K):
        x = xs[positions == k]
        t = len(x)
        kappa, nu = KAPPA0 + t, NU0 + t
        if t:
            xbar = x.mean(0)
            scatter = (x - xbar).T @ (x - xbar)
            shrink = KAPPA0 * t / kappa * np.outer(xbar - M0, xbar - M0)
            mu[k] = (KAPPA0 * M0 + x.sum(0)) / kappa
        else:
            scatter = shrink = np.zeros((D, D))
            mu[k] = M0
        Sigma[k] = (V0 + scatter + shrink) / (nu - D - 1)
    return {"pi": pi, "phi": phi, "words.W": W, "position.mu": mu, "position.Sigma": Sigma}


def test_posterior_means_of_every_particle_match_numpy(learned):
    pf, words = learned
    theta = pf.posterior_means()
    concepts, positions = pf.state.concepts.numpy(), pf.state.positions.numpy()
    assert len(set(map(tuple, np.c_[concepts, positions]))) > 1  # the particles differ
    for r in range(pf.num_particles):
        expected = numpy_means(concepts[r], positions[r], words)
        for key, value in expected.items():
            np.testing.assert_allclose(theta[key][r].numpy(), value, rtol=1e-10, err_msg=key)


def test_posterior_means_are_distributions(learned):
    pf, _ = learned
    theta = pf.posterior_means()
    np.testing.assert_allclose(theta["pi"].sum(-1).numpy(), 1.0, rtol=1e-12)
    np.testing.assert_allclose(theta["phi"].sum(-1).numpy(), 1.0, rtol=1e-12)
    np.testing.assert_allclose(theta["words.W"].sum(-1).numpy(), 1.0, rtol=1e-12)


def numpy_log_prior(t_lk: np.ndarray, alpha: float, gamma: float) -> np.ndarray:
    """log p(C = l, i = k | counts) of Appendix A.3, one (l, k) at a time."""
    Lc, Kc = t_lk.shape
    out = np.zeros((Lc, Kc))
    t_l, t = t_lk.sum(1), t_lk.sum()
    for l in range(Lc):
        for k in range(Kc):
            p_i = (t_lk[l, k] + gamma / Kc) / (t_l[l] + gamma)
            p_c = (t_l[l] + alpha / Lc) / (t + alpha)
            out[l, k] = np.log(p_i) + np.log(p_c)
    return out


@pytest.mark.parametrize(("Lc", "Kc"), [(2, 5), (5, 2), (3, 3)])
def test_concept_prior_log_prob_matches_numpy(Lc, Kc):
    rng = np.random.default_rng(Lc * 10 + Kc)
    counts = rng.integers(0, 4, size=(6, Lc, Kc)).astype(float)
    counts[0] = 0  # no data yet
    prior = ConceptPrior(alpha=ALPHA, gamma=GAMMA, L=Lc, K=Kc)
    value = prior.log_prob(torch.as_tensor(counts)).numpy()
    for r in range(len(counts)):
        np.testing.assert_allclose(value[r], numpy_log_prior(counts[r], ALPHA, GAMMA), rtol=1e-12)
        assert np.exp(value[r]).sum() == pytest.approx(1.0, abs=1e-12)


def test_concept_prior_takes_any_batch_shape():
    """``[.., L, K]``: with two batch dims (candidates x particles, as the planners may use)
    every method reduces over L and K only."""
    rng = np.random.default_rng(5)
    counts = rng.integers(0, 3, size=(2, 3, L, K)).astype(float)
    prior = ConceptPrior(alpha=ALPHA, gamma=GAMMA, L=L, K=K)
    n_ci = torch.as_tensor(counts)
    log_prob = prior.log_prob(n_ci).numpy()
    means = prior.posterior_mean(n_ci)
    entropy = prior.entropy(n_ci).numpy()
    assert entropy.shape == (2, 3)
    for a in range(2):
        for r in range(3):
            t_lk = counts[a, r]
            np.testing.assert_allclose(log_prob[a, r], numpy_log_prior(t_lk, ALPHA, GAMMA))
            t_l = t_lk.sum(1)
            pi = (t_l + ALPHA / L) / (t_l.sum() + ALPHA)
            np.testing.assert_allclose(means["pi"][a, r].numpy(), pi, rtol=1e-12)
            single = prior.entropy(torch.as_tensor(t_lk)).item()
            assert entropy[a, r] == pytest.approx(single, rel=1e-12)


@pytest.mark.parametrize("L_, K_", [(1, 1), (1, 4), (4, 1)])
def test_concept_prior_accepts_one_concept_or_one_position(L_, K_):
    prior = ConceptPrior(alpha=ALPHA, gamma=GAMMA, L=L_, K=K_)
    value = prior.log_prob(torch.zeros(L_, K_, dtype=torch.float64))
    assert torch.exp(value).sum().item() == pytest.approx(1.0)


@pytest.mark.parametrize(
    "kw",
    [
        {"alpha": 0.0},
        {"gamma": 0.0},
        {"alpha": -1.0, "gamma": 0.0},
        {"alpha": 0.0, "gamma": 1.0},
        {"alpha": 1.0, "gamma": -0.1},
    ],
)
def test_concept_prior_refuses_non_positive_concentrations(kw):
    with pytest.raises(ValueError, match="alpha and gamma must be > 0"):
        ConceptPrior(**kw)


@pytest.mark.parametrize("kw", [{"L": 0}, {"K": 0}, {"L": 0, "K": 3}, {"L": 3, "K": -1}])
def test_concept_prior_refuses_no_slots(kw):
    with pytest.raises(ValueError, match="L and K must be >= 1"):
        ConceptPrior(**kw)
