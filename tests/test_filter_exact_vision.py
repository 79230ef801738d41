"""The filter with three modalities (position + words + vision) against exact enumeration.

:func:`reference.enumerate_posterior` gives the log joint of every (C_1:N, i_1:N) for positions
and words; the vision term adds, for each concept used, the closed-form Dirichlet-multinomial
evidence of the features of its observations (:func:`reference.dirichlet_multinomial_log_evidence`,
written from the formula, not from the component). An observation without features adds
nothing. The tolerances are those of ``test_filter_exact.py`` (R = 20000): over 10 seeds the
standard deviation of log Ẑ was 0.0014 and 0.0054 in the two tests, that of the pair probability
0.0036 and 0; a prior α of 0.6 instead of 0.5 moves log Ẑ by 0.09, weighing images as two draws
instead of one by 5.
"""

from __future__ import annotations

import numpy as np
import pytest
from reference import dirichlet_multinomial_log_evidence, enumerate_posterior, niw_log_marginal
from scipy.special import logsumexp
from test_filter_exact import MULTIWORD, ONE_WORD, XS, H, bags_of, build, filter_share

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.model import SpatialConceptModel
from spcoae_torch.models.gaussian_position import GaussianPosition
from spcoae_torch.models.vision_features import VisionFeatures
from spcoae_torch.observation import Observation

#: Raw features as in the data (class probabilities x 100, rounded; 6 classes here): the first
#: two observations look alike, the next two alike, the last like the first.
RAW = np.array(
    [
        [80, 10, 0, 0, 5, 0],
        [70, 20, 0, 0, 0, 3],
        [0, 5, 60, 25, 0, 0],
        [0, 0, 75, 20, 0, 0],
        [60, 30, 0, 0, 0, 0],
    ],
    dtype=float,
)
ALPHA = 0.5


def vision_model(L, K, predictive, component):
    base = build(L, K, predictive)
    return SpatialConceptModel([*base.components, component], base.prior)


def exact_with_vision(words, features, L, K):
    """log p(X) and P(C_1 = C_2) by enumeration; ``features[n]`` is None when not observed."""
    n = len(features)
    assignments, log_joints = enumerate_posterior(XS[:n], bags_of(words[:n]), L=L, K=K, **H)
    seen = [m for m, f in enumerate(features) if f is not None]
    F = np.array([features[m] for m in seen])
    for a, (c, _) in enumerate(assignments):
        c_seen = np.array(c)[seen]
        for concept in set(c_seen.tolist()):
            counts = F[c_seen == concept].sum(0)
            log_joints[a] += dirichlet_multinomial_log_evidence(counts, ALPHA)
    same = np.array([c[0] == c[1] for c, _ in assignments])
    share = float(np.exp(logsumexp(log_joints[same]) - logsumexp(log_joints)))
    return float(logsumexp(log_joints)), share


def run(model, words, values, seed=0, R=20000):
    pf = ParticleFilter(model, R, seed=seed)
    for x, w, f in zip(XS, words, values, strict=False):
        obs = {"position": x.tolist(), "words": w}
        if f is not None:
            obs["vision"] = f
        pf.update(Observation(obs))
    return pf


def test_three_modalities_match_enumeration_with_features_rescaled_to_one():
    # The default weight: each image is rescaled to sum to 1 (one class draw's worth).
    component = VisionFeatures(6, ALPHA)  # total=1.0
    pf = run(vision_model(3, 3, "paper", component), ONE_WORD[:4], RAW[:4])
    rescaled = [f / f.sum() for f in RAW[:4]]
    log_z, share = exact_with_vision(ONE_WORD, rescaled, 3, 3)
    assert pf.log_evidence == pytest.approx(log_z, abs=0.03)
    assert filter_share(pf) == pytest.approx(share, abs=0.02)
    assert pf.posterior_means()["vision.theta"].shape == (20000, 3, 6)


def test_three_modalities_match_enumeration_with_raw_counts_and_a_missing_image():
    # Raw counts (total=None) weigh ~100 draws per image; the third observation has no image.
    component = VisionFeatures(6, ALPHA, total=None)
    features = [RAW[0], RAW[1], None, RAW[3], RAW[4]]
    pf = run(vision_model(2, 2, "polya", component), MULTIWORD, features)
    log_z, share = exact_with_vision(MULTIWORD, features, 2, 2)
    assert pf.log_evidence == pytest.approx(log_z, abs=0.03)
    assert filter_share(pf) == pytest.approx(share, abs=0.02)
    # The features decide: observations 1 and 2 share a concept with high probability.
    assert share > 0.9


def test_a_continuous_embedding_needs_no_new_component():
    # The Gaussian alternative for continuous image embeddings (a few PCA dims, say) is
    # GaussianPosition itself, of dimension D and attached to C.
    D, m0, kappa0, V0, nu0 = 3, np.zeros(3), 0.2, 0.5 * np.eye(3), 5.0
    embedding = GaussianPosition(m0, kappa0, V0, nu0, name="vision", attach="C")
    values = np.random.default_rng(2).normal(0, 1, (5, D)) + np.array(
        [[2, 0, 0]] * 2 + [[-2, 1, 0]] * 3
    )
    pf = run(vision_model(2, 2, "polya", embedding), MULTIWORD, values)
    assignments, log_joints = enumerate_posterior(XS, bags_of(MULTIWORD), L=2, K=2, **H)
    for a, (c, _) in enumerate(assignments):
        c = np.array(c)
        for concept in set(c.tolist()):
            log_joints[a] += niw_log_marginal(values[c == concept], m0, kappa0, V0, nu0)
    # Over 6 seeds log Ẑ had a standard deviation of 0.018 here (a 3-D density is sharper).
    assert pf.log_evidence == pytest.approx(float(logsumexp(log_joints)), abs=0.08)
