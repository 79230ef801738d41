"""The shared interface: selection, the travel-cost wrapper, the baselines, the registry and
bad input."""

from __future__ import annotations

import pytest
import torch
from planner_reference import CANDIDATES, DTYPE, OBSERVATIONS, filtered_state, tiny_model

from spcoae_torch.planners import (
    EntropyPlanner,
    IGMin,
    InformationGain,
    Random,
    TravelCost,
    WithTravelCost,
    make_planner,
    select,
)


@pytest.fixture(scope="module")
def setting():
    model = tiny_model()
    state = filtered_state(model, OBSERVATIONS, 200, 0)
    cost = torch.tensor([12.0, 3.0, 40.0, 7.0, 25.0], dtype=DTYPE)
    return model, state, {"position": CANDIDATES}, cost


def scores(planner, setting, seed=0):
    model, state, candidates, cost = setting
    return planner.score(
        model,
        state,
        candidates,
        generator=torch.Generator().manual_seed(seed),
        travel_cost=cost,
    ).utilities


# -- selection -----------------------------------------------------------------------------------
def test_select_is_the_argmax_over_allowed():
    u = torch.tensor([0.1, 0.9, 0.5, 0.9])
    assert select(u) == 1
    assert select(u, torch.tensor([True, False, True, True])) == 3
    assert select(u, torch.tensor([True, False, True, False])) == 2
    picks = {select(u, generator=torch.Generator().manual_seed(s)) for s in range(20)}
    assert picks == {1, 3}  # ties broken at random when a generator is given


def test_utilities_equal_to_rounding_tie():
    # The IG after one observation: 0 everywhere to rounding; which candidate is "largest"
    # must not follow the rounding (a change of arithmetic would change the path).
    rounding = torch.tensor([3e-17, -2e-17, 9e-17, 0.0], dtype=torch.float64)
    assert select(rounding) == 0
    assert select(rounding.flip(0)) == 0
    assert select(rounding, torch.tensor([False, True, True, True])) == 1
    scaled = 40.0 + rounding * 40.0  # relative to the best
    assert select(scaled) == 0
    # A real difference is no tie, however small against the utilities' spread: 1e-6 nats.
    assert select(torch.tensor([0.0, 1e-6, -5.0], dtype=torch.float64)) == 1
    assert select(torch.tensor([0.0, 2e-9, -5.0], dtype=torch.float64)) == 1
    assert select(torch.tensor([0.0, 5e-10, -5.0], dtype=torch.float64)) == 0


def test_ties_go_to_a_preferred_candidate_when_one_ties():
    u = torch.tensor([0.5, 0.9, 0.9, 0.9, 0.2], dtype=torch.float64)
    prefer = torch.tensor([True, False, True, True, True])
    assert select(u, prefer=prefer) == 2
    draws = [torch.Generator().manual_seed(s) for s in range(20)]
    picks = {select(u, prefer=prefer, generator=g) for g in draws}
    assert picks == {2, 3}  # the preferred ties only
    assert select(u, prefer=torch.tensor([True, False, False, False, True])) == 1  # none ties
    assert select(u, prefer=torch.ones(5, dtype=torch.bool)) == select(u)
    assert select(u + 1e-12 * torch.arange(5), prefer=prefer) == 2  # rounding is a tie
    assert select(torch.tensor([0.0, 1e-6, 0.0]), prefer=torch.tensor([True, False, True])) == 1
    with pytest.raises(ValueError, match="prefer must be a bool"):
        select(u, prefer=torch.ones(4, dtype=torch.bool))
    with pytest.raises(ValueError, match="prefer must be a bool"):  # checked first
        select(u, torch.zeros(5, dtype=torch.bool), prefer=torch.ones(5))


