"""Algorithm 3 against a literal online update, and against Algorithm 2."""

from __future__ import annotations

import collections
import math

import numpy as np
import pytest
import torch
from planner_reference import (
    DTYPE,
    WORDS,
    disputed_state,
    enumerated_state,
    filtered_state,
    tiny_model,
)
from scipy.stats import spearmanr

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.planners import EntropyPlanner, InformationGain
from spcoae_torch.planners.entropy import grouped_entropy, history_groups, prior_entropy_change


def random_observations(seed: int, N: int = 8):
    rng = np.random.default_rng(seed)
    rooms = rng.uniform(-3, 3, size=(3, 2))
    observations = []
    for _ in range(N):
        room = int(rng.integers(3))
        word = WORDS[room] if rng.random() < 0.8 else WORDS[int(rng.integers(3))]
        observations.append(
            {"position": (rooms[room] + rng.normal(0, 0.6, 2)).tolist(), "words": [word]}
        )
    candidates = torch.tensor(rng.uniform(-4, 4, size=(10, 2)), dtype=DTYPE)
    return observations, candidates


def literal_entropy_after(model, state, weights, x, word):
    """Appendix B.2 by brute force: every particle, every (l, k) through ``model.assign`` and
    ``model.parameter_entropy``; the assignment entropy over (history, l, k) from a dict."""
    encoded = {"position": x.unsqueeze(0), "words": word.unsqueeze(0)}
    terms = model.log_joint(state.n_ci, state.stats, encoded).flatten(1)  # [R, L K]
    w_new = torch.softmax(weights.log() + torch.logsumexp(terms, -1), 0)
    q = torch.softmax(terms, -1)
    R, L, K = state.n_ci.shape
    theta = torch.zeros(R, L * K, dtype=DTYPE)
    for l in range(L):
        for k in range(K):
            n_ci, stats = model.assign(
                state.n_ci, state.stats, encoded, torch.full((R,), l), torch.full((R,), k)
            )
            theta[:, l * K + k] = model.parameter_entropy(n_ci, stats)
    mass = collections.defaultdict(float)
    for r in range(R):
        history = tuple(state.concepts[r].tolist()) + tuple(state.positions[r].tolist())
        for lk in range(L * K):
            mass[(history, lk)] += float(w_new[r] * q[r, lk])
    h_assign = -sum(p * math.log(p) for p in mass.values() if p > 0)
    return h_assign + float((w_new[:, None] * q * theta).sum()), w_new, q


@pytest.fixture(scope="module")
def small():
    model = tiny_model()
    observations, candidates = random_observations(0)
    pf = ParticleFilter(model, 40, seed=0, dtype=DTYPE, ess_threshold=0.5)
    for observation in observations:
        pf.update(observation)
    return model, pf.state, pf.weights(), candidates


def test_marginal_update_matches_the_literal_online_update(small):
    model, state, weights, candidates = small
    planner = EntropyPlanner(assignment="marginal")
    for a in (0, 3):
        x = candidates[a]
        words = torch.eye(3, dtype=DTYPE)
        got = planner.entropy_after(
            model, state, {"position": x[None]}, {"words": words}, weights=weights
        )
        for g in range(3):
            expected, _, _ = literal_entropy_after(model, state, weights, x, words[g])
            assert float(got[g]) == pytest.approx(expected, rel=1e-10)


def test_exclude_drops_exactly_the_entropy_of_the_new_assignment(small):
    model, state, weights, candidates = small
    x, word = candidates[1], torch.tensor([0.0, 1.0, 0.0], dtype=DTYPE)
    values = {}
    for assignment in ("marginal", "exclude"):
        values[assignment] = float(
            EntropyPlanner(assignment=assignment).entropy_after(
                model, state, {"position": x[None]}, {"words": word[None]}, weights=weights
            )
        )
    _, w_new, q = literal_entropy_after(model, state, weights, x, word)
    new_entropy = float((w_new * -torch.special.xlogy(q, q).sum(-1)).sum())
    assert values["marginal"] - values["exclude"] == pytest.approx(new_entropy, rel=1e-9)


def test_sampled_assignment_has_the_marginal_parameter_entropy_in_expectation():
    """With all histories distinct, the sampled keys are distinct too, so
    E[sample] = marginal − Σ ω' H(q): a check of the sampled (l, k) and its gathers."""
    model = tiny_model()
    observations, candidates = random_observations(1, N=2)
    state = enumerated_state(model, observations)  # 81 distinct histories
    weights = state.normalized_weights()
    x, word = candidates[2], torch.tensor([1.0, 0.0, 0.0], dtype=DTYPE)
    marginal = float(
        EntropyPlanner(assignment="marginal").entropy_after(
            model, state, {"position": x[None]}, {"words": word[None]}
        )
    )
    _, w_new, q = literal_entropy_after(model, state, weights, x, word)
    expected = marginal - float((w_new * -torch.special.xlogy(q, q).sum(-1)).sum())
    planner = EntropyPlanner(assignment="sample")
    draws = torch.cat(
        [
            planner.entropy_after(
                model,
                state,
                {"position": x[None]},
                {"words": word.expand(50, 3)},
                generator=torch.Generator().manual_seed(seed),
            )
            for seed in range(8)
        ]
    )
    se = float(draws.std()) / len(draws) ** 0.5
    assert abs(float(draws.mean()) - expected) < 3 * se + 1e-12


