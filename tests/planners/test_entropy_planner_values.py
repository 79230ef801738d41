"""Algorithm 3's utility by value, from a literal online update of every support value.

``test_planner_entropy.py`` checks ``entropy_after`` for one pseudo-observation; here the whole
exact-mode utility ``J (H_now − Σ_v W_v H_after(v))`` (Appendix B.2) is rebuilt in loops, for
every option that the exact mode takes:

- ``H_now``: the entropy of the weights summed per distinct history (a dict) plus, with
  ``parameters``, ``Σ_r ω_r H(Θ | Z^r)``;
- each one-word pseudo-observation ``v`` at ``x_a``: every particle's every ``(l, k)`` through
  ``model.assign`` (the incremental weight ``ω'_r ∝ ω_r p(x_a, v | Z^r)``, ``q_r(l, k)``),
  the assignment entropy over (history, l, k) (``marginal``) or over the histories alone
  (``exclude``), plus ``Σ_r ω'_r Σ_lk q_r(l, k) H(Θ | Z^r + (l, k))`` with ``parameters``;
- ``W_v = Σ_r v_r p(v | x_a, Z^r)`` with ``v = ω`` (``paper``) or ``q ∝ ω p(x_a | Z^r)``
  (``bayes``).

Also: the exact value does not depend on ``max_elements``; the sampling paths (``J`` per
particle, ``per_candidate`` from the mixture, ``bayes`` weighting) centre on it; the options'
defaults, refusals (by message) and ``repr``.
"""

from __future__ import annotations

import collections
import math

import numpy as np
import pytest
import torch
from planner_reference import (
    DTYPE,
    WORDS,
    Flag,
    enumerated_state,
    filtered_state,
    observed_lengths,
    tiny_model,
)
from test_planner_entropy import literal_entropy_after, random_observations

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.planners import EntropyPlanner
from spcoae_torch.planners.base import MAX_ELEMENTS

CANDIDATE_INDICES = [0, 7]


@pytest.fixture(scope="module")
def weighted():
    """L = K = 3, 30 particles after 6 observations, resampled only below ESS 0.3 (unequal
    weights), and two candidates."""
    model = tiny_model()
    observations, candidates = random_observations(3, N=6)
    pf = ParticleFilter(model, 30, seed=2, dtype=DTYPE, ess_threshold=0.3)
    for observation in observations:
        pf.update(observation)
    weights = pf.weights()
    assert float(weights.max() / weights.min()) > 1.5  # the weights matter
    return model, pf.state, weights, candidates[CANDIDATE_INDICES]


def histories(state) -> list[tuple[int, ...]]:
    return [
        tuple(state.concepts[r].tolist()) + tuple(state.positions[r].tolist())
        for r in range(state.num_particles)
    ]


def entropy_of(mass: dict) -> float:
    return -sum(p * math.log(p) for p in mass.values() if p > 0)


def literal_entropy_now(model, state, weights, parameters: bool) -> float:
    """``H(p(Z | X))``: the weights summed per distinct history, plus ``Σ_r ω_r H(Θ | Z^r)``."""
    now = collections.defaultdict(float)
    for history, w in zip(histories(state), weights.tolist(), strict=True):
        now[history] += w
    h_now = entropy_of(now)
    if parameters:
        h_now += float((weights * model.parameter_entropy(state.n_ci, state.stats)).sum())
    return h_now


def one_word_utterances() -> list[dict]:
    return [{"words": word[None]} for word in torch.eye(len(WORDS), dtype=DTYPE)]


