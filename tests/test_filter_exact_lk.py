"""The particle filter against exact enumeration with L != K and a prior mean m0 != 0.

tests/test_filter_exact.py uses L = K and m0 = 0, where a prior written with L for K (γ/L for
γ/K) or an NIW posterior missing κ0 m0 m0ᵀ gives the same numbers as the right one. Here
(L, K) = (2, 3) and (3, 2), m0 = (0.7, -0.4), κ0 = 0.3 and a V0 with a correlation: with these
data the first mutant moves log p(X) by about 1 nat and the second by 0.6 nats (computed with
tests/reference.py), against tolerances of 0.03.

Checked: the filter's log evidence, and for every pair of observations the posterior
probability that they share a concept, P(C_n = C_m | X), and that they share a position
distribution, P(i_n = i_m | X), both against tests/reference.py's enumeration of every
(C_1:N, i_1:N). R = 50000; over 20 seeds (both schemes below, both (L, K)) the filter's log
evidence has a standard deviation of at most 0.0016 and the pair probabilities of at most
0.0041 (largest error seen 0.005 and 0.011); the tolerances, 0.03 and 0.025, are more than six
standard deviations. The same holds with resample-move rejuvenation (the last two settings:
Gibbs moves of past assignments leave the posterior invariant).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from reference import enumerate_posterior, log_evidence
from scipy.special import logsumexp

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.concept_prior import ConceptPrior
from spcoae_torch.engine.model import SpatialConceptModel
from spcoae_torch.models.bag_of_words import BagOfWords
from spcoae_torch.models.gaussian_position import GaussianPosition
from spcoae_torch.observation import Observation

VOCABULARY = ["a", "b", "c"]
#: Two near the prior mean, one far away, one between; an empty bag at the end.
XS = np.array([[0.6, -0.5], [0.9, -0.2], [3.0, 2.6], [0.4, -0.7]])
WORDS = [["a"], ["a", "b"], ["b"], []]
H = dict(
    alpha=1.3,
    gamma=0.7,
    beta=0.5,
    m0=[0.7, -0.4],
    kappa0=0.3,
    V0=[[1.0, 0.2], [0.2, 0.8]],
    nu0=4.5,
)
PAIRS = list(itertools.combinations(range(len(XS)), 2))
R = 50000


def build(L: int, K: int) -> SpatialConceptModel:
    return SpatialConceptModel(
        [
            GaussianPosition(m0=H["m0"], kappa0=H["kappa0"], V0=H["V0"], nu0=H["nu0"]),
            BagOfWords(H["beta"], vocabulary=VOCABULARY, predictive="polya"),
        ],
        ConceptPrior(alpha=H["alpha"], gamma=H["gamma"], L=L, K=K),
    )


def exact(L: int, K: int) -> tuple[float, np.ndarray, np.ndarray]:
    """log p(X) and, per pair of observations, P(C_n = C_m | X) and P(i_n = i_m | X)."""
    bags = np.array([[w.count(v) for v in VOCABULARY] for w in WORDS], dtype=float)
    assignments, log_joints = enumerate_posterior(XS, bags, L=L, K=K, **H)
    posterior = np.exp(log_joints - logsumexp(log_joints))
    concepts = np.array([c for c, _ in assignments])
    positions = np.array([i for _, i in assignments])
    same_c = np.array([posterior[concepts[:, n] == concepts[:, m]].sum() for n, m in PAIRS])
    same_i = np.array([posterior[positions[:, n] == positions[:, m]].sum() for n, m in PAIRS])
    return log_evidence(log_joints), same_c, same_i


def filtered(L: int, K: int, seed: int = 0, **kw) -> tuple[float, np.ndarray, np.ndarray]:
    pf = ParticleFilter(build(L, K), R, seed=seed, **kw)
    for x, w in zip(XS, WORDS, strict=True):
        pf.update(Observation(position=x.tolist(), words=w))
    w = pf.weights().numpy()
    concepts, positions = pf.state.concepts.numpy(), pf.state.positions.numpy()
    same_c = np.array([(w * (concepts[:, n] == concepts[:, m])).sum() for n, m in PAIRS])
    same_i = np.array([(w * (positions[:, n] == positions[:, m])).sum() for n, m in PAIRS])
    return pf.log_evidence, same_c, same_i


@pytest.mark.parametrize(("L", "K"), [(2, 3), (3, 2)])
@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"resampling": "systematic", "ess_threshold": 0.5},
        {"rejuvenate": 1, "rejuvenate_window": 4, "rejuvenate_every": 1},
        {
            "resampling": "systematic",
            "ess_threshold": 0.5,
            "rejuvenate": 2,
            "rejuvenate_window": 2,
            "rejuvenate_every": 2,
        },
        {"rejuvenate": 0, "rejuvenate_split_merge": 3, "rejuvenate_every": 1},
    ],
    ids=[
        "multinomial-every-step",
        "systematic-below-half",
        "rejuvenated-every-step",
        "systematic-below-half-rejuvenated",
        "split-merge-every-step",
    ],
)
def test_filter_matches_enumeration_with_L_not_K_and_m0_not_zero(L, K, kw):
    log_z, same_c, same_i = exact(L, K)
    f_log_z, f_same_c, f_same_i = filtered(L, K, **kw)
    assert f_log_z == pytest.approx(log_z, abs=0.03)
    np.testing.assert_allclose(f_same_c, same_c, atol=0.025)
    np.testing.assert_allclose(f_same_i, same_i, atol=0.025)


def test_the_data_tell_the_pairs_apart():
    """The pair probabilities are neither 0 nor 1 everywhere (else they would test little),
    and L and K matter: (2, 3) and (3, 2) give different evidences."""
    log_z23, same_c, same_i = exact(2, 3)
    log_z32, _, _ = exact(3, 2)
    assert ((same_c > 0.05) & (same_c < 0.95)).sum() >= 3
    assert ((same_i > 0.05) & (same_i < 0.95)).sum() >= 3
    assert abs(log_z23 - log_z32) > 0.1