def test_select_refuses_nothing_allowed_nan_and_unreachable():
    u = torch.tensor([0.1, 0.2])
    with pytest.raises(ValueError, match="no candidate is allowed"):
        select(u, torch.tensor([False, False]))
    with pytest.raises(ValueError, match="NaN"):
        select(torch.tensor([float("nan"), 0.2]))
    with pytest.raises(ValueError, match="-inf"):
        select(torch.tensor([-float("inf"), 1.0]), torch.tensor([True, False]))
    with pytest.raises(ValueError, match="bool"):
        select(u, torch.tensor([1, 0]))


# -- travel cost ---------------------------------------------------------------------------------
def test_eta_zero_is_the_wrapped_planner(setting):
    ig = InformationGain()
    base = scores(ig, setting, seed=3)
    wrapped = scores(WithTravelCost(ig, eta=0.0), setting, seed=3)
    torch.testing.assert_close(wrapped, base, rtol=0, atol=0)


def test_eta_zero_keeps_unreachable_candidates_finite(setting):
    model, state, candidates, cost = setting
    cost = cost.clone()
    cost[2] = float("inf")
    planner = WithTravelCost(InformationGain(mode="exact"), eta=0.0)
    utilities = planner.score(model, state, candidates, travel_cost=cost).utilities
    assert torch.isfinite(utilities).all()
    with_eta = WithTravelCost(InformationGain(mode="exact"), eta=0.005)
    assert with_eta.score(model, state, candidates, travel_cost=cost).utilities[2] == -float("inf")


def test_cost_is_subtracted_with_its_weight(setting):
    model, state, candidates, cost = setting
    ig = InformationGain(mode="exact")
    base = ig.score(model, state, candidates).utilities
    wrapped = (
        WithTravelCost(ig, eta=0.005).score(model, state, candidates, travel_cost=cost).utilities
    )
    torch.testing.assert_close(wrapped, base - 0.005 * cost)


@pytest.mark.parametrize("inner", [InformationGain(), EntropyPlanner(2)])
def test_huge_eta_is_the_nearest_first_baseline(setting, inner):
    nearest = scores(TravelCost(), setting)
    wrapped = scores(WithTravelCost(inner, eta=1e9), setting)
    for allowed in (None, torch.tensor([True, False, True, True, True])):
        assert select(wrapped, allowed) == select(nearest, allowed)
    assert torch.equal(torch.argsort(wrapped), torch.argsort(nearest))


def test_nearest_goes_by_path_length(setting):
    assert select(scores(TravelCost(), setting)) == 1
    allowed = torch.tensor([True, False, True, True, True])
    assert select(scores(TravelCost(), setting), allowed) == 3


# -- baselines -----------------------------------------------------------------------------------
def test_random_is_uniform_over_allowed(setting):
    allowed = torch.tensor([True, False, True, True, False])
    counts = torch.zeros(5)
    for seed in range(600):
        counts[select(scores(Random(), setting, seed), allowed)] += 1
    assert counts[1] == counts[4] == 0
    assert ((counts[allowed] - 200).abs() < 50).all(), counts  # 3.5 binomial SDs


def test_ig_min_is_minus_ig(setting):
    torch.testing.assert_close(
        scores(IGMin(form="bayes", mode="exact"), setting),
        -scores(InformationGain("bayes", mode="exact"), setting),
    )


# -- registry (every registered planner: test_planner_battery.py) ---------------------------------
def test_registry_routes_options():
    planner = make_planner("ig-cost", form="conditional", eta=0.01, mode="exact")
    assert isinstance(planner, WithTravelCost) and planner.eta == 0.01
    assert planner.planner.form == "conditional" and planner.planner.mode == "exact"
    assert make_planner("ig-cost").eta == 0.005  # the paper's
    assert make_planner("ig", form=None).form == "paper"  # unset flags are ignored
    assert isinstance(make_planner("entropy-cost", num_pseudo=3).planner, EntropyPlanner)


def test_registry_refuses_unknown_names_and_options():
    with pytest.raises(ValueError, match="ig-cost"):
        make_planner("greedy")
    with pytest.raises(ValueError, match="eta"):
        make_planner("ig", eta=0.1)
    with pytest.raises(ValueError, match="form"):
        make_planner("random", form="paper")


