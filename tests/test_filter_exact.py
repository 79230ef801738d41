"""The particle filter against exact enumeration of every assignment (N <= 5, L = K <= 3).

With R = 20000 particles the SMC estimate of log p(X) has a standard deviation of about 0.005
here and the estimated probability that two observations share a concept one of about 0.004
(measured over 20 seeds); the tolerances below are 0.03 and 0.02, five standard deviations.
A wrong predictive or prior term moves either quantity by much more (e.g. dropping the
(κ+1)/κ factor of the Student-t scale moves log p(X) by > 1).

The filter with resample-move rejuvenation (``REJUVENATION``: Gibbs moves of past assignments
after every resampling, over all past observations or a window of the latest and a random
draw of older ones) must match the same enumeration: the move leaves the posterior invariant,
so the log evidence and the pair posterior are unchanged in distribution. A broken move fails
here (checked on every rejuvenated case of this file and of test_filter_exact_lk.py): without
the downdate (the moved observation counted twice) log p(X) is off by 0.29 to 1.38; with the
prior term of Eq. (qn) left out of the move's conditional by 0.06 to 0.19, and a pair
posterior by up to 0.37.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from reference import enumerate_posterior, log_evidence
from scipy.special import logsumexp

from spcoae_torch.engine import RESAMPLERS, ParticleFilter
from spcoae_torch.engine.concept_prior import ConceptPrior
from spcoae_torch.engine.model import SpatialConceptModel
from spcoae_torch.models.bag_of_words import BagOfWords
from spcoae_torch.models.gaussian_position import GaussianPosition
from spcoae_torch.observation import Observation

VOCABULARY = ["a", "b", "c"]
XS = np.array([[0.0, 0.0], [0.3, 0.1], [3.0, 3.0], [3.2, 2.9], [0.1, -0.2]])
MULTIWORD = [["a"], ["a", "a"], ["b"], ["b", "c"], []]
ONE_WORD = [["a"], ["a"], ["b"], ["c"], []]
H = dict(alpha=1.0, gamma=0.5, beta=0.5, m0=[0.0, 0.0], kappa0=0.05, V0=np.eye(2), nu0=4.0)


def bags_of(words: list[list[str]]) -> np.ndarray:
    return np.array([[w.count(v) for v in VOCABULARY] for w in words], dtype=float)


def build(L: int, K: int, predictive: str) -> SpatialConceptModel:
    return SpatialConceptModel(
        [
            GaussianPosition(m0=H["m0"], kappa0=H["kappa0"], V0=H["V0"], nu0=H["nu0"]),
            BagOfWords(H["beta"], vocabulary=VOCABULARY, predictive=predictive),
        ],
        ConceptPrior(alpha=H["alpha"], gamma=H["gamma"], L=L, K=K),
    )


#: Rejuvenation settings the exact tests run with: none (the paper's filter), two sweeps over
#: every past observation after each step, one sweep over a window of 2 (the latest and a
#: random older one) every second step, and that window with three split-merge proposals
#: (concepts, position distributions, places) after each step.
REJUVENATION = {
    "paper": {},
    "all-past": {"rejuvenate": 2, "rejuvenate_window": 5, "rejuvenate_every": 1},
    "window-2": {"rejuvenate": 1, "rejuvenate_window": 2, "rejuvenate_every": 2},
    "split-merge": {
        "rejuvenate": 1,
        "rejuvenate_window": 2,
        "rejuvenate_every": 1,
        "rejuvenate_split_merge": 3,
    },
}
rejuvenation = pytest.mark.parametrize(
    "rejuvenate", list(REJUVENATION.values()), ids=list(REJUVENATION)
)


def run_filter(model, words, n, *, resampling="multinomial", seed=0, R=20000, **kw):
    pf = ParticleFilter(model, R, resampling=resampling, seed=seed, **kw)
    for x, w in zip(XS[:n], words[:n], strict=True):
        pf.update(Observation(position=x.tolist(), words=w))
    return pf


def exact(words, n, L, K):
    assignments, log_joints = enumerate_posterior(XS[:n], bags_of(words[:n]), L=L, K=K, **H)
    same = np.array([c[0] == c[1] for c, _ in assignments])
    share = float(np.exp(logsumexp(log_joints[same]) - logsumexp(log_joints)))
    return log_evidence(log_joints), share


def filter_share(pf: ParticleFilter) -> float:
    w = pf.weights()
    same = (pf.state.concepts[:, 0] == pf.state.concepts[:, 1]).to(w.dtype)
    return float((w * same).sum())


@rejuvenation
@pytest.mark.parametrize("resampling", sorted(RESAMPLERS))
def test_log_evidence_and_pair_posterior_match_enumeration(resampling, rejuvenate):
    log_z, share = exact(MULTIWORD, 5, 2, 2)
    pf = run_filter(build(2, 2, "polya"), MULTIWORD, 5, resampling=resampling, **rejuvenate)
    assert pf.log_evidence == pytest.approx(log_z, abs=0.03)
    assert filter_share(pf) == pytest.approx(share, abs=0.02)


@rejuvenation
def test_three_concepts_three_positions_paper_predictive(rejuvenate):
    # With one word per utterance the paper's predictive is the exact one.
    log_z, share = exact(ONE_WORD, 4, 3, 3)
    pf = run_filter(build(3, 3, "paper"), ONE_WORD, 4, **rejuvenate)
    assert pf.log_evidence == pytest.approx(log_z, abs=0.03)
    assert filter_share(pf) == pytest.approx(share, abs=0.02)


@rejuvenation
def test_weights_kept_without_resampling_match_enumeration(rejuvenate):
    # Rejuvenation moves weighted particles here (no resampling before most moves).
    log_z, share = exact(MULTIWORD, 4, 3, 3)
    pf = run_filter(build(3, 3, "polya"), MULTIWORD, 4, ess_threshold=0.3, **rejuvenate)
    assert pf.log_evidence == pytest.approx(log_z, abs=0.03)
    assert filter_share(pf) == pytest.approx(share, abs=0.02)


def test_paper_predictive_differs_from_exact_for_multiword_bags():
    # The plug-in product is not the Polya predictive once a bag has several words.
    paper = run_filter(build(2, 2, "paper"), MULTIWORD, 5, R=2000)
    polya = run_filter(build(2, 2, "polya"), MULTIWORD, 5, R=2000)
    assert abs(paper.log_evidence - polya.log_evidence) > 0.1


def test_float32_matches_float64():
    log_z, _ = exact(ONE_WORD, 4, 3, 3)
    pf = run_filter(build(3, 3, "paper"), ONE_WORD, 4, dtype=torch.float32)
    assert pf.log_evidence == pytest.approx(log_z, abs=0.05)


def test_without_resampling_the_evidence_is_the_mean_of_the_weights():
    # Never resampled, the SMC estimate is exactly Ẑ = (1/R) Σ_r Π_n w_r,n.
    pf = run_filter(build(3, 3, "polya"), MULTIWORD, 5, R=500, ess_threshold=1e-9)
    expected = torch.logsumexp(pf.state.log_weights, 0) - np.log(500)
    assert pf.log_evidence == pytest.approx(float(expected), abs=1e-10)