def literal_utility(
    model, state, weights, x, *, assignment, parameters, weighting, support=None
) -> float:
    """``H_now − Σ_v W_v H_after(v)`` over the sampled modalities' joint values ``v``
    (``support``: encoded values ``{name: [1, *event]}``; default the one-word utterances),
    in loops."""
    R, L, K = state.n_ci.shape
    past = histories(state)
    h_now = literal_entropy_now(model, state, weights, parameters)
    position = {"position": x[None]}
    log_px = torch.logsumexp(model.log_joint(state.n_ci, state.stats, position).flatten(1), -1)
    if weighting == "bayes":
        outer = torch.softmax(weights.log() + log_px, 0)
    else:
        outer = weights
    expected_after = 0.0
    for value in support or one_word_utterances():
        encoded = {**position, **value}
        terms = model.log_joint(state.n_ci, state.stats, encoded).flatten(1)  # [R, L K]
        log_joint = torch.logsumexp(terms, -1)  # log p(x_a, v | Z^r)
        w_new = torch.softmax(weights.log() + log_joint, 0)
        q = torch.softmax(terms, -1)
        mass = collections.defaultdict(float)
        theta = 0.0
        for l in range(L):
            for k in range(K):
                lk = l * K + k
                for r in range(R):
                    key = (past[r], lk) if assignment == "marginal" else past[r]
                    mass[key] += float(w_new[r] * q[r, lk])
                if parameters:
                    n_ci, stats = model.assign(
                        state.n_ci, state.stats, encoded, torch.full((R,), l), torch.full((R,), k)
                    )
                    h = model.parameter_entropy(n_ci, stats)
                    theta += float((w_new * q[:, lk] * h).sum())
        W_v = float((outer * (log_joint - log_px).exp()).sum())
        expected_after += W_v * (entropy_of(mass) + theta)
    return h_now - expected_after


@pytest.mark.parametrize("weighting", ["paper", "bayes"])
@pytest.mark.parametrize("parameters", [True, False])
@pytest.mark.parametrize("assignment", ["marginal", "exclude"])
def test_exact_utility_is_the_literal_expected_entropy_drop(
    weighted, assignment, parameters, weighting
):
    model, state, weights, candidates = weighted
    options = dict(assignment=assignment, parameters=parameters, weighting=weighting)
    planner = EntropyPlanner(4, mode="exact", **options)
    utilities = planner.score(model, state, {"position": candidates}, weights=weights).utilities
    per_observation = (
        EntropyPlanner(4, mode="exact", normalise=True, **options)
        .score(model, state, {"position": candidates}, weights=weights)
        .information_gain
    )
    for a, x in enumerate(candidates):
        expected = literal_utility(model, state, weights, x, **options)
        assert float(per_observation[a]) == pytest.approx(expected, rel=1e-9, abs=1e-11)
        assert float(utilities[a]) == pytest.approx(4 * expected, rel=1e-9, abs=1e-11)


@pytest.mark.parametrize("parameters", [True, False])
@pytest.mark.parametrize("attach", ["C", "i"])
def test_a_third_sampled_modality_enters_the_exact_utility(attach, parameters):
    # A 0/1 flag (Beta prior per slot) heard with the words, on C or on i: the exact mode
    # sums over every (word, flag) pair, and its parameter entropy enters like the words'.
    model = tiny_model(extra=[Flag(attach=attach)])
    observations, candidates = random_observations(4, N=6)
    pf = ParticleFilter(model, 30, seed=3, dtype=DTYPE, ess_threshold=0.3)
    for observation in observations:
        pf.update({**observation, "flag": float(observation["words"] == [WORDS[0]])})
    weights = pf.weights()
    support = [
        {**value, "flag": torch.tensor([flag], dtype=DTYPE)}
        for value in one_word_utterances()
        for flag in (0.0, 1.0)
    ]
    options = dict(assignment="marginal", parameters=parameters, weighting="paper")
    planner = EntropyPlanner(4, mode="exact", normalise=True, **options)
    chosen = candidates[CANDIDATE_INDICES]
    got = planner.score(model, pf.state, {"position": chosen}, weights=weights).information_gain
    for a, x in enumerate(chosen):
        expected = literal_utility(model, pf.state, weights, x, support=support, **options)
        assert float(got[a]) == pytest.approx(expected, rel=1e-9, abs=1e-11)
    without = literal_utility(model, pf.state, weights, chosen[0], **options)  # words only
    assert abs(without - float(got[0])) > 1e-3  # the flag's values and entropy count


def test_the_paper_s_weights_are_the_state_s_own_by_default(weighted):
    """``weights=None`` means the state's normalised weights."""
    model, state, weights, candidates = weighted
    planner = EntropyPlanner(mode="exact", assignment="marginal")
    given = planner.score(model, state, {"position": candidates}, weights=weights).utilities
    own = planner.score(model, state, {"position": candidates}).utilities
    torch.testing.assert_close(own, given, rtol=1e-12, atol=1e-12)
    h = planner.current_entropy(model, state, 3 * weights)  # normalised inside
    torch.testing.assert_close(h, planner.current_entropy(model, state), rtol=1e-12, atol=0)


