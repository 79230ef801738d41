"""The filter's lineages (``ParticleState.lineages``): which particles share their whole
assignment history, so that a step computes the terms of Eq. (qn) and the statistics' update
once per lineage.

References, independent of the lineage code: the filter run with its lineages erased before
every update (each particle its own lineage: the per-particle computation), compared bit for
bit (also with rejuvenation, which groups the particles by their lineages and records its
groups as the new ones, possibly finer than the histories); the genealogy's histories, whose
distinct rows must be the lineages exactly in the paper's filter; and
``unique_rows`` of every particle's tensors for :meth:`ParticleState.distinct_rows`. A key
that forgets the parent lineage or the cell drawn, or a representative that is not a member
of its lineage, fails these tests (checked by breaking each on purpose)."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from spcoae_torch.engine import ParticleFilter
from spcoae_torch.engine.factory import paper_model
from spcoae_torch.models import GaussianPosition, VisionFeatures
from spcoae_torch.models.base import unique_rows
from spcoae_torch.planners.distinct import distinct_particles
from spcoae_torch.records.evaluation import predictive_assignments

F64 = torch.float64
CENTRES = torch.tensor([[0.0, 0.0], [3.0, 0.0], [0.0, 3.0], [3.0, 3.0], [6.0, 1.5]], dtype=F64)


def observations(steps: int, seed: int, vision: bool = False) -> list[dict]:
    """Five places, three words (two places share one), a step without words every fifth,
    with ``vision`` a small image profile per place and a 3-D feature per place (a Student-t
    of D > 2, the sentence embedding's kind)."""
    g = torch.Generator().manual_seed(seed)
    out = []
    for n in range(steps):
        place = n % 5
        x = CENTRES[place] + 0.4 * torch.randn(2, generator=g, dtype=F64)
        observation: dict = {"position": x.tolist()}
        if n % 5 != 4:
            observation["words"] = [f"w{place % 3}"]
        if vision:
            image = torch.zeros(6, dtype=F64)
            image[place] = 1.0 + torch.rand((), generator=g, dtype=F64)
            image[5] = 0.5
            observation["vision"] = (image / image.sum()).tolist()
            feature = torch.tensor([place, -place, 0.5 * place], dtype=F64)
            observation["feature"] = (
                feature + 0.3 * torch.randn(3, generator=g, dtype=F64)
            ).tolist()
        out.append(observation)
    return out


def make_filter(seed: int, vision: bool, **options) -> ParticleFilter:
    feature = GaussianPosition(
        (0.0, 0.0, 0.0), 0.01, torch.eye(3).tolist(), 5.0, name="feature", attach="C"
    )
    extra = [VisionFeatures(num_classes=6), feature] if vision else []
    return ParticleFilter(paper_model(extra=extra), 300, seed=seed, **options)


SETTINGS = [
    pytest.param({}, False, id="resample every step"),
    pytest.param({"ess_threshold": 0.5}, False, id="ESS threshold"),
    pytest.param({"resampling": "systematic"}, True, id="systematic, vision and a 3-D feature"),
    pytest.param({"resampling": "stratified"}, False, id="stratified"),
    pytest.param({"resampling": "residual", "ess_threshold": 0.8}, True, id="residual, vision"),
]


@pytest.mark.parametrize(("options", "vision"), SETTINGS)
def test_the_filter_with_lineages_equals_the_per_particle_filter_to_the_bit(options, vision):
    shared = make_filter(7, vision, **options)
    alone = make_filter(7, vision, **options)
    for step, observation in enumerate(observations(60, seed=1, vision=vision)):
        shared.update(observation)
        alone.state = replace(alone.state, lineage_record=None)
        alone.update(observation)
        a, b = shared.state.tensors(), alone.state.tensors()
        assert a.keys() == b.keys()
        for key in a:
            assert torch.equal(a[key], b[key]), (step, key)
    assert shared.state.lineages.num_lineages < shared.num_particles


@pytest.mark.parametrize(("options", "vision"), SETTINGS)
def test_the_lineages_are_the_distinct_histories(options, vision):
    pf = make_filter(3, vision, **options)
    for observation in observations(40, seed=2, vision=vision):
        pf.update(observation)
        lineages = pf.state.lineages
        histories = torch.cat([pf.state.concepts, pf.state.positions], 1).to(F64)
        inverse, _ = unique_rows(histories)
        # the same partition: one lineage per distinct history, and no two histories in one
        pairs = torch.unique(torch.stack([inverse, lineages.inverse], 1), dim=0)
        assert pairs.shape[0] == lineages.num_lineages == int(inverse.max()) + 1
        assert torch.equal(lineages.inverse[lineages.first], torch.arange(len(lineages.first)))
        members = lineages.first[lineages.inverse]  # every particle's representative
        assert torch.equal(pf.state.n_ci, pf.state.n_ci[members])
        for stats in pf.state.stats.values():
            for t in stats.values():
                assert torch.equal(t, t[members])


def test_distinct_rows_read_through_lineages_are_those_of_every_row():
    pf = make_filter(5, vision=False)
    for n, observation in enumerate(observations(50, seed=4)):
        pf.update(observation)
        if n % 10 == 9:
            state = pf.state
            R = state.num_particles
            tensors = [state.n_ci, *(t for s in state.stats.values() for t in s.values())]
            expected = unique_rows(torch.cat([t.reshape(R, -1) for t in tensors], 1))
            for got, want in zip(state.distinct_rows(), expected, strict=True):
                assert torch.equal(got, want)


def test_planner_merge_and_padded_map_are_unchanged_by_lineages():
    pf = make_filter(11, vision=False)
    for observation in observations(30, seed=6):
        pf.update(observation)
    state, bare = pf.state, replace(pf.state, lineage_record=None)
    weights = state.normalized_weights()
    for equal_weights in (False, True):
        a = distinct_particles(pf.model, state, weights, equal_weights=equal_weights)
        b = distinct_particles(pf.model, bare, weights, equal_weights=equal_weights)
        for x, y in ((a.inverse, b.inverse), (a.copies, b.copies), (a.weights, b.weights)):
            assert torch.equal(x, y)
        assert torch.equal(a.state.n_ci, b.state.n_ci)
    given = {"position": torch.randn(25, 2, generator=torch.Generator().manual_seed(0)) * 3}
    for x, y in zip(
        predictive_assignments(pf.model, state, given),
        predictive_assignments(pf.model, bare, given),
        strict=True,
    ):
        assert torch.equal(x, y)


def test_a_state_with_replaced_counts_or_statistics_has_no_lineages():
    pf = make_filter(4, vision=False)
    assert pf.state.lineages is not None  # before any observation: one lineage
    for observation in observations(10, seed=3):
        pf.update(observation)
    state = pf.state
    assert state.lineages is not None
    assert replace(state, log_weights=state.log_weights + 1.0).lineages is not None
    assert replace(state, n_ci=state.n_ci.clone()).lineages is None
    changed = {name: dict(stats) for name, stats in state.stats.items()}
    changed["words"]["counts"] = changed["words"]["counts"].clone()
    assert replace(state, stats=changed).lineages is None


@pytest.mark.parametrize("every", [1, 3])
def test_a_rejuvenating_filter_with_lineages_equals_it_without_to_the_bit(every):
    options = {"rejuvenate": 1, "rejuvenate_window": 6, "rejuvenate_every": every}
    shared, alone = make_filter(5, False, **options), make_filter(5, False, **options)
    for step, observation in enumerate(observations(30, seed=9)):
        shared.update(observation)
        alone.state = replace(alone.state, lineage_record=None)
        alone.update(observation)
        a, b = shared.state.tensors(), alone.state.tensors()
        for key in a:
            assert torch.equal(a[key], b[key]), (step, key)
        # rejuvenation's groups are kept as lineages: one history and one set of statistics
        # each (two groups whose moves made their histories equal stay apart: a finer split)
        lineages = shared.state.lineages
        assert lineages is not None
        histories = torch.cat([shared.state.concepts, shared.state.positions], 1).to(F64)
        inverse, _ = unique_rows(histories)
        pairs = torch.unique(torch.stack([inverse, lineages.inverse], 1), dim=0)
        assert pairs.shape[0] == lineages.num_lineages >= int(inverse.max()) + 1
        members = lineages.first[lineages.inverse]
        for t in shared.state.particle_tensors():
            assert torch.equal(t, t[members])
        # the histories are kept once per lineage, and the particles read their lineage's row
        history = shared.state.history
        assert history.concept_rows.shape[0] == lineages.num_lineages
        assert torch.equal(history.row, lineages.inverse)


def test_a_step_that_moves_histories_or_a_checkpoint_forgets_the_lineages():
    pf = make_filter(
        2, False, rejuvenate=1, rejuvenate_window=5, rejuvenate_every=1, rejuvenate_split_merge=1
    )
    data = observations(12, seed=8)
    for observation in data[:6]:
        pf.update(observation)
    assert pf.state.lineages is None  # split-merge proposals move particles one at a time
    plain = make_filter(2, vision=False)
    for observation in data[:6]:
        plain.update(observation)
    resumed = make_filter(9, vision=False)
    resumed.load_state_dict(plain.state_dict())
    assert resumed.state.lineages is None
    for observation in data[6:]:
        plain.update(observation)
        resumed.update(observation)
    a, b = plain.state.tensors(), resumed.state.tensors()
    assert all(torch.equal(a[key], b[key]) for key in a)