def test_current_entropy_and_prior_change(small):
    model, state, weights, _ = small
    h = EntropyPlanner().current_entropy(model, state, weights)
    mass = collections.defaultdict(float)  # the weights summed per distinct history
    for r in range(state.num_particles):
        history = tuple(state.concepts[r].tolist()) + tuple(state.positions[r].tolist())
        mass[history] += float(weights[r])
    assert len(mass) > 1
    h_histories = -sum(p * math.log(p) for p in mass.values())
    h_theta = float((weights * model.parameter_entropy(state.n_ci, state.stats)).sum())
    assert float(h) == pytest.approx(h_histories + h_theta, rel=1e-12)
    change = prior_entropy_change(model, state.n_ci)
    r, l, k = 3, 1, 2
    bumped = state.n_ci[r].clone()
    bumped[l, k] += 1
    direct = model.prior.entropy(bumped) - model.prior.entropy(state.n_ci[r])
    assert float(change[r, l, k]) == pytest.approx(float(direct), rel=1e-12)


def test_restricted_algorithm_3_is_algorithm_2_plus_what_the_position_reveals(small):
    """parameters=False, assignment='exclude', weighting='bayes' (exact mode):
    utility / J = IG_conditional under q + H(ω) − H(q), candidate by candidate."""
    model, state, weights, candidates = small
    planner = EntropyPlanner(
        parameters=False, assignment="exclude", weighting="bayes", mode="exact", normalise=True
    )
    utilities = planner.score(model, state, {"position": candidates}, weights=weights).utilities
    groups = history_groups(state)
    for a in range(len(candidates)):
        x = candidates[a : a + 1]
        terms = model.log_joint(state.n_ci, state.stats, {"position": x})
        q = torch.softmax(weights.log() + torch.logsumexp(terms.flatten(-2), -1), 0)
        ig = (
            InformationGain("conditional", mode="exact", normalise=True)
            .score(model, state, {"position": x}, weights=q)
            .utilities
        )
        expected = (
            ig
            + grouped_entropy(groups[None], weights[None])
            - grouped_entropy(groups[None], q[None])
        )
        assert float(utilities[a]) == pytest.approx(float(expected), rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("assignment", ["marginal", "exclude"])
def test_sampling_mode_agrees_with_exact_mode(small, assignment):
    model, state, weights, candidates = small
    cand = {"position": candidates[:4]}
    exact = (
        EntropyPlanner(assignment=assignment, mode="exact", normalise=True)
        .score(model, state, cand, weights=weights)
        .utilities
    )
    planner = EntropyPlanner(5, assignment=assignment, normalise=True)
    draws = torch.stack(
        [
            planner.score(
                model, state, cand, weights=weights, generator=torch.Generator().manual_seed(s)
            ).utilities
            for s in range(24)
        ]
    )
    z = (draws.mean(0) - exact) / (draws.std(0) / 24**0.5)
    assert (z.abs() < 3).all(), z


def test_both_algorithms_choose_the_disputed_place():
    """A toy with a clear answer: only at A do the particles disagree about the words."""
    model = tiny_model()
    state = disputed_state(model)  # "toilet" twice at B
    candidates = {"position": torch.tensor([[2.0, 0.0], [-2.0, 0.0], [0.0, 5.0]], dtype=DTYPE)}
    generator = torch.Generator().manual_seed(0)
    ig = InformationGain().score(model, state, candidates, generator=generator).utilities
    entropy = EntropyPlanner().score(model, state, candidates, generator=generator).utilities
    assert InformationGain().select(ig) == 1 == EntropyPlanner().select(entropy)
    # the disagreement is at most one bit of hypothesis (J log 2); elsewhere next to nothing
    assert 0.5 * 10 * math.log(2) < float(ig[1]) < 10 * math.log(2)
    assert float(ig[0]) < 0.1 < float(ig[2]) < float(ig[1])  # B agreed; far: the concept prior


def test_rank_correlation_of_the_two_algorithms_on_random_small_states():
    """Spearman ρ between the algorithms' utilities over 10 candidates, on 12 random states.

    Where both measure information about the particles only (Algorithm 3 without Θ and with
    the new assignment summed out, x_a fixed: ``J [I_q + H(ω) − H(q)]``; Algorithm 2's bayes
    form: ``J [I_q + KL(q || ω)]``) the rankings agree on average (ρ̄ ≈ 0.45 measured). The
    two as the paper writes them (``paper`` form, Algorithm 3 with Θ's differential entropy
    and the new assignment) do not: ρ̄ ≈ 0 (documented in docs/planners.md).
    """
    model = tiny_model()
    restricted = EntropyPlanner(
        parameters=False, assignment="exclude", weighting="bayes", mode="exact"
    )
    literal = EntropyPlanner(mode="exact", assignment="marginal")
    rho_restricted, rho_literal = [], []
    for seed in range(12):
        observations, candidates = random_observations(seed)
        state = filtered_state(model, observations, 100, seed)
        cand = {"position": candidates}
        bayes = InformationGain("bayes", mode="exact").score(model, state, cand).utilities
        paper = InformationGain("paper", mode="exact").score(model, state, cand).utilities
        rho_restricted.append(spearmanr(bayes, restricted.score(model, state, cand).utilities)[0])
        rho_literal.append(spearmanr(paper, literal.score(model, state, cand).utilities)[0])
    assert np.mean(rho_restricted) > 0.3
    assert np.mean(np.array(rho_restricted) > 0) > 0.6
    assert abs(np.mean(rho_literal)) < 0.3  # the documented disagreement


def test_number_of_pseudo_observations():
    assert EntropyPlanner(10).num_pseudo_observations(100) == 1000
    assert EntropyPlanner(10, per_candidate=64).num_pseudo_observations(100) == 64
    assert EntropyPlanner(mode="exact").num_pseudo_observations(100, support_size=10) == 10
