"""One battery for every registered planner (the style of Pyro's tests/distributions/conftest.py).

Every planner that :func:`spcoae_torch.planners.planners` finds (a module saved in the
package registers itself) gets the same checks, with its options from its own options
dataclass (``J = 2`` where it has one, for speed):

- the result: :class:`Scores` with utilities ``[A]`` in the state's dtype, the information
  gain ``[A]`` or ``None``, for any ``A`` (also ``A = 1``);
- ``select`` never picks a visited (disallowed) candidate and takes the argmax of the rest;
- determinism: the same generator seed gives the same utilities, to the bit;
- invariance to the order of the particles: permuting the particles of the state together
  with their weights gives the same utilities (to rounding) where the planner, or its exact
  mode, draws nothing (its utilities do not change with the seed), and the same distribution
  of utilities in any case (the means over seeds agree within Monte Carlo error; single draws
  differ, since a permutation hands the draws to other particles);
- a toy with a known answer: half the particles heard "kitchen" twice at A, half "bedroom",
  all heard "toilet" eight times at B, so only at A do they disagree about the words; a third
  candidate is far from every observation. What each kind of planner must choose (the argmax
  of its mean utility over seeds) is the table :data:`KNOWN_ANSWERS`, keyed by the planner's
  class (a cost wrapper answers as the planner it wraps: the toy's travel costs differ by one
  cell between A and B); every planner that reports an information gain must measure more of
  it at A than at B.

No test here names a planner.
"""

from __future__ import annotations

import dataclasses

import pytest
import torch
from planner_reference import CANDIDATES, DTYPE, OBSERVATIONS, disputed_state, tiny_model

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.particles import ParticleState
from spcoae_torch.planners import (
    EntropyPlanner,
    IGMin,
    InformationGain,
    Planner,
    Random,
    Scores,
    TravelCost,
    WithTravelCost,
    planners,
)
from spcoae_torch.planners.epig import ExpectedPredictiveInformationGain
from spcoae_torch.planners.farthest import Farthest

SEEDS = 16  # seeds per distribution in the order test
TOY_SEEDS = 8  # seeds averaged in the toy

#: The toy's candidates: B (agreed, the cheapest), A (disputed), far from everything.
AGREED, DISPUTED, FAR = 0, 1, 2
TOY_CANDIDATES = torch.tensor([[2.0, 0.0], [-2.0, 0.0], [0.0, 5.0]], dtype=DTYPE)
TOY_COST = torch.tensor([4.0, 5.0, 9.0], dtype=DTYPE)

#: What a kind of planner chooses in the toy (``None``: no preferred candidate).
KNOWN_ANSWERS: dict[type, int | None] = {
    InformationGain: DISPUTED,  # Algorithm 2: the words at A are what the particles dispute
    EntropyPlanner: DISPUTED,  # Algorithm 3: hearing them there removes the most entropy
    IGMin: AGREED,  # the smallest information gain first
    TravelCost: AGREED,  # the nearest first
    Random: None,
    # EPIG: the far candidate's answer tells the most about the answers at the targets (every
    # candidate: nothing is visited), itself included, where no particle knows the words yet
    ExpectedPredictiveInformationGain: FAR,
    Farthest: FAR,  # the farthest from the robot first
}


def known_answer(planner: Planner) -> int | None:
    """The toy's answer for ``planner`` (``pytest.skip`` for a kind the table lacks)."""
    if isinstance(planner, WithTravelCost):
        return known_answer(planner.planner)
    for cls in type(planner).__mro__:
        if cls in KNOWN_ANSWERS:
            return KNOWN_ANSWERS[cls]
    pytest.skip(f"no known answer for a {type(planner).__name__}: add it to KNOWN_ANSWERS")


def battery_options(spec):
    """The planner's own options, with ``J = 2`` where it has a ``num_pseudo``."""
    small = {f.name: 2 for f in spec.fields() if f.name == "num_pseudo"}
    return spec.make_options(small)


@pytest.fixture(params=list(planners()), scope="module")
def spec(request):
    return planners()[request.param]


@pytest.fixture
def planner(spec):
    return spec.build(battery_options(spec))


@pytest.fixture(scope="module")
def setting():
    """A filter state (26 distinct histories of 40), log-normal weights, 5 candidates and
    their travel costs."""
    model = tiny_model()
    pf = ParticleFilter(model, 40, seed=0, dtype=DTYPE, ess_threshold=0.01)  # no resampling:
    for observation in OBSERVATIONS:  # few copies of a particle, so the order test has power
        pf.update(observation)
    state = pf.state
    normal = torch.randn(40, generator=torch.Generator().manual_seed(1), dtype=DTYPE)
    weights = (2 * normal).exp()  # far from uniform: a few particles carry most of the mass
    cost = torch.tensor([12.0, 3.0, 40.0, 7.0, 25.0], dtype=DTYPE)
    return model, state, weights, {"position": CANDIDATES}, cost


def scores(planner, model, state, candidates, cost, *, weights=None, seed=0) -> Scores:
    return planner.score(
        model,
        state,
        candidates,
        weights=weights,
        generator=torch.Generator().manual_seed(seed),
        travel_cost=cost,
    )


# -- the result -----------------------------------------------------------------------------------
@pytest.mark.parametrize("A", [5, 1])
def test_scores_are_one_per_candidate(planner, setting, A):
    model, state, weights, candidates, cost = setting
    batch = {name: x[:A] for name, x in candidates.items()}
    result = scores(planner, model, state, batch, cost[:A], weights=weights)
    assert isinstance(result, Scores)
    assert result.utilities.shape == (A,) and result.utilities.dtype == DTYPE
    assert not torch.isnan(result.utilities).any()
    if result.information_gain is not None:
        assert result.information_gain.shape == (A,)
        assert result.information_gain.dtype == DTYPE
        assert torch.isfinite(result.information_gain).all()


