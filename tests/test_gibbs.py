"""The batch posterior (collapsed Gibbs with split-merge moves) against exact enumeration.

- Its log joint p(C, i, X) equals tests/reference.py's enumeration for every assignment, in any
  order of the observations, and the filter's own chain-rule product Π_n q̃_n(C_n, i_n) for one
  particle with its assignments.
- Its marginals equal the exact posterior's on tiny problems (N = 4, (L, K) = (2, 3), (3, 2),
  (3, 3), m0 != 0, an empty bag and an observation without words): every pair's co-assignment
  probability P(C_n = C_m | X) and P(i_n = i_m | X) (the per-observation marginals up to label
  permutation) and the distribution of the number of concepts and of position distributions
  in use. Measured over 8 seeds at the sizes below, an estimate's standard deviation is at most
  0.0066 with every move and 0.011 with the split-merge moves alone; the tolerances, 0.035 and
  0.05, are more than 4.5 standard deviations.
- Each split-merge kind (concepts, position distributions, places) on its own leaves the exact
  posterior invariant: 40000 exact draws moved by it still follow it (tolerance 0.0125, five
  standard deviations), and on two observations P(same slot) is the exact one (0.02).
  Checked by breaking the ratio on purpose: leaving out the empty-slot factor E of a split or
  E' of a merge (of any kind), scaling the proposal probability q, or the merged marginal, fails
  at least one of these tests; leaving the prior out of the allocation (a change of proposal,
  not of target) passes them, as it should.
- Chains from the truth and from random labels agree on a problem of 42 observations.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch
from reference import enumerate_posterior
from scipy.special import logsumexp
from test_filter_exact_lk import VOCABULARY, XS, H, build

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.concept_prior import ConceptPrior
from spcoae_torch.engine.gibbs import (
    GibbsSampler,
    Samples,
    build_statistics,
    convergence,
    log_joint,
    split_rhat,
    truth_start,
)
from spcoae_torch.engine.model import SpatialConceptModel
from spcoae_torch.engine.observation_log import ObservationLog, encode_observations
from spcoae_torch.models.bag_of_words import BagOfWords
from spcoae_torch.models.gaussian_position import GaussianPosition
from spcoae_torch.observation import Observation
from spcoae_torch.records.metrics import batched_ari

#: The last observation has no words at all (the modality is missing, not an empty bag).
WORDS = [["a"], ["a", "b"], [], None]
N = len(XS)
PAIRS = list(itertools.combinations(range(N), 2))


def observations(words=WORDS, xs=XS):
    out = []
    for x, w in zip(xs, words, strict=True):
        out.append(
            Observation(position=x.tolist())
            if w is None
            else Observation(position=x.tolist(), words=w)
        )
    return out


def bags(words=WORDS):
    return np.array([[(w or []).count(v) for v in VOCABULARY] for w in words], dtype=float)


def exact(L, K):
    """``(assignments, probabilities)`` of every (C_1:N, i_1:N)."""
    assignments, log_joints = enumerate_posterior(XS, bags(), L=L, K=K, **H)
    return assignments, np.exp(log_joints - logsumexp(log_joints)), log_joints


def exact_summaries(L, K):
    assignments, p, _ = exact(L, K)
    same_c = [
        sum(q for q, (c, _) in zip(p, assignments, strict=True) if c[a] == c[b]) for a, b in PAIRS
    ]
    same_i = [
        sum(q for q, (_, i) in zip(p, assignments, strict=True) if i[a] == i[b]) for a, b in PAIRS
    ]
    used_c = [
        sum(q for q, (c, _) in zip(p, assignments, strict=True) if len(set(c)) == j)
        for j in range(1, N + 1)
    ]
    used_i = [
        sum(q for q, (_, i) in zip(p, assignments, strict=True) if len(set(i)) == j)
        for j in range(1, N + 1)
    ]
    return np.array(same_c), np.array(same_i), np.array(used_c), np.array(used_i)


def sampled_summaries(samples):
    co_c, co_i = samples.co_assignment("C").numpy(), samples.co_assignment("i").numpy()

    def used(z):
        flat = z.reshape(-1, z.shape[-1])
        count = (flat.unsqueeze(-1) == torch.arange(int(flat.max()) + 1)).any(1).sum(-1)
        return np.array([float((count == j).double().mean()) for j in range(1, N + 1)])

    return (
        np.array([co_c[a, b] for a, b in PAIRS]),
        np.array([co_i[a, b] for a, b in PAIRS]),
        used(samples.concepts),
        used(samples.positions),
    )


# -- the log joint -------------------------------------------------------------------------------
@pytest.mark.parametrize(("L", "K"), [(2, 3), (3, 2)])
def test_log_joint_is_the_enumerations_in_any_order(L, K):
    model = build(L, K)
    log = encode_observations(model, observations())
    assignments, _, log_joints = exact(L, K)
    concepts = torch.tensor([list(c) for c, _ in assignments])
    positions = torch.tensor([list(i) for _, i in assignments])
    for order in ([0, 1, 2, 3], [3, 1, 0, 2], [2, 3, 1, 0]):
        ours = log_joint(model, log, concepts, positions, order=order).numpy()
        np.testing.assert_allclose(ours, log_joints, rtol=0, atol=1e-10)
    n_ci, _, _ = build_statistics(model, log, concepts[:5], positions[:5])
    prior = model.prior.log_marginal(n_ci)  # the prior part, in closed form
    assert prior.shape == (5,) and torch.isfinite(prior).all()


def test_log_joint_is_the_filters_chain_rule_product():
    # One particle: at each step the filter's own terms q̃_n of Eq. (qn) under its state,
    # taken at the cell it drew; their sum is log p(C, i, X) of its assignments.
    model = build(3, 2)
    pf = ParticleFilter(model, 1, seed=4)
    chain_rule = 0.0
    for obs in observations():
        encoded = pf.encode(obs)
        terms = model.log_joint(
            pf.state.n_ci, pf.state.stats, {k: v.unsqueeze(0) for k, v in encoded.items()}
        )
        pf.update(obs)
        chain_rule += float(terms[0, pf.state.concepts[0, -1], pf.state.positions[0, -1]])
    log = encode_observations(build(3, 2), observations())
    ours = log_joint(model, log, pf.state.concepts, pf.state.positions)
    assert float(ours[0]) == pytest.approx(chain_rule, abs=1e-10)
    reverse = log_joint(model, log, pf.state.concepts, pf.state.positions, order=[3, 2, 1, 0])
    assert float(reverse[0]) == pytest.approx(chain_rule, abs=1e-10)


def test_a_predictive_that_is_not_exchangeable_is_refused():
    model = SpatialConceptModel(
        [GaussianPosition(), BagOfWords(0.5, vocabulary=VOCABULARY)], ConceptPrior(L=2, K=2)
    )  # the paper's plug-in predictive, and a bag of two words
    log = encode_observations(model, observations())
    with pytest.raises(ValueError, match="not exchangeable.*polya"):
        GibbsSampler(model, log, 2)


# -- marginals against enumeration ---------------------------------------------------------------
@pytest.mark.parametrize(("L", "K"), [(2, 3), (3, 2), (3, 3)])
def test_marginals_match_enumeration(L, K):
    model = build(L, K)
    log = encode_observations(model, observations())
    samples = GibbsSampler(model, log, 32, seed=L * 10 + K, split_merge=2).run(200, burn_in=10)
    for got, expected in zip(sampled_summaries(samples), exact_summaries(L, K), strict=True):
        np.testing.assert_allclose(got, expected, atol=0.035)


@pytest.mark.parametrize(("L", "K"), [(2, 3), (3, 2)])
def test_split_merge_moves_alone_match_enumeration(L, K):
    model = build(L, K)
    log = encode_observations(model, observations())
    sampler = GibbsSampler(model, log, 32, seed=7, split_merge=4, single_site=False)
    samples = sampler.run(200, burn_in=10)
    assert 0 < samples.accepted["C"] < 1 and 0 < samples.accepted["i"] < 1
    for got, expected in zip(sampled_summaries(samples), exact_summaries(L, K), strict=True):
        np.testing.assert_allclose(got, expected, atol=0.05)


@pytest.mark.parametrize("attach", ["C", "i"])
def test_the_empty_slot_factors_of_the_split_merge_ratio(attach):
    # Two observations, one Gaussian component, L or K = 3 slots: P(same slot) depends on
    # the factor E (empty slots to choose the new one from) of the split and E' of the merge.
    component = GaussianPosition(kappa0=0.5, V0=[[1.0, 0.0], [0.0, 1.0]], nu0=4.0, attach=attach)
    L, K = (3, 1) if attach == "C" else (1, 3)
    model = SpatialConceptModel([component], ConceptPrior(alpha=1.0, gamma=1.0, L=L, K=K))
    log = encode_observations(
        model, [Observation(position=[0.0, 0.0]), Observation(position=[0.5, 0.0])]
    )
    sampler = GibbsSampler(model, log, 256, seed=1, split_merge=2, single_site=False)
    samples = sampler.run(150, burn_in=10)
    z = samples.concepts if attach == "C" else samples.positions
    together = float((z[..., 0] == z[..., 1]).double().mean())
    zeros = torch.zeros(2, 2, dtype=torch.long)
    split = torch.tensor([[0, 0], [0, 1]])
    c, i = (split, zeros) if attach == "C" else (zeros, split)
    lj = log_joint(model, log, c, i)
    weights = torch.tensor([3.0, 6.0]) * (lj - lj.max()).exp()  # 3 labellings together, 6 apart
    assert together == pytest.approx(float(weights[0] / weights.sum()), abs=0.02)


@pytest.mark.parametrize(("L", "K"), [(2, 3), (3, 3)])
def test_place_moves_with_single_sites_match_enumeration(L, K):
    # The joint (C, i) split-merge ("Ci") beside single sites, four proposals per sweep.
    model = build(L, K)
    log = encode_observations(model, observations())
    sampler = GibbsSampler(model, log, 32, seed=5, split_merge=4, kinds=("Ci",))
    samples = sampler.run(200, burn_in=10)
    assert 0 < samples.accepted["Ci"] < 1
    for got, expected in zip(sampled_summaries(samples), exact_summaries(L, K), strict=True):
        np.testing.assert_allclose(got, expected, atol=0.035)


def test_the_empty_slot_factors_of_the_place_moves():
    # Two observations, positions on i and a flag-like word on C, L = K = 3: P(same cell)
    # depends on the factor E_L E_K of the place split and E'_L E'_K of the merge.
    model = SpatialConceptModel(
        [
            GaussianPosition(kappa0=0.5, V0=[[1.0, 0.0], [0.0, 1.0]], nu0=4.0),
            BagOfWords(1.0, vocabulary=["a"], predictive="polya"),
        ],
        ConceptPrior(alpha=1.0, gamma=1.0, L=3, K=3),
    )
    obs = [Observation(position=[0.0, 0.0], words=["a"]), Observation(position=[0.5, 0.0])]
    log = encode_observations(model, obs)
    sampler = GibbsSampler(model, log, 256, seed=1, split_merge=4, kinds=("Ci",))
    samples = sampler.run(150, burn_in=10)
    together = (samples.concepts[..., 0] == samples.concepts[..., 1]) & (
        samples.positions[..., 0] == samples.positions[..., 1]
    )
    cells = torch.tensor(list(itertools.product(range(3), range(3))))
    c = torch.stack([cells[:, 0].repeat_interleave(9), cells[:, 0].repeat(9)], 1)
    i = torch.stack([cells[:, 1].repeat_interleave(9), cells[:, 1].repeat(9)], 1)
    p = torch.softmax(log_joint(model, log, c, i), 0)
    same = (c[:, 0] == c[:, 1]) & (i[:, 0] == i[:, 1])
    assert float(together.double().mean()) == pytest.approx(float(p[same].sum()), abs=0.02)


@pytest.mark.parametrize("kind", ["C", "i", "Ci"])
@pytest.mark.parametrize(("L", "K"), [(2, 3), (3, 3)])
def test_each_split_merge_kind_leaves_the_exact_posterior_invariant(kind, L, K):
    # 40000 chains drawn from the enumerated posterior take three proposals of one kind and
    # nothing else: a wrong factor of that kind's ratio shows here undiluted by other moves.
    # Standard deviation of a probability at most 0.0025; tolerance 0.0125.
    model = build(L, K)
    log = encode_observations(model, observations())
    assignments, p, _ = exact(L, K)
    g = torch.Generator().manual_seed(11)
    index = torch.multinomial(torch.as_tensor(p), 40000, replacement=True, generator=g)
    concepts = torch.tensor([list(c) for c, _ in assignments])[index]
    positions = torch.tensor([list(i) for _, i in assignments])[index]
    sampler = GibbsSampler(model, log, 40000, seed=3, init=(concepts, positions))
    accepted = sum(int(sampler.split_merge(kind).sum()) for _ in range(3))
    assert accepted > 2000  # the move does move
    moved = Samples(sampler.log_joint[None], sampler.concepts[None], sampler.positions[None], {})
    for got, expected in zip(sampled_summaries(moved), exact_summaries(L, K), strict=True):
        np.testing.assert_allclose(got, expected, atol=0.0125)


def test_the_tracked_log_joint_is_the_recomputed_one_and_runs_are_seeded():
    model = build(3, 2)
    log = encode_observations(model, observations())
    a = GibbsSampler(model, log, 8, seed=3)
    samples = a.run(30)
    recomputed = log_joint(model, log, a.concepts, a.positions)
    torch.testing.assert_close(a.log_joint, recomputed, rtol=0, atol=1e-9)
    n_ci, stats, _ = build_statistics(model, log, a.concepts, a.positions)
    assert torch.equal(a.n_ci, n_ci)
    for name in stats:
        for key in stats[name]:
            torch.testing.assert_close(a.stats[name][key], stats[name][key], rtol=0, atol=1e-9)
    b = GibbsSampler(model, log, 8, seed=3)
    again = b.run(30)
    assert torch.equal(samples.concepts, again.concepts)
    assert torch.equal(samples.log_joint, again.log_joint)
    torch.testing.assert_close(
        samples.log_joint[-1], log_joint(model, log, samples.concepts[-1], samples.positions[-1])
    )


# -- convergence ---------------------------------------------------------------------------------
def places(num_places=6, per_place=7, seed=0):
    g = np.random.default_rng(seed)
    centres = np.stack([np.arange(num_places) % 3 * 3.0, np.arange(num_places) // 3 * 3.0], 1)
    truth = np.repeat(np.arange(num_places), per_place)
    xs = centres[truth] + g.normal(0, 0.5, (len(truth), 2))
    order = g.permutation(len(truth))
    words = [[f"place{p}"] for p in truth[order]]
    return xs[order], words, torch.as_tensor(truth[order])


def test_chains_from_the_truth_and_from_random_labels_agree():
    xs, words, truth = places()
    model = SpatialConceptModel(
        [
            GaussianPosition(kappa0=0.001, V0=[[1.5, 0.0], [0.0, 1.5]], nu0=4.0),
            BagOfWords(0.01),
        ],
        ConceptPrior(alpha=1.0, gamma=0.1, L=10, K=10),
    )
    log = encode_observations(
        model, [Observation(position=x.tolist(), words=w) for x, w in zip(xs, words, strict=True)]
    )
    sampler = GibbsSampler(model, log, 4, seed=0)
    c0, i0 = truth_start(truth, model.L, model.K)
    use = torch.tensor([True, True, False, False]).unsqueeze(-1)
    sampler.set_state(
        torch.where(use, c0, sampler.concepts), torch.where(use, i0, sampler.positions)
    )
    samples = sampler.run(40, burn_in=20)
    T = samples.concepts.shape[0]
    scores = {
        "ari_C": batched_ari(truth, samples.concepts.flatten(0, 1)).view(T, 4),
        "ari_i": batched_ari(truth, samples.positions.flatten(0, 1)).view(T, 4),
    }
    report = convergence(samples, scores, ["truth", "truth", "random", "random"])
    assert report["spread_log_joint"] < 3.0
    assert report["spread_ari_C"] < 0.05 and report["spread_ari_i"] < 0.05
    assert report["expected_ari_C"] > 0.95
    assert report["accepted"]["C"] > 0 and report["accepted"]["i"] > 0
    assert [c["start"] for c in report["chains"]] == ["truth", "truth", "random", "random"]


def test_split_rhat():
    g = torch.Generator().manual_seed(0)
    same = torch.randn(400, 4, generator=g, dtype=torch.float64)
    assert split_rhat(same) == pytest.approx(1.0, abs=0.02)
    apart = same + torch.tensor([0.0, 0.0, 5.0, 5.0], dtype=torch.float64)
    assert split_rhat(apart) > 1.5
    assert np.isnan(split_rhat(same[:3]))


def test_bad_arguments():
    model = build(2, 2)
    with pytest.raises(ValueError, match="at least one"):
        GibbsSampler(model, ObservationLog(), 2)
    log = encode_observations(model, observations())
    with pytest.raises(ValueError, match="num_chains"):
        GibbsSampler(model, log, 0)
    with pytest.raises(ValueError, match="< L"):
        GibbsSampler(model, log, 2, init=(torch.full((N,), 5), torch.zeros(N, dtype=torch.long)))
    with pytest.raises(ValueError, match="sweeps"):
        GibbsSampler(model, log, 2).run(0)
