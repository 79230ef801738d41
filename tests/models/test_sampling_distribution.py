"""The components' ``sample`` in distribution, against scipy's predictives (seeded).

The pseudo-observations of the planners come from ``Component.sample``; a sampler with the right
mean and the wrong spread (3x the Student-t scale, say) passes a test of the mean alone. Here:

- ``GaussianPosition.sample`` against the Student-t predictive of Eq. (x_n), built from
  (m_k, κ_k, V_k, ν_k) computed in numpy from the points (scatter form) and handed to
  ``scipy.stats.multivariate_t``: the sample covariance against shape · df / (df − 2) within
  10 % (the relative standard error of a variance estimate at df = 7.5 and n = 20000 is about
  1.3 %: 10 % is over seven of them, and 3x the scale is 9x the covariance); the Mahalanobis
  statistic (x − m)ᵀ S⁻¹ (x − m) / D, which is F(D, df) under the predictive, and a 1-D
  projection, which is a univariate t, by KS tests (p > 0.001, seeded, so the outcome is fixed;
  at these sizes a 10 % error of the scale gives p < 10⁻¹⁰); and the component's own
  ``log_predictive`` of the draws against scipy's ``logpdf``.
- ``BagOfWords.sample`` against the categorical predictive W_l (one word) and, for three-word
  pseudo-utterances, the multinomial (``"paper"``) or Dirichlet-multinomial (``"polya"``)
  predictive over all bags of three words, by chi-square tests (p > 0.001).

Two particles with different statistics draw from different slots, so the gather of the right
particle and slot is checked too.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch
from scipy import stats as st

from spcoae_torch.models.bag_of_words import BagOfWords
from spcoae_torch.models.gaussian_position import GaussianPosition

CPU, F64 = torch.device("cpu"), torch.float64
M0 = np.array([0.7, -0.4])
KAPPA0, NU0 = 0.3, 4.5
V0 = np.array([[1.0, 0.3], [0.3, 0.7]])
#: Particle 0 has three points in slot 1; particle 1 two points in slot 2 (others empty).
POINTS = {(0, 1): [[1.0, 2.0], [1.4, 2.6], [0.7, 1.9]], (1, 2): [[-3.0, 0.5], [-2.2, 1.5]]}
DRAWS = 20000
P_MIN = 1e-3


def student_t(points: list[list[float]]) -> tuple[np.ndarray, np.ndarray, float]:
    """(loc, shape, df) of the predictive after ``points``, in numpy (Murphy 2012, 4.6.3.7)."""
    x = np.asarray(points, dtype=float)
    t, D = x.shape
    kappa, nu = KAPPA0 + t, NU0 + t
    xbar = x.mean(0)
    V = V0 + (x - xbar).T @ (x - xbar) + KAPPA0 * t / kappa * np.outer(xbar - M0, xbar - M0)
    loc = (KAPPA0 * M0 + x.sum(0)) / kappa
    df = nu - D + 1
    return loc, V * (kappa + 1) / (kappa * df), df


def gaussian_stats(c: GaussianPosition):
    stats = c.init_stats(2, 3, device=CPU, dtype=F64)
    for (r, k), points in POINTS.items():
        for p in points:
            slot = torch.tensor([k, k])
            x = torch.tensor([p, p], dtype=F64)  # both particles get x; keep only particle r's
            new = c.update(stats, x, slot)
            stats = {
                key: torch.where(_row(r, value), new[key], value) for key, value in stats.items()
            }
    return stats


def _row(r: int, like: torch.Tensor) -> torch.Tensor:
    mask = torch.zeros(like.shape[0], dtype=torch.bool)
    mask[r] = True
    return mask.reshape(-1, *([1] * (like.dim() - 1)))


@pytest.fixture(scope="module")
def gaussian_draws():
    c = GaussianPosition(m0=M0.tolist(), kappa0=KAPPA0, V0=V0.tolist(), nu0=NU0)
    stats = gaussian_stats(c)
    slot = torch.tensor([1, 2]).expand(DRAWS, 2)  # particle 0 slot 1, particle 1 slot 2
    g = torch.Generator().manual_seed(20)
    x = c.sample(stats, slot, g)
    assert x.shape == (DRAWS, 2, 2)
    return c, stats, x


@pytest.mark.parametrize("r", [0, 1])
def test_gaussian_samples_have_the_student_t_covariance(gaussian_draws, r):
    _, _, x = gaussian_draws
    loc, shape, df = student_t(POINTS[(r, [1, 2][r])])
    draws = x[:, r].numpy()
    cov = shape * df / (df - 2)
    np.testing.assert_allclose(np.cov(draws.T), cov, rtol=0.1, atol=0.1 * np.abs(cov).max())
    se = np.sqrt(np.diag(cov) / DRAWS)
    assert (np.abs(draws.mean(0) - loc) < 5 * se).all()


@pytest.mark.parametrize("r", [0, 1])
def test_gaussian_samples_pass_ks_tests_against_the_student_t(gaussian_draws, r):
    _, _, x = gaussian_draws
    loc, shape, df = student_t(POINTS[(r, [1, 2][r])])
    d = x[:, r].numpy() - loc
    D = d.shape[1]
    maha = np.einsum("ni,ij,nj->n", d, np.linalg.inv(shape), d) / D
    assert st.kstest(maha, st.f(D, df).cdf).pvalue > P_MIN
    u = np.array([0.6, -0.8])
    projected = d @ u / np.sqrt(u @ shape @ u)
    assert st.kstest(projected, st.t(df).cdf).pvalue > P_MIN
    reference = st.multivariate_t(loc, shape, df=df).rvs(DRAWS, random_state=5) - loc
    reference_maha = np.einsum("ni,ij,nj->n", reference, np.linalg.inv(shape), reference) / D
    assert st.ks_2samp(maha, reference_maha).pvalue > P_MIN


@pytest.mark.parametrize("r", [0, 1])
def test_gaussian_log_predictive_is_scipy_s_student_t(gaussian_draws, r):
    c, stats, x = gaussian_draws
    k = [1, 2][r]
    loc, shape, df = student_t(POINTS[(r, k)])
    points = x[:200, r]
    lp = c.log_predictive(stats, points.unsqueeze(-2))[:, r, k].numpy()  # [200]
    expected = st.multivariate_t(loc, shape, df=df).logpdf(points.numpy())
    np.testing.assert_allclose(lp, expected, rtol=1e-10)


def words_stats(c: BagOfWords):
    """Particle 0: concept 0 heard a, a, b; particle 1: concept 1 heard c, c, c, b."""
    stats = c.init_stats(2, 2, device=CPU, dtype=F64)
    for r, l, bag in [(0, 0, [2.0, 1.0, 0.0]), (1, 1, [0.0, 1.0, 3.0])]:
        x = torch.tensor([bag, bag], dtype=F64)
        new = c.update(stats, x, torch.tensor([l, l]))
        stats = {key: torch.where(_row(r, v), new[key], v) for key, v in stats.items()}
    return stats, {0: np.array([2.0, 1.0, 0.0]), 1: np.array([0.0, 1.0, 3.0])}


BETA = 0.4


@pytest.mark.parametrize("predictive", ["paper", "polya"])
def test_one_word_samples_follow_the_categorical_predictive(predictive):
    c = BagOfWords(BETA, vocabulary=["a", "b", "c"], predictive=predictive, pseudo_length=1)
    stats, counts = words_stats(c)
    g = torch.Generator().manual_seed(7)
    x = c.sample(stats, torch.tensor([0, 1]).expand(DRAWS, 2), g).numpy()  # [DRAWS, 2, G]
    assert (x.sum(-1) == 1).all()
    for r in (0, 1):
        W = (counts[r] + BETA) / (counts[r].sum() + 3 * BETA)
        observed = x[:, r].sum(0)
        assert st.chisquare(observed, DRAWS * W).pvalue > P_MIN


def bags_of(length: int, G: int) -> list[tuple[int, ...]]:
    return [b for b in itertools.product(range(length + 1), repeat=G) if sum(b) == length]


@pytest.mark.parametrize("predictive", ["paper", "polya"])
def test_three_word_samples_follow_the_bag_predictive(predictive):
    c = BagOfWords(BETA, vocabulary=["a", "b", "c"], predictive=predictive, pseudo_length=3)
    stats, counts = words_stats(c)
    g = torch.Generator().manual_seed(8)
    x = c.sample(stats, torch.tensor([0, 1]).expand(DRAWS, 2), g).numpy()
    bags = bags_of(3, 3)
    for r in (0, 1):
        a = counts[r] + BETA
        if predictive == "paper":  # three words i.i.d. from the posterior mean
            p = st.multinomial(3, a / a.sum()).pmf(bags)
        else:  # the Polya urn: Dirichlet-multinomial
            p = st.dirichlet_multinomial(a, 3).pmf(bags)
        assert p.sum() == pytest.approx(1.0)
        index = {b: i for i, b in enumerate(bags)}
        observed = np.bincount(
            [index[tuple(int(v) for v in row)] for row in x[:, r]], minlength=len(bags)
        )
        assert st.chisquare(observed, DRAWS * p).pvalue > P_MIN


def test_observed_lengths_are_drawn_from_the_utterances_heard():
    c = BagOfWords(BETA, pseudo_length="observed")
    for bag in (["a"], ["a", "b", "b"], ["c", "a", "b"], [], ["b"]):
        x = c.encode(bag, device=CPU, dtype=F64)
        c.observed(x)
    stats = c.init_stats(1, 1, device=CPU, dtype=F64)
    g = torch.Generator().manual_seed(9)
    lengths = c.sample(stats, torch.zeros(DRAWS, 1, dtype=torch.long), g).sum(-1).numpy().ravel()
    observed = np.bincount(lengths.astype(int), minlength=4)
    assert observed[2] == 0  # no utterance of two words was heard
    expected = DRAWS * np.array([1, 2, 2]) / 5  # lengths 0, 1 and 3 heard 1, 2 and 2 times
    assert st.chisquare(observed[[0, 1, 3]], expected).pvalue > P_MIN