@pytest.mark.parametrize("assignment", ["marginal", "exclude"])
@pytest.mark.parametrize("max_elements", [1, 9, 200, 5000])
def test_any_memory_bound_gives_the_same_exact_value(weighted, assignment, max_elements):
    model, state, weights, candidates = weighted
    cand = {"position": candidates}
    whole = EntropyPlanner(mode="exact", assignment=assignment).score(
        model, state, cand, weights=weights
    )
    chunked = EntropyPlanner(mode="exact", assignment=assignment, max_elements=max_elements)
    got = chunked.score(model, state, cand, weights=weights)
    torch.testing.assert_close(got.utilities, whole.utilities, rtol=1e-12, atol=1e-12)


SEEDS = range(16)


@pytest.mark.parametrize(
    "options",
    [
        dict(assignment="marginal", per_candidate=40),
        dict(assignment="exclude", per_candidate=40, weighting="bayes"),
        dict(assignment="marginal", weighting="bayes"),
        dict(assignment="exclude", parameters=False, max_elements=300),
    ],
    ids=["per-candidate", "per-candidate-bayes", "bayes", "no-parameters-chunked"],
)
def test_sampling_paths_centre_on_the_exact_value(weighted, options):
    """The mean of 16 seeded estimates within 4 standard errors of the exact utility."""
    model, state, weights, candidates = weighted
    cand = {"position": candidates}
    exact_options = {k: v for k, v in options.items() if k not in ("per_candidate",)}
    exact = EntropyPlanner(mode="exact", normalise=True, **exact_options)
    expected = exact.score(model, state, cand, weights=weights).utilities
    planner = EntropyPlanner(2, normalise=True, **options)
    draws = torch.stack(
        [
            planner.score(
                model, state, cand, weights=weights, generator=torch.Generator().manual_seed(s)
            ).utilities
            for s in SEEDS
        ]
    )
    z = (draws.mean(0) - expected) / (draws.std(0) / len(SEEDS) ** 0.5)
    assert (z.abs() < 4).all(), z
    assert (draws.std(0) > 0).all()  # they are estimates, not the exact value again


def test_the_sampled_assignment_needs_a_generator_even_in_exact_mode(weighted):
    model, state, weights, candidates = weighted
    with pytest.raises(ValueError, match="^entropy draws random numbers"):
        EntropyPlanner(mode="exact").score(model, state, {"position": candidates})
    value = EntropyPlanner(mode="exact", assignment="marginal").score(
        model, state, {"position": candidates}
    )
    assert value.utilities.shape == (len(candidates),)


def test_the_exact_mode_names_the_modalities_without_a_support(weighted):
    model, state, _, candidates = weighted
    with observed_lengths(model):
        with pytest.raises(
            ValueError,
            match=r"^exact mode needs a finite support of at most 4096 values for the sampled "
            r"modalities \['words'\]$",
        ):
            EntropyPlanner(mode="exact", assignment="marginal").score(
                model, state, {"position": candidates}
            )


def test_defaults_and_repr():
    planner = EntropyPlanner()
    assert (planner.num_pseudo, planner.per_candidate) == (10, None)
    assert (planner.assignment, planner.weighting, planner.mode) == ("sample", "paper", "sample")
    assert planner.parameters is True and planner.normalise is False
    assert (planner.max_support, planner.max_elements) == (4096, MAX_ELEMENTS)
    assert EntropyPlanner(parameters=0, normalise=1).parameters is False
    assert EntropyPlanner(normalise=1).normalise is True
    assert repr(EntropyPlanner(3, per_candidate=7, assignment="exclude", weighting="bayes")) == (
        "EntropyPlanner(num_pseudo=3, per_candidate=7, assignment='exclude', parameters=True, "
        "weighting='bayes', mode='sample')"
    )