@pytest.mark.parametrize("A", [5, 1])
def test_scores_before_the_first_observation(planner, A):
    # a fresh state: every particle alike, every slot empty (shapes of size 1 meet here)
    model = tiny_model()
    state = ParticleFilter(model, 40, seed=0, dtype=DTYPE).state
    batch = {"position": CANDIDATES[:A]}
    result = scores(planner, model, state, batch, torch.ones(A, dtype=DTYPE))
    assert result.utilities.shape == (A,) and not torch.isnan(result.utilities).any()


def test_select_skips_visited_candidates(planner, setting):
    model, state, weights, candidates, cost = setting
    utilities = scores(planner, model, state, candidates, cost, weights=weights).utilities
    best = planner.select(utilities)
    assert utilities[best] == utilities.max()
    for visited in ([best], [best, (best + 1) % 5], [0, 1, 2, 3]):
        allowed = torch.ones(5, dtype=torch.bool)
        allowed[visited] = False
        chosen = planner.select(utilities, allowed)
        assert bool(allowed[chosen]), (visited, chosen)
        assert utilities[chosen] == utilities[allowed].max()
    with pytest.raises(ValueError, match="no candidate is allowed"):
        planner.select(utilities, torch.zeros(5, dtype=torch.bool))


def test_the_same_seed_gives_the_same_utilities(planner, setting):
    model, state, weights, candidates, cost = setting
    first = scores(planner, model, state, candidates, cost, weights=weights, seed=7)
    again = scores(planner, model, state, candidates, cost, weights=weights, seed=7)
    assert torch.equal(first.utilities, again.utilities)
    if first.information_gain is not None:
        assert torch.equal(first.information_gain, again.information_gain)


# -- the order of the particles -------------------------------------------------------------------
def permuted(state: ParticleState, weights: torch.Tensor, seed: int = 3):
    """The same particles in another order (and their weights with them)."""
    order = torch.randperm(state.num_particles, generator=torch.Generator().manual_seed(seed))
    assert not torch.equal(order, torch.arange(state.num_particles))
    return state.select(order), weights[order]


def deterministic_variant(spec, setting) -> Planner | None:
    """The planner, or else its exact mode (an option ``mode`` with the choice ``"exact"``),
    if its utilities do not change with the seed: ``None`` if neither."""
    model, state, weights, candidates, cost = setting
    options = battery_options(spec)
    variants = [options]
    mode = next((f for f in spec.fields() if f.name == "mode"), None)
    if mode is not None and "exact" in (mode.metadata.get("choices") or ()):
        variants.append(dataclasses.replace(options, mode="exact"))
    for variant in variants:
        planner = spec.build(variant)
        first, second = (
            scores(planner, model, state, candidates, cost, weights=weights, seed=s).utilities
            for s in (0, 1)
        )
        if torch.equal(first, second):
            return planner
    return None


def test_deterministic_utilities_do_not_depend_on_the_order_of_the_particles(spec, setting):
    model, state, weights, candidates, cost = setting
    planner = deterministic_variant(spec, setting)
    if planner is None:
        pytest.skip(f"{spec.name} draws in every mode (the distribution test covers it)")
    other_state, other_weights = permuted(state, weights)
    base = scores(planner, model, state, candidates, cost, weights=weights)
    other = scores(planner, model, other_state, candidates, cost, weights=other_weights)
    torch.testing.assert_close(other.utilities, base.utilities, rtol=1e-9, atol=1e-12)


def test_utilities_have_one_distribution_whatever_the_order_of_the_particles(planner, setting):
    model, state, weights, candidates, cost = setting
    other_state, other_weights = permuted(state, weights)

    def draws(state_, weights_):
        return torch.stack(
            [
                scores(planner, model, state_, candidates, cost, weights=weights_, seed=s).utilities
                for s in range(SEEDS)
            ]
        )

    base, other = draws(state, weights), draws(other_state, other_weights)
    finite = torch.isfinite(base).all(0) & torch.isfinite(other).all(0)
    assert torch.equal(finite, torch.isfinite(base).all(0)), "infinite utilities moved"
    base, other = base[:, finite], other[:, finite]
    se = ((base.var(0) + other.var(0)) / SEEDS).sqrt()
    difference = (base.mean(0) - other.mean(0)).abs()
    # 4 standard errors per candidate, or rounding where the draws do not depend on the order
    assert (difference <= 4 * se + 1e-9 * base.abs().amax(0) + 1e-12).all(), (difference, se)


# -- a toy with a known answer --------------------------------------------------------------------
@pytest.fixture(scope="module")
def toy():
    model = tiny_model()
    return model, disputed_state(model, at_b=8, spread=0.3)


def test_a_toy_with_a_known_answer(planner, toy):
    model, state = toy
    candidates = {"position": TOY_CANDIDATES}
    results = [
        scores(planner, model, state, candidates, TOY_COST, seed=s) for s in range(TOY_SEEDS)
    ]
    if results[0].information_gain is not None:  # any IG estimator measures the dispute at A
        gain = torch.stack([r.information_gain for r in results]).mean(0)
        assert gain[DISPUTED] > gain[AGREED], gain
    answer = known_answer(planner)
    if answer is not None:
        utilities = torch.stack([r.utilities for r in results]).mean(0)
        assert planner.select(utilities) == answer, utilities
