"""Closed-form entropies of the parameter posteriors against scipy and Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy import stats

from spcoae_torch.engine.concept_prior import ConceptPrior
from spcoae_torch.models.bag_of_words import BagOfWords
from spcoae_torch.models.gaussian_position import GaussianPosition

F64 = torch.float64


def test_niw_entropy_matches_monte_carlo():
    c = GaussianPosition(m0=[0.5, -1.0], kappa0=2.0, V0=[[1.5, 0.2], [0.2, 0.8]], nu0=6.0)
    stats_ = c.init_stats(1, 1, device=torch.device("cpu"), dtype=F64)
    for p in ([0.0, 0.0], [1.0, -0.5], [0.3, 0.7]):
        stats_ = c.update(stats_, torch.tensor([p], dtype=F64), torch.zeros(1, dtype=torch.long))
    m, kappa, V, nu = (t[0, 0].numpy() for t in c.niw_posterior(stats_))
    rng = np.random.default_rng(0)
    iw = stats.invwishart(df=float(nu), scale=V)
    sigmas = iw.rvs(size=5000, random_state=rng)
    mus = np.stack([rng.multivariate_normal(m, s / kappa) for s in sigmas])
    log_p = iw.logpdf(np.moveaxis(sigmas, 0, -1)) + np.array(
        [
            stats.multivariate_normal(m, s / kappa).logpdf(mu)
            for mu, s in zip(mus, sigmas, strict=True)
        ]
    )
    estimate, se = -log_p.mean(), log_p.std() / np.sqrt(len(log_p))
    assert float(c.entropy(stats_)[0, 0]) == pytest.approx(estimate, abs=4 * se)


def test_dirichlet_entropies_match_scipy():
    words = BagOfWords(0.3, vocabulary=["a", "b", "c"])
    counts = torch.tensor([[[2.0, 0.0, 1.0]]], dtype=F64)
    got = float(words.entropy({"counts": counts})[0, 0])
    assert got == pytest.approx(stats.dirichlet([2.3, 0.3, 1.3]).entropy(), rel=1e-10)
    prior = ConceptPrior(alpha=1.0, gamma=0.5, L=2, K=3)
    n_ci = torch.tensor([[[1.0, 0.0, 2.0], [0.0, 0.0, 0.0]]], dtype=F64)
    expected = (
        stats.dirichlet([3.5, 0.5]).entropy()
        + stats.dirichlet([1 + 0.5 / 3, 0.5 / 3, 2 + 0.5 / 3]).entropy()
        + stats.dirichlet([0.5 / 3] * 3).entropy()
    )
    assert float(prior.entropy(n_ci)[0]) == pytest.approx(expected, rel=1e-10)


def test_word_entropy_before_any_word_is_zero():
    words = BagOfWords(0.3)
    empty = words.init_stats(4, 3, device=torch.device("cpu"), dtype=F64)
    h = words.entropy(empty)
    assert h.shape == (4, 3) and torch.equal(h, torch.zeros(4, 3, dtype=F64))
