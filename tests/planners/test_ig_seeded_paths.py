"""The IG planner's sampling paths at a fixed seed, and how it splits its work into chunks.

Statistical tests (``test_independent_ig.py``) show each sampler centred on the exact value, but
two samplers with the same law pass them alike. These pin what the docstrings promise of the
paths themselves:

- ``sampler="auto"`` *is* :class:`SupportSampler` when the sampled modalities have a finite
  support and :class:`ComponentSampler` otherwise: the same draws from the same seed, bit for
  bit (the two laws are equal, so only the seeded values can tell them apart);
- :class:`PooledSampler` draws its pool once per decision, before any chunking, so its value at
  a seed does not depend on ``max_elements`` (every block of candidates and particles must be
  visited exactly once), with the position given or with the words given and the position
  sampled;
- :meth:`IGProblem.chunk_sizes` returns the largest chunk of candidates and block of particles
  whose tensors fit ``max_elements``, at least one each (found here by trying every size).
"""

from __future__ import annotations

from functools import partial

import pytest
import torch
from planner_reference import (
    CANDIDATES,
    OBSERVATIONS,
    filtered_state,
    observed_lengths,
    tiny_model,
)

from spcoae_torch.models.base import Component, select_columns
from spcoae_torch.models.gaussian_position import GaussianPosition
from spcoae_torch.planners.base import validate
from spcoae_torch.planners.information_gain import FORMS, IGProblem, InformationGain

R = 24


@pytest.fixture(scope="module")
def state():
    model = tiny_model(L=2, K=3)
    return model, filtered_state(model, OBSERVATIONS, R, seed=5)


#: Words-only candidates: the position is then the sampled modality.
SAID = {"words": torch.eye(3, dtype=CANDIDATES.dtype)[[0, 1, 2, 0, 1]]}


def utilities(
    model, particles, planner: InformationGain, seed: int = 3, given=None
) -> torch.Tensor:
    generator = torch.Generator().manual_seed(seed)
    candidates = {"position": CANDIDATES} if given is None else given
    return planner.score(model, particles, candidates, generator=generator).utilities


@pytest.mark.parametrize("form", FORMS)
def test_auto_is_the_support_sampler_when_there_is_a_support(state, form):
    model, particles = state
    auto = utilities(model, particles, InformationGain(form, 4, sampler="auto"))
    support = utilities(model, particles, InformationGain(form, 4, sampler="support"))
    component = utilities(model, particles, InformationGain(form, 4, sampler="component"))
    assert torch.equal(auto, support)
    assert not torch.equal(auto, component)  # the seeded draws do tell the two paths apart


@pytest.mark.parametrize("form", FORMS)
def test_auto_is_the_component_sampler_without_a_support(state, form):
    model, particles = state
    with observed_lengths(model):
        with pytest.raises(ValueError, match="^sample mode needs a finite support"):
            utilities(model, particles, InformationGain(form, 4, sampler="support"))
        auto = utilities(model, particles, InformationGain(form, 4, sampler="auto"))
        component = utilities(model, particles, InformationGain(form, 4, sampler="component"))
    assert torch.equal(auto, component)


@pytest.mark.parametrize("length", [1, 3, "observed"])
@pytest.mark.parametrize("form", FORMS)
def test_the_words_scored_from_their_draws_give_the_default_path_s_values(
    state, form, length, monkeypatch
):
    """:class:`ComponentSampler` through the bag of words' own scorer (``sample_scorer``: the
    words drawn, no ``[N, G]`` counts) gives the values of the default path (``sample`` then
    ``log_predictive``, put in place of the words' ``sample_log_predictive``, which the scorer
    then uses: counted) from the same seed, to rounding: the same words are drawn."""
    model, particles = state
    words = model.component("words")
    monkeypatch.setattr(words, "pseudo_length", length)
    planner = InformationGain(form, 4, sampler="component")
    own = utilities(model, particles, planner)
    calls = []

    def default_path(unique, slot, generator):
        calls.append(slot.shape[0])
        return Component.sample_log_predictive(words, unique, slot, generator)

    monkeypatch.setattr(words, "sample_log_predictive", default_path)
    default = utilities(model, particles, planner)
    assert calls  # the scorer went through the replaced method
    torch.testing.assert_close(own, default, rtol=1e-12, atol=1e-12)
    assert not torch.equal(own, utilities(model, particles, planner, seed=4))