def test_every_valid_option_is_taken():
    for assignment in ("sample", "marginal", "exclude"):
        assert EntropyPlanner(assignment=assignment).assignment == assignment
    for weighting in ("paper", "bayes"):
        assert EntropyPlanner(weighting=weighting).weighting == weighting
    for mode in ("sample", "exact"):
        assert EntropyPlanner(mode=mode).mode == mode
    smallest = EntropyPlanner(1, per_candidate=1, max_support=1, max_elements=1)
    assert (smallest.num_pseudo, smallest.per_candidate) == (1, 1)
    assert (smallest.max_support, smallest.max_elements) == (1, 1)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        *[
            (dict(per_candidate=bad), rf"^per_candidate must be an int >= 1 or None, got {bad!r}$")
            for bad in (0, -1, True, 2.0)
        ],
        *[
            (dict(**{key: bad}), rf"^{key} must be an int >= 1, got {bad!r}$")
            for key in ("max_support", "max_elements")
            for bad in (0, -3)
        ],
        (dict(max_support=1.5), r"^max_support must be an int >= 1, got 1\.5$"),
        (dict(max_elements="8"), r"^max_elements must be an int >= 1, got '8'$"),
        (
            dict(assignment="all"),
            r"^assignment must be 'sample', 'marginal' or 'exclude', got 'all'$",
        ),
        (dict(weighting="q"), r"^weighting must be 'paper' or 'bayes', got 'q'$"),
        (dict(mode="exactly"), r"^mode must be 'sample' or 'exact', got 'exactly'$"),
    ],
)
def test_refusals_name_the_option(options, message):
    with pytest.raises(ValueError, match=message):
        EntropyPlanner(**options)


def test_number_of_pseudo_observations_per_mode():
    assert EntropyPlanner(3).num_pseudo_observations(7) == 21
    assert EntropyPlanner(3, per_candidate=5).num_pseudo_observations(7, support_size=2) == 5
    assert EntropyPlanner(mode="exact", per_candidate=5).num_pseudo_observations(7, 4) == 4
    with pytest.raises(
        ValueError, match="^the exact mode uses one pseudo-observation per support value$"
    ):
        EntropyPlanner(mode="exact").num_pseudo_observations(7)


def test_a_state_with_no_observations_has_one_history(weighted):
    model = weighted[0]
    state = filtered_state(model, [], 5, seed=0)
    planner = EntropyPlanner(parameters=False)
    assert float(planner.current_entropy(model, state)) == 0.0  # one history, all the weight


def test_entropy_after_and_now_use_the_weights_they_are_given(weighted):
    """Other weights than the state's own (uniform here): the literal update with them."""
    model, state, weights, candidates = weighted
    uniform = torch.full_like(weights, 1 / len(weights))
    x, word = candidates[1], torch.tensor([0.0, 0.0, 1.0], dtype=DTYPE)
    planner = EntropyPlanner(assignment="marginal")
    got = planner.entropy_after(
        model, state, {"position": x[None]}, {"words": word[None]}, weights=uniform
    )
    expected, _, _ = literal_entropy_after(model, state, uniform, x, word)
    own, _, _ = literal_entropy_after(model, state, weights, x, word)
    assert float(got[0]) == pytest.approx(expected, rel=1e-10)
    assert abs(own - expected) > 1e-3  # the weights do matter here
    for parameters in (True, False):
        h = EntropyPlanner(parameters=parameters).current_entropy(model, state, 2 * uniform)
        expected_now = literal_entropy_now(model, state, uniform, parameters)
        assert float(h) == pytest.approx(expected_now, rel=1e-12)
        assert abs(expected_now - literal_entropy_now(model, state, weights, parameters)) > 1e-3


def test_entropy_after_takes_the_word_given_or_sampled_alike(weighted):
    """The word given with the candidate and no pseudo-observation (one value: ``[1]``) is the
    same update as the word as the one pseudo-observation."""
    model, state, weights, candidates = weighted
    x, word = candidates[0][None], torch.tensor([[1.0, 0.0, 0.0]], dtype=DTYPE)
    planner = EntropyPlanner(assignment="exclude")
    given = planner.entropy_after(model, state, {"position": x, "words": word}, {})
    sampled = planner.entropy_after(model, state, {"position": x}, {"words": word})
    assert given.shape == sampled.shape == (1,)
    torch.testing.assert_close(given, sampled, rtol=1e-12, atol=1e-12)


