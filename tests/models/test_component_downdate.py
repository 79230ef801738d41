"""The downdate every component in models/ passes: ``remove`` is the exact inverse of ``update``.

Runs over the generic battery's cases (:data:`test_components.CASES`, so a new component gets
it by adding its case there): update-then-remove gives the statistics back (to float rounding),
the predictive after a removal is the one of the statistics built without that observation (also
from the middle of a sequence, and against the closed-form evidence of the case), batched like
``update``. Then the pieces the samplers build on: the concept prior's counts ``n_ci`` and its
collapsed log p(C, i) (:meth:`ConceptPrior.log_marginal`), and the model's ``remove`` as the
inverse of its ``assign``.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch
from reference import dirichlet_sequence_log_prob
from test_components import CASES, CPU, F64, R, S, encoded

from spcoae_torch.engine.concept_prior import ConceptPrior
from spcoae_torch.engine.model import SpatialConceptModel
from spcoae_torch.models.bag_of_words import BagOfWords
from spcoae_torch.models.base import Component
from spcoae_torch.models.gaussian_position import GaussianPosition


@pytest.fixture(params=sorted(CASES))
def case(request):
    return CASES[request.param]


def assert_stats_close(a, b, atol=1e-12):
    assert a.keys() == b.keys()
    for key in a:
        assert a[key].shape == b[key].shape, key
        torch.testing.assert_close(a[key], b[key], rtol=0, atol=atol)


def test_update_then_remove_gives_the_prior_statistics_back(case):
    c = case.make()
    xs = encoded(c, case.observations)
    prior = c.init_stats(R, S, device=CPU, dtype=F64)
    slot = torch.tensor([0, 3, 3])
    for x in xs:
        back = c.remove(c.update(prior, x.unsqueeze(0), slot), x.unsqueeze(0), slot)
        assert_stats_close(back, prior)
        lp_before = c.log_predictive(prior, xs[0].unsqueeze(0))
        lp_after = c.log_predictive(back, xs[0].unsqueeze(0))
        torch.testing.assert_close(lp_after, lp_before, rtol=0, atol=1e-12)


def test_remove_from_the_middle_is_the_statistics_without_it(case):
    c = case.make()
    xs = encoded(c, case.observations)
    slots = [torch.tensor([0, 1, 2]), torch.tensor([0, 0, 2]), torch.tensor([1, 1, 2])]
    slots.append(torch.tensor([0, 1, 0]))
    stats = c.init_stats(R, S, device=CPU, dtype=F64)
    for x, slot in zip(xs, slots, strict=True):
        stats = c.update(stats, x.unsqueeze(0), slot)
    for drop in range(len(xs)):
        without = c.init_stats(R, S, device=CPU, dtype=F64)
        for n, (x, slot) in enumerate(zip(xs, slots, strict=True)):
            if n != drop:
                without = c.update(without, x.unsqueeze(0), slot)
        removed = c.remove(stats, xs[drop].unsqueeze(0), slots[drop])
        assert_stats_close(removed, without, atol=1e-10)
        for x in xs:  # every predictive after the removal is the one without the observation
            torch.testing.assert_close(
                c.log_predictive(removed, x.unsqueeze(0)),
                c.log_predictive(without, x.unsqueeze(0)),
                rtol=0,
                atol=1e-10,
            )


def test_remove_matches_the_closed_form_evidence(case):
    # One slot holding every observation, one taken out: the predictive of the one taken out
    # is the ratio of the closed-form evidences of all and of the others.
    c = case.make()
    xs = encoded(c, case.observations)
    stats = c.init_stats(1, 2, device=CPU, dtype=F64)
    zero = torch.zeros(1, dtype=torch.long)
    for x in xs:
        stats = c.update(stats, x.unsqueeze(0), zero)
    for drop, x in enumerate(xs):
        others = [y for n, y in enumerate(xs) if n != drop]
        removed = c.remove(stats, x.unsqueeze(0), zero)
        lp = float(c.log_predictive(removed, x.unsqueeze(0))[0, 0])
        expected = case.log_evidence(c, xs) - case.log_evidence(c, others)
        assert lp == pytest.approx(expected, rel=1e-9, abs=1e-9)


def test_remove_is_batched_like_update(case):
    c = case.make()
    xs = encoded(c, case.observations)
    stats = c.init_stats(R, S, device=CPU, dtype=F64)
    slot = torch.tensor([0, 1, 3])
    x = xs[1]
    stats = c.update(stats, x.expand(R, *x.shape), slot)
    removed = c.remove(stats, x.expand(R, *x.shape), slot)  # x per particle
    assert {k: t.shape for k, t in removed.items()} == {k: t.shape for k, t in stats.items()}
    batched = c.remove(stats, x.expand(2, R, *x.shape), slot.expand(2, R))  # [*B, R]
    assert all(t.shape[:3] == (2, R, S) for t in batched.values())
    for key, t in batched.items():
        torch.testing.assert_close(t[1], removed[key], rtol=0, atol=0)
    # a different value and slot per particle, each removed from its own slot only
    per = torch.stack([xs[0], xs[2], xs[3]])
    other = torch.tensor([2, 2, 1])
    both = c.update(stats, per, other)
    assert_stats_close(c.remove(both, per, other), stats)


def test_gaussian_slot_emptied_is_exactly_the_prior():
    c = GaussianPosition(m0=[0.3, -0.2], kappa0=0.1, V0=[[1.0, 0.1], [0.1, 2.0]], nu0=5.0)
    prior = c.init_stats(2, 3, device=CPU, dtype=F64)
    x = torch.tensor([[0.1, 0.7], [1.0 / 3.0, -2.0 / 7.0]], dtype=F64)
    y = torch.tensor([[0.7, -0.3], [5.0 / 3.0, 1e-3]], dtype=F64)
    slot = torch.tensor([1, 2])
    full = c.update(c.update(prior, x, slot), y, slot)
    emptied = c.remove(c.remove(full, x, slot), y, slot)
    for key in prior:  # bit for bit, not the rounding residue of (x + y) - x - y
        assert torch.equal(emptied[key], prior[key]), key


def test_bag_of_words_remove_is_vocabulary_safe():
    c = BagOfWords(0.3, predictive="polya")
    early = c.encode(["a", "b"], device=CPU, dtype=F64)  # G = 2 when encoded
    stats = c.init_stats(1, 2, device=CPU, dtype=F64)
    zero = torch.zeros(1, dtype=torch.long)
    stats = c.update(stats, early.unsqueeze(0), zero)
    late = c.encode(["c", "a"], device=CPU, dtype=F64)  # the vocabulary grew to 3
    stats = c.update(stats, late.unsqueeze(0), zero)
    removed = c.remove(stats, early.unsqueeze(0), zero)  # a shorter bag from longer counts
    assert removed["counts"].tolist() == [[[1.0, 0.0, 1.0], [0.0, 0.0, 0.0]]]
    short = c.update(c.init_stats(1, 2, device=CPU, dtype=F64), early.unsqueeze(0), zero)
    short = {"counts": short["counts"][..., :2]}  # statistics from before the growth
    assert c.remove(short, late.unsqueeze(0), zero)["counts"].shape[-1] == 3


def test_exchangeable_flags_the_paper_predictive_of_several_words():
    paper = BagOfWords(0.3, vocabulary=["a", "b"])
    one = torch.tensor([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]], dtype=F64)
    two = torch.tensor([[1.0, 1.0]], dtype=F64)
    assert paper.exchangeable(one) and not paper.exchangeable(two)
    assert BagOfWords(0.3, vocabulary=["a", "b"], predictive="polya").exchangeable(two)
    assert GaussianPosition().exchangeable(torch.zeros(3, 2, dtype=F64))


def test_a_component_without_remove_says_so():
    class NoDowndate(Component):
        event_dim = 0

        def validate(self, value):
            pass

        def encode(self, value, *, device, dtype):
            return torch.tensor(float(value), device=device, dtype=dtype)

        def init_stats(self, num_particles, num_slots, *, device, dtype):
            return {"n": torch.zeros(num_particles, num_slots, device=device, dtype=dtype)}

        def log_predictive(self, stats, x):
            return torch.zeros_like(stats["n"])

        def update(self, stats, x, slot):
            return stats

        def posterior_mean(self, stats):
            return {}

        def sample(self, stats, slot, generator):
            return torch.zeros(slot.shape, dtype=stats["n"].dtype)

        def entropy(self, stats):
            return torch.zeros_like(stats["n"])

    c = NoDowndate("flag", "C")
    stats = c.init_stats(1, 2, device=CPU, dtype=F64)
    with pytest.raises(NotImplementedError, match="'flag'.*no remove"):
        c.remove(stats, torch.zeros(1, dtype=F64), torch.zeros(1, dtype=torch.long))


# -- the concept prior and the model -------------------------------------------------------------
@pytest.mark.parametrize(("L", "K"), [(2, 3), (3, 2), (1, 4)])
def test_log_marginal_is_the_product_of_the_sequential_prior_terms_in_any_order(L, K):
    prior = ConceptPrior(alpha=1.3, gamma=0.7, L=L, K=K)
    g = torch.Generator().manual_seed(L * 10 + K)
    N = 7
    c = torch.randint(L, (N,), generator=g)
    i = torch.randint(K, (N,), generator=g)
    totals = []
    for order in (range(N), reversed(range(N)), torch.randperm(N, generator=g).tolist()):
        n_ci, total = torch.zeros(L, K, dtype=F64), 0.0
        for n in order:
            total += float(prior.log_prob(n_ci)[c[n], i[n]])
            n_ci = n_ci + prior.cells(c[n], i[n], F64)
        totals.append(total)
    assert np.allclose(totals, totals[0], atol=1e-12, rtol=0)
    # against the Dirichlet-multinomial sequence probabilities written independently
    expected = dirichlet_sequence_log_prob(c.numpy(), L, 1.3) + sum(
        dirichlet_sequence_log_prob(i[c == l].numpy(), K, 0.7) for l in range(L) if (c == l).any()
    )
    assert float(prior.log_marginal(n_ci)) == pytest.approx(expected, abs=1e-10)
    assert totals[0] == pytest.approx(expected, abs=1e-10)
    batched = torch.stack([n_ci, torch.zeros(L, K, dtype=F64)]).expand(3, 2, L, K)
    assert prior.log_marginal(batched).shape == (3, 2)
    assert float(prior.log_marginal(torch.zeros(L, K, dtype=F64))) == pytest.approx(0.0, abs=1e-12)


def test_model_remove_is_the_inverse_of_assign():
    words = BagOfWords(0.5, vocabulary=["a", "b"], predictive="polya")
    model = SpatialConceptModel(
        [GaussianPosition(m0=[0.5, 0.1], kappa0=0.2, V0=[[1.0, 0.0], [0.0, 1.0]], nu0=4.0), words],
        ConceptPrior(alpha=1.0, gamma=0.5, L=2, K=3),
    )
    state = model.init_state(4, device=CPU, dtype=F64)
    obs = [{"position": [0.1, 0.2], "words": ["a"]}, {"position": [1.0, -1.0], "words": []}]
    obs.append({"position": [2.0, 0.5]})  # no words: that modality is not observed
    n_ci, stats = state.n_ci, state.stats
    cells = list(itertools.product(range(2), range(3)))[:4]
    concept = torch.tensor([l for l, _ in cells])
    position = torch.tensor([k for _, k in cells])
    enc = [
        {k: v.unsqueeze(0) for k, v in model.encode(o, device=CPU, dtype=F64).items()} for o in obs
    ]
    history = []
    for e in enc:
        before = (n_ci, stats)
        n_ci, stats = model.assign(n_ci, stats, e, concept, position)
        history.append(before)
        concept, position = (concept + 1) % 2, (position + 2) % 3
    for e, (n_before, s_before) in zip(reversed(enc), reversed(history), strict=True):
        concept, position = (concept + 1) % 2, (position + 1) % 3  # undo the shifts
        n_ci, stats = model.remove(n_ci, stats, e, concept, position)
        assert torch.equal(n_ci, n_before)
        for name in stats:
            assert_stats_close(stats[name], s_before[name], atol=1e-12)
        torch.testing.assert_close(
            model.log_joint(n_ci, stats, enc[0]),
            model.log_joint(n_before, s_before, enc[0]),
            rtol=0,
            atol=1e-12,
        )
