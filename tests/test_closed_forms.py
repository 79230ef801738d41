"""Component predictives against closed-form evidences (ratios of marginal likelihoods)."""

from __future__ import annotations

import numpy as np
import pyro.distributions as dist
import pytest
import torch
from reference import niw_log_marginal, polya_log_evidence

from spcoae_torch.models.bag_of_words import BagOfWords
from spcoae_torch.models.gaussian_position import GaussianPosition

F64 = torch.float64


def gaussian_stats(component, points, R=1, K=1):
    stats = component.init_stats(R, K, device=torch.device("cpu"), dtype=F64)
    for p in points:
        stats = component.update(
            stats, torch.tensor(p, dtype=F64).expand(R, -1), torch.zeros(R, dtype=torch.long)
        )
    return stats


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_student_t_is_the_ratio_of_niw_marginal_likelihoods(dim):
    rng = np.random.default_rng(dim)
    m0 = rng.normal(size=dim)
    A = rng.normal(size=(dim, dim))
    V0 = A @ A.T + dim * np.eye(dim)
    kappa0, nu0 = 0.3, dim + 1.5
    component = GaussianPosition(m0=m0, kappa0=kappa0, V0=V0, nu0=nu0)
    points = rng.normal(size=(6, dim)) * 2
    for n in range(len(points)):
        stats = gaussian_stats(component, points[:n])
        new = points[n]
        got = component.log_predictive(stats, torch.tensor(new, dtype=F64).view(1, dim))
        expected = niw_log_marginal(points[: n + 1], m0, kappa0, V0, nu0) - niw_log_marginal(
            points[:n], m0, kappa0, V0, nu0
        )
        assert float(got[0, 0]) == pytest.approx(expected, rel=1e-9, abs=1e-9)


def test_posterior_means_are_the_niw_means():
    component = GaussianPosition(m0=[0.0, 0.0], kappa0=0.001, V0=np.eye(2) * 1.5, nu0=4.0)
    points = np.array([[1.0, 2.0], [1.5, 1.0], [0.5, 2.5], [1.2, 1.8]])
    means = component.posterior_mean(gaussian_stats(component, points))
    kappa = 0.001 + 4
    m = points.sum(0) / kappa
    V = 1.5 * np.eye(2) + points.T @ points - kappa * np.outer(m, m)
    np.testing.assert_allclose(means["mu"][0, 0].numpy(), m, rtol=1e-12)
    np.testing.assert_allclose(means["Sigma"][0, 0].numpy(), V / (4.0 + 4 - 2 - 1), rtol=1e-10)


def word_stats(component, bags, R=1, L=1):
    stats = component.init_stats(R, L, device=torch.device("cpu"), dtype=F64)
    for bag in bags:
        x = component.encode(bag, device=torch.device("cpu"), dtype=F64)
        stats = component.update(stats, x.expand(R, -1), torch.zeros(R, dtype=torch.long))
    return stats


def test_polya_predictive_is_the_ratio_of_dirichlet_multinomial_evidences():
    vocab = ["a", "b", "c", "d"]
    component = BagOfWords(0.3, vocabulary=vocab, predictive="polya")
    history = [["a", "b"], ["a"], ["c", "c", "d"]]
    stats = word_stats(component, history)
    totals = np.zeros(4)
    for bag in history:
        for w in bag:
            totals[vocab.index(w)] += 1
    for new in (["a"], ["b", "b"], ["a", "c", "d"], []):
        x = component.encode(new, device=torch.device("cpu"), dtype=F64)
        got = float(component.log_predictive(stats, x.view(1, -1))[0, 0])
        after = totals + x.numpy()
        expected = polya_log_evidence(after, 0.3) - polya_log_evidence(totals, 0.3)
        assert got == pytest.approx(expected, rel=1e-10, abs=1e-12)
        # Pyro's DirichletMultinomial scores the bag; a sequence has the multinomial
        # coefficient removed.
        n = int(x.sum())
        log_coefficient = torch.lgamma(torch.tensor(n + 1.0)) - torch.lgamma(x + 1).sum()
        pyro_bag = dist.DirichletMultinomial(torch.tensor(totals) + 0.3, total_count=n)
        assert got == pytest.approx(float(pyro_bag.log_prob(x) - log_coefficient), abs=1e-7)


def test_paper_predictive_is_the_plug_in_product_and_equals_polya_for_one_word():
    vocab = ["a", "b", "c"]
    paper = BagOfWords(0.01, vocabulary=vocab, predictive="paper")
    polya = BagOfWords(0.01, vocabulary=vocab, predictive="polya")
    history = [["a"], ["a", "b"], ["b"], ["c"], ["a"]]
    t = np.array([3.0, 2.0, 1.0])
    for new in (["a"], ["b"], ["c"]):
        x = paper.encode(new, device=torch.device("cpu"), dtype=F64).view(1, -1)
        got = float(paper.log_predictive(word_stats(paper, history), x)[0, 0])
        same = float(polya.log_predictive(word_stats(polya, history), x)[0, 0])
        expected = np.log((t[vocab.index(new[0])] + 0.01) / (t.sum() + 3 * 0.01))
        assert got == pytest.approx(expected, rel=1e-12)
        assert same == pytest.approx(expected, rel=1e-12)
    x = paper.encode(["a", "a", "b"], device=torch.device("cpu"), dtype=F64).view(1, -1)
    got = float(paper.log_predictive(word_stats(paper, history), x)[0, 0])
    p = (t + 0.01) / (t.sum() + 0.03)
    assert got == pytest.approx(2 * np.log(p[0]) + np.log(p[1]), rel=1e-12)


def test_growing_vocabulary_uses_the_number_of_word_types_known_now():
    component = BagOfWords(0.5)
    stats = word_stats(component, [["kitchen"], ["kitchen"]])
    assert component.vocabulary_size == 1
    x = component.encode(["bedroom"], device=torch.device("cpu"), dtype=F64)
    assert component.vocabulary_size == 2 and x.shape == (2,)
    got = float(component.log_predictive(stats, x.view(1, -1))[0, 0])
    assert got == pytest.approx(np.log(0.5 / (2 + 2 * 0.5)))
    kitchen = component.encode(["kitchen"], device=torch.device("cpu"), dtype=F64)
    got = float(component.log_predictive(stats, kitchen.view(1, -1))[0, 0])
    assert got == pytest.approx(np.log(2.5 / 3.0))