@pytest.mark.parametrize("form", FORMS)
def test_a_gaussian_modality_scored_under_every_slot_at_once_gives_the_default_path_s_values(
    form, monkeypatch
):
    """:class:`ComponentSampler` with a sampled 3-D Gaussian modality on ``C`` (the sentence
    embedding's kind) through its :class:`StudentTDraws` scorer (the draws' terms once per
    decision, the fused density) gives the values of the default path (``sample`` then
    ``log_predictive``) from the same seed, to rounding."""
    features = GaussianPosition(
        m0=(0.0, 0.5, -0.5), kappa0=1.0, V0=torch.eye(3) * 6.0, nu0=8.0,
        name="features", attach="C",
    )  # fmt: skip
    model = tiny_model(L=2, K=3, extra=[features])
    said = [[0.0, 1.0, 0.0], [2.0, 0.0, 1.0], [0.3, 0.8, 0.0], [-1.0, -1.0, 0.5], [1.8, 0.2, 1.0]]
    observations = [{**o, "features": f} for o, f in zip(OBSERVATIONS, said, strict=True)]
    particles = filtered_state(model, observations, R, seed=5)
    planner = InformationGain(form, 4, max_elements=200)  # chunked: several calls a decision
    own = utilities(model, particles, planner)
    monkeypatch.setattr(
        features,
        "sample_scorer",
        lambda unique, columns=None: select_columns(
            partial(Component.sample_log_predictive, features, unique), columns
        ),
    )
    default = utilities(model, particles, planner)
    torch.testing.assert_close(own, default, rtol=1e-12, atol=1e-12)
    assert not torch.equal(own, utilities(model, particles, planner, seed=4))


@pytest.mark.parametrize("given", [None, SAID], ids=["position-given", "words-given"])
@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("max_elements", [1, 7, 60, 300])
def test_the_pooled_value_at_a_seed_does_not_depend_on_the_memory_bound(
    state, form, max_elements, given
):
    model, particles = state
    whole = utilities(model, particles, InformationGain(form, 4, sampler="pooled"), given=given)
    bounded = InformationGain(form, 4, sampler="pooled", max_elements=max_elements)
    chunked = utilities(model, particles, bounded, given=given)
    torch.testing.assert_close(chunked, whole, rtol=1e-12, atol=1e-12)


def test_the_planner_s_defaults():
    planner = InformationGain()
    assert (planner.form, planner.num_pseudo, planner.mode) == ("paper", 10, "sample")
    assert planner.normalise is False and planner.sampler == "auto"
    assert InformationGain(normalise=1).normalise is True


def problem(state, max_elements: int) -> IGProblem:
    model, particles = state
    inputs = validate(model, particles, {"position": CANDIDATES}, None, None, None)
    return IGProblem.build(inputs, "paper", 4, 4096, max_elements)


def largest_fitting(limit: int, fits) -> int:
    """The largest ``n`` in ``1..limit`` with ``fits(n)``, or 1 if none fits."""
    return max([n for n in range(1, limit + 1) if fits(n)], default=1)


@pytest.mark.parametrize("max_elements", [1, 5, 24, 100, 1000, 5000, 10**6])
@pytest.mark.parametrize(("width", "block", "r_width"), [(1, 1, 1), (3, 2, 5), (7, 40, 2)])
def test_chunk_sizes_are_the_largest_that_fit(state, max_elements, width, block, r_width):
    p = problem(state, max_elements)
    A, D = p.inputs.num_candidates, p.tables.R  # D distinct particles of the R
    assert 1 < D < R and int(p.copies.sum()) == R
    a_chunk, r_block = p.chunk_sizes(width, block, r_width)
    assert isinstance(a_chunk, int) and isinstance(r_block, int)
    assert a_chunk == largest_fitting(A, lambda a: a * D * width <= max_elements)
    assert r_block == largest_fitting(
        D, lambda r: r * block <= max_elements and a_chunk * r * r_width <= max_elements
    )
    # blocks over the R original particles (the component sampler's draw rows)
    _, r_drawn = p.chunk_sizes(width, block, r_width, R)
    assert r_drawn == largest_fitting(
        R, lambda r: r * block <= max_elements and a_chunk * r * r_width <= max_elements
    )


@pytest.mark.parametrize("sampler", ["component", "support"])
def test_samplers_under_a_binding_memory_bound_centre_on_the_exact_value(state, sampler):
    """max_elements = 40 splits the candidates and the particles into blocks (whose draws
    differ from the unchunked ones): the mean of 16 seeds within 4 standard errors of the
    exact value, which is itself checked against the independent reference."""
    model, particles = state
    exact = utilities(model, particles, InformationGain("paper", 1, mode="exact"))
    planner = InformationGain("paper", 4, sampler=sampler, normalise=True, max_elements=40)
    draws = torch.stack([utilities(model, particles, planner, seed) for seed in range(16)])
    z = (draws.mean(0) - exact) / (draws.std(0) / 4)
    assert (z.abs() < 4).all(), z