def test_entropy_after_refuses_what_it_cannot_do(weighted):
    model, state, _, candidates = weighted
    word = {"words": torch.tensor([[1.0, 0.0, 0.0]], dtype=DTYPE)}
    with pytest.raises(ValueError, match="^entropy_after takes one candidate, got 2$"):
        EntropyPlanner(assignment="marginal").entropy_after(
            model, state, {"position": candidates}, word
        )
    with pytest.raises(
        ValueError,
        match=r"^entropy_after with assignment='sample' draws random numbers: pass generator=",
    ):
        EntropyPlanner().entropy_after(model, state, {"position": candidates[:1]}, word)


@pytest.mark.parametrize("assignment", ["marginal", "exclude"])
def test_with_every_modality_given_every_mode_gives_the_one_update(weighted, assignment):
    """Candidates that give the word too leave nothing to sample: the exact mode (one support
    value), ``J`` per particle and ``per_candidate`` all give ``H_now − H_after(x_a, s_a)``
    of the literal update, the last as the mean of 3 equal terms (weights 1/3 in float64), one
    pseudo-observation per chunk (``max_elements=1``)."""
    model, state, weights, candidates = weighted
    words = torch.eye(len(WORDS), dtype=DTYPE)[[0, 2]]
    given = {"position": candidates, "words": words}
    expected = []
    for x, word in zip(candidates, words, strict=True):
        after, w_new, q = literal_entropy_after(model, state, weights, x, word)
        if assignment == "exclude":
            after -= float((w_new * -torch.special.xlogy(q, q).sum(-1)).sum())
        expected.append(literal_entropy_now(model, state, weights, True) - after)
    for options in (dict(mode="exact"), dict(), dict(per_candidate=3, max_elements=1)):
        planner = EntropyPlanner(4, assignment=assignment, normalise=True, **options)
        got = planner.score(model, state, given, weights=weights, generator=torch.Generator())
        np.testing.assert_allclose(got.utilities.numpy(), expected, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(
    "options",
    [dict(), dict(per_candidate=30), dict(assignment="marginal", per_candidate=30)],
    ids=["J-per-particle", "per-candidate", "per-candidate-marginal"],
)
def test_the_generator_alone_decides_the_draws(weighted, options):
    """The same seed gives the same estimate whatever torch's global generator did meanwhile;
    another seed another estimate."""
    model, state, weights, candidates = weighted
    planner = EntropyPlanner(3, **options)
    runs = []
    for global_seed, seed in ((0, 5), (1, 5), (0, 6)):
        torch.manual_seed(global_seed)
        generator = torch.Generator().manual_seed(seed)
        runs.append(
            planner.score(
                model, state, {"position": candidates}, weights=weights, generator=generator
            ).utilities
        )
    assert torch.equal(runs[0], runs[1])
    assert not torch.equal(runs[0], runs[2])


def test_without_parameters_a_sampled_assignment_of_distinct_histories_is_excluded():
    """Every particle its own history: each sampled key (history, l, k) is distinct whatever is
    drawn, so without Θ the sampled assignment's entropy is that of the histories alone, the
    ``exclude`` value, at every seed (exact mode over the words)."""
    model = tiny_model()
    observations, candidates = random_observations(1, N=2)
    state = enumerated_state(model, observations)  # 81 distinct histories
    cand = {"position": candidates[:3]}
    exclude = EntropyPlanner(mode="exact", assignment="exclude", parameters=False)
    sample = EntropyPlanner(mode="exact", assignment="sample", parameters=False)
    expected = exclude.score(model, state, cand).utilities
    for seed in range(3):
        got = sample.score(model, state, cand, generator=torch.Generator().manual_seed(seed))
        torch.testing.assert_close(got.utilities, expected, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("max_elements", [600, 1500])
def test_chunks_of_several_candidates_give_the_same_exact_value(weighted, max_elements):
    """Ten candidates in chunks of two or five (max_elements // (R L K)): each chunk's rows."""
    model, state, weights, _ = weighted
    _, candidates = random_observations(3, N=6)
    cand = {"position": candidates}
    planner = EntropyPlanner(mode="exact", assignment="marginal")
    whole = planner.score(model, state, cand, weights=weights).utilities
    chunked = EntropyPlanner(mode="exact", assignment="marginal", max_elements=max_elements)
    got = chunked.score(model, state, cand, weights=weights).utilities
    torch.testing.assert_close(got, whole, rtol=1e-12, atol=1e-12)