# -- bad input -----------------------------------------------------------------------------------
def test_bad_candidates(setting):
    model, state, _, _ = setting
    ig = InformationGain(mode="exact")
    with pytest.raises(ValueError, match="empty candidate set"):
        ig.score(model, state, {"position": torch.zeros(0, 2)})
    with pytest.raises(ValueError, match="dimension 2"):
        ig.score(model, state, {"position": torch.zeros(4, 3)})
    with pytest.raises(ValueError, match="event dim"):
        ig.score(model, state, {"position": torch.zeros(4)})
    with pytest.raises(ValueError, match="at least one modality"):
        ig.score(model, state, {})
    with pytest.raises(ValueError, match="not a component"):
        ig.score(model, state, {"pose": torch.zeros(4, 2)})
    with pytest.raises(ValueError, match="non-finite"):
        ig.score(model, state, {"position": torch.tensor([[0.0, float("nan")]])})
    with pytest.raises(ValueError, match="differ in size"):
        ig.score(model, state, {"position": torch.zeros(4, 2), "words": torch.zeros(3, 3)})


def test_bad_weights_costs_and_missing_generator(setting):
    model, state, candidates, cost = setting
    ig = InformationGain()
    R = state.num_particles
    with pytest.raises(ValueError, match="weights must be"):
        ig.score(model, state, candidates, weights=torch.ones(R + 1))
    with pytest.raises(ValueError, match="non-negative"):
        ig.score(model, state, candidates, weights=-torch.ones(R))
    with pytest.raises(ValueError, match="travel_cost must be >= 0"):
        TravelCost().score(model, state, candidates, travel_cost=-cost)
    with pytest.raises(ValueError, match="travel_cost must be"):
        TravelCost().score(model, state, candidates, travel_cost=cost[:3])
    with pytest.raises(ValueError, match="needs travel_cost"):
        TravelCost().score(model, state, candidates)
    with pytest.raises(ValueError, match="generator"):
        ig.score(model, state, candidates)


@pytest.mark.parametrize(
    "build, match",
    [
        (lambda: InformationGain(num_pseudo=0), "num_pseudo"),
        (lambda: InformationGain(num_pseudo=2.5), "num_pseudo"),
        (lambda: InformationGain(form="literal"), "form"),
        (lambda: InformationGain(mode="mean"), "mode"),
        (lambda: EntropyPlanner(num_pseudo=0), "num_pseudo"),
        (lambda: EntropyPlanner(per_candidate=0), "per_candidate"),
        (lambda: EntropyPlanner(assignment="all"), "assignment"),
        (lambda: WithTravelCost(InformationGain(), eta=-0.005), "eta"),
        (lambda: WithTravelCost(InformationGain(), eta=float("nan")), "eta"),
        (lambda: WithTravelCost("ig", eta=0.005), "wraps a Planner"),
        (lambda: make_planner("ig-cost", eta=-1), "eta"),
    ],
)
def test_bad_options(build, match):
    with pytest.raises(ValueError, match=match):
        build()


def test_exact_mode_needs_a_finite_support():
    from spcoae_torch.engine.concept_prior import ConceptPrior
    from spcoae_torch.engine.model import SpatialConceptModel
    from spcoae_torch.models.bag_of_words import BagOfWords
    from spcoae_torch.models.gaussian_position import GaussianPosition

    model = SpatialConceptModel(
        [GaussianPosition(), BagOfWords(vocabulary=["a", "b"], pseudo_length="observed")],
        ConceptPrior(L=3, K=3),
    )
    state = model.init_state(5, device=torch.device("cpu"), dtype=DTYPE)
    with pytest.raises(ValueError, match="finite support"):
        InformationGain(mode="exact").score(model, state, {"position": CANDIDATES})
    # the sampling mode draws through the component instead
    u = (
        InformationGain()
        .score(model, state, {"position": CANDIDATES}, generator=torch.Generator().manual_seed(0))
        .utilities
    )
    assert torch.isfinite(u).all()
