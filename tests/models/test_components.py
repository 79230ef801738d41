"""The generic test every component in models/ passes.

A case gives a component, a few raw observations, the closed-form log evidence of a list of
encoded observations, and a way to integrate its predictive (a grid for continuous values, the
enumerated support for discrete ones). Add a case to :data:`CASES` for a new component.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
import torch
from reference import dirichlet_multinomial_log_evidence, niw_log_marginal, polya_log_evidence
from scipy.special import gammaln, logsumexp

from spcoae_torch.models.bag_of_words import BagOfWords
from spcoae_torch.models.base import Component
from spcoae_torch.models.gaussian_position import GaussianPosition
from spcoae_torch.models.vision_features import VisionFeatures

F64 = torch.float64
CPU = torch.device("cpu")
R, S = 3, 4


@dataclass
class Case:
    make: Callable[[], Component]
    observations: list[Any]
    log_evidence: Callable[[Component, list[torch.Tensor]], float]
    integrate: Callable[[Component, dict], float]  # ∫ p(x | slot 0 of particle 0) dx
    # E[sample] of slot 0 of particle 0 when there is no finite support (default: "mu")
    sample_mean: Callable[[Component, dict], np.ndarray] | None = None


def grid_integral(component, stats):
    axis = np.linspace(-12, 14, 261)
    xx, yy = np.meshgrid(axis, axis)
    points = torch.tensor(np.stack([xx.ravel(), yy.ravel()], -1), dtype=F64)
    lp = component.log_predictive(stats, points.unsqueeze(-2))[:, 0, 0]  # x [P, 1, D]
    return float(torch.exp(lp).sum()) * (axis[1] - axis[0]) ** 2


def support_integral(component, stats):
    support = component.enumerate_support(device=CPU, dtype=F64)
    lp = component.log_predictive(stats, support.unsqueeze(-2))[:, 0, 0]
    return float(torch.exp(lp).sum())


def compositions(total: int, parts: int):
    """Every count vector of ``parts`` integers >= 0 summing to ``total``."""
    if parts == 1:
        yield (total,)
        return
    for first in range(total + 1):
        for rest in compositions(total - first, parts - 1):
            yield (first, *rest)


def count_vector_integral(component, stats):
    """Σ over count vectors x with Σx = T (T = pseudo-draws, scaled to the total) of
    multinomial(x) p(x): the predictive is of one ordered sequence of T class draws."""
    T = component.pseudo_draws
    scale = 1.0 if component.total is None else component.total / T
    support = np.array(list(compositions(T, component.num_classes)), dtype=float)
    log_coefficient = gammaln(T + 1) - gammaln(support + 1).sum(-1)
    x = torch.tensor(support * scale, dtype=F64)
    lp = component.log_predictive(stats, x.unsqueeze(-2))[:, 0, 0].numpy()
    return float(np.exp(lp + log_coefficient).sum())


def vision_sample_mean(component, stats):
    scale = component.pseudo_draws if component.total is None else component.total
    return scale * component.posterior_mean(stats)["theta"][0, 0].numpy()


CASES = {
    "GaussianPosition": Case(
        make=lambda: GaussianPosition(
            m0=[1.0, 0.5], kappa0=0.5, V0=[[2.0, 0.3], [0.3, 1.0]], nu0=6.0
        ),
        observations=[[0.0, 1.0], [1.5, 0.2], [1.0, 1.0], [2.0, -0.5]],
        log_evidence=lambda c, xs: niw_log_marginal(
            np.stack([x.numpy() for x in xs]) if xs else np.zeros((0, 2)),
            [1.0, 0.5],
            0.5,
            [[2.0, 0.3], [0.3, 1.0]],
            6.0,
        ),
        integrate=grid_integral,
    ),
    "BagOfWords": Case(
        make=lambda: BagOfWords(0.2, vocabulary=["a", "b", "c"], predictive="polya"),
        observations=[["a"], ["b", "a"], ["c"], ["a", "a", "c"]],
        log_evidence=lambda c, xs: polya_log_evidence(
            sum(x.numpy() for x in xs) if xs else np.zeros(3), 0.2
        ),
        integrate=support_integral,
    ),
    "BagOfWords-paper": Case(
        make=lambda: BagOfWords(0.2, vocabulary=["a", "b", "c"]),
        observations=[["a"], ["b"], ["c"], ["a"]],
        log_evidence=lambda c, xs: polya_log_evidence(
            sum(x.numpy() for x in xs) if xs else np.zeros(3), 0.2
        ),
        integrate=support_integral,
    ),
    # A 1000-class image feature in miniature (3 and 4 classes, so the integral over count
    # vectors can be enumerated): raw counts with an asymmetric prior, and features rescaled to
    # a total (integers after rescaling, so the integral is over the same lattice).
    "VisionFeatures": Case(
        make=lambda: VisionFeatures(3, [0.5, 1.0, 2.0], total=None, pseudo_draws=4),
        observations=[[1, 2, 1], [0, 4, 0], [3, 0, 1], [2, 1, 1]],
        log_evidence=lambda c, xs: dirichlet_multinomial_log_evidence(
            sum(x.numpy() for x in xs) if xs else np.zeros(3), [0.5, 1.0, 2.0]
        ),
        integrate=count_vector_integral,
        sample_mean=vision_sample_mean,
    ),
    "VisionFeatures-rescaled": Case(
        make=lambda: VisionFeatures(4, 0.3, total=3.0, pseudo_draws=3),
        observations=[[20, 40, 0, 0], [0, 0, 7, 0], [1, 1, 1, 0], [0, 0.5, 0, 0]],
        log_evidence=lambda c, xs: dirichlet_multinomial_log_evidence(
            sum(x.numpy() for x in xs) if xs else np.zeros(4), 0.3
        ),
        integrate=count_vector_integral,
        sample_mean=vision_sample_mean,
    ),
}


@pytest.fixture(params=sorted(CASES))
def case(request) -> Case:
    return CASES[request.param]


def encoded(component, raw):
    return [component.encode(v, device=CPU, dtype=F64) for v in raw]


def test_shapes(case):
    c = case.make()
    xs = encoded(c, case.observations)
    stats = c.init_stats(R, S, device=CPU, dtype=F64)
    assert all(t.shape[:2] == (R, S) for t in stats.values())
    x = xs[0]
    assert c.log_predictive(stats, x.expand(1, *x.shape)).shape == (R, S)
    assert c.log_predictive(stats, x.expand(5, 1, *x.shape)).shape == (5, R, S)
    assert c.log_predictive(stats, x.expand(5, R, *x.shape)).shape == (5, R, S)
    slot = torch.tensor([0, 1, 3])
    new = c.update(stats, x.expand(R, *x.shape), slot)
    assert {k: t.shape for k, t in new.items()} == {k: t.shape for k, t in stats.items()}
    batched = c.update(stats, x.expand(2, R, *x.shape), slot.expand(2, R))
    assert all(t.shape[:3] == (2, R, S) for t in batched.values())
    g = torch.Generator().manual_seed(0)
    assert c.sample(new, slot, g).shape == (R, *x.shape)
    assert c.sample(new, slot.expand(6, R), g).shape == (6, R, *x.shape)
    assert c.entropy(new).shape == (R, S)
    assert c.event_dim == x.dim()


def test_predictive_normalises(case):
    c = case.make()
    stats = c.init_stats(1, 1, device=CPU, dtype=F64)
    for x in encoded(c, case.observations[:2]):
        assert case.integrate(c, stats) == pytest.approx(1.0, abs=2e-3)
        stats = c.update(stats, x.unsqueeze(0), torch.zeros(1, dtype=torch.long))
    assert case.integrate(c, stats) == pytest.approx(1.0, abs=2e-3)


def test_update_then_predictive_is_the_ratio_of_closed_form_evidences(case):
    c = case.make()
    xs = encoded(c, case.observations)
    stats = c.init_stats(R, S, device=CPU, dtype=F64)
    slot = torch.tensor([0, 2, 2])
    for n, x in enumerate(xs):
        lp = c.log_predictive(stats, x.unsqueeze(0))
        expected = case.log_evidence(c, xs[: n + 1]) - case.log_evidence(c, xs[:n])
        np.testing.assert_allclose(lp[torch.arange(R), slot].numpy(), expected, rtol=1e-9)
        empty = case.log_evidence(c, [x])
        np.testing.assert_allclose(lp[:, 1].numpy(), empty, rtol=1e-9)  # slot 1 stays empty
        stats = c.update(stats, x.unsqueeze(0), slot)


def test_samples_follow_the_predictive(case):
    c = case.make()
    xs = encoded(c, case.observations)
    stats = c.init_stats(1, 2, device=CPU, dtype=F64)
    for x in xs:
        stats = c.update(stats, x.unsqueeze(0), torch.zeros(1, dtype=torch.long))
    g = torch.Generator().manual_seed(1)
    draws = c.sample(stats, torch.zeros(4000, 1, dtype=torch.long), g)  # [4000, 1, *event]
    lp_model = c.log_predictive(stats, draws)[:, 0, 0]
    # Samples from p score, on average, the predictive's negative entropy: compare with an
    # independent estimate of E_p[log p] on the integration grid or support.
    support = c.enumerate_support(device=CPU, dtype=F64)
    if support is not None:
        lp = c.log_predictive(stats, support.unsqueeze(-2))[:, 0, 0]
        frequencies = (draws[:, 0].unsqueeze(1) == support).all(-1).double().mean(0)
        np.testing.assert_allclose(frequencies.numpy(), torch.exp(lp).numpy(), atol=0.03)
    else:
        mean = draws[:, 0].mean(0).numpy()
        if case.sample_mean is not None:
            expected = case.sample_mean(c, stats)
        else:
            expected = c.posterior_mean(stats)["mu"][0, 0].numpy()
        np.testing.assert_allclose(mean, expected, atol=0.15)
        assert torch.isfinite(lp_model).all()


def test_state_dict_round_trip(case):
    c = case.make()
    encoded(c, case.observations)
    other = case.make()
    other.load_state_dict(c.state_dict())
    assert other.state_dict() == c.state_dict()


def test_predictive_of_empty_slots_is_the_prior_predictive(case):
    c = case.make()
    xs = encoded(c, case.observations)
    stats = c.init_stats(2, 3, device=CPU, dtype=F64)
    lp = c.log_predictive(stats, xs[0].unsqueeze(0))
    assert torch.allclose(lp, torch.full_like(lp, float(logsumexp([case.log_evidence(c, xs[:1])]))))


def test_log_predictive_after_is_update_then_log_predictive(case):
    """``log_predictive_after`` (a component's own where it has one: the bag of words' on the
    words of ``x`` only) equals picking each row, ``update`` with the added value and
    ``log_predictive``, one (row, value) at a time."""
    c = case.make()
    xs = encoded(c, case.observations)
    stats = c.init_stats(R, S, device=CPU, dtype=F64)
    for n, x in enumerate(xs):
        stats = c.update(stats, x.expand(R, *x.shape), torch.tensor([n % S, (n + 1) % S, 0]))
    one_slot = {key: t.reshape(R * S, 1, *t.shape[2:]) for key, t in stats.items()}
    rows = torch.randint(R * S, (5, 3), generator=torch.Generator().manual_seed(0))
    added = torch.stack([xs[n % len(xs)] for n in range(5)])
    x = torch.stack([xs[(n + 1) % len(xs)] for n in range(5)])
    result = c.log_predictive_after(one_slot, rows, added, x)
    expected = torch.empty(5, 3, dtype=F64)
    zero = torch.zeros(1, dtype=torch.long)
    for n in range(5):
        for q in range(3):
            row = {key: t[rows[n, q]].unsqueeze(0) for key, t in one_slot.items()}  # [1, 1, ..]
            after = c.update(row, added[n].unsqueeze(0), zero)
            expected[n, q] = c.log_predictive(after, x[n].unsqueeze(0))[0, 0]
    torch.testing.assert_close(result, expected, rtol=1e-12, atol=1e-12)


def one_particle(c, case):
    """One particle that has learned ``case``'s observations in slots ``0 .. S-2`` (slot
    ``S-1`` empty), and its ``S`` slots as ``S`` one-slot particles (``unique``'s form)."""
    stats = c.init_stats(1, S, device=CPU, dtype=F64)
    for n, x in enumerate(encoded(c, case.observations)):
        stats = c.update(stats, x.unsqueeze(0), torch.tensor([n % (S - 1)]))
    return stats, {key: t.transpose(0, 1) for key, t in stats.items()}


def test_sample_log_predictive_scores_the_draws_of_sample(case):
    """``sample_log_predictive`` (the planners' pseudo-observations against every distinct
    slot) draws what ``sample`` draws on one particle whose slots are the distinct ones, from
    the same generator, and scores it by ``log_predictive``."""
    c = case.make()
    stats, unique = one_particle(c, case)
    slot = torch.arange(S).repeat(40)
    drawn, sampled = torch.Generator().manual_seed(8), torch.Generator().manual_seed(8)
    got = c.sample_log_predictive(unique, slot, drawn)
    x = c.sample(stats, slot[:, None], sampled)  # [N, 1, *event]
    assert torch.equal(drawn.get_state(), sampled.get_state())
    assert got.shape == (slot.shape[0], S)
    torch.testing.assert_close(got, c.log_predictive(unique, x)[..., 0], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(
    "columns",
    [[S - 1, 0, 0, 1, S - 1], [2, 1, 0, 3, 3, 2, 0, 1, 1, 2, 0]],
    ids=["scored at the columns", "scored at the slots, gathered"],
)
def test_sample_scorer_at_columns_gives_those_columns_of_the_scores(case, columns):
    """``sample_scorer(unique, columns)`` (a planner's distinct units, which repeat slots,
    in any order; more than ``COLUMNS_PER_SLOT`` a slot are scored at the slots and gathered)
    draws what ``sample_log_predictive`` draws from the same generator and gives its scores
    at ``columns``."""
    c = case.make()
    _, unique = one_particle(c, case)
    slot = torch.arange(S).repeat(30)
    columns = torch.tensor(columns)
    whole, at = torch.Generator().manual_seed(3), torch.Generator().manual_seed(3)
    want = c.sample_log_predictive(unique, slot, whole)
    got = c.sample_scorer(unique, columns)(slot, at)
    assert torch.equal(at.get_state(), whole.get_state())
    assert got.shape == (slot.shape[0], columns.shape[0])
    torch.testing.assert_close(got, want[:, columns], rtol=1e-12, atol=1e-12)


def test_sample_scorer_uses_a_subclass_s_sample_log_predictive_built_on_its_parent_s(case):
    """A subclass whose ``sample_log_predictive`` adds to its parent's: ``sample_scorer``
    scores by the subclass's (the parent's own scorer underneath, no recursion), at the
    columns, with the parent's draws."""
    c = case.make()
    _, unique = one_particle(c, case)
    parent = type(c)

    class Shifted(parent):
        def sample_log_predictive(self, unique, slot, generator):
            return super().sample_log_predictive(unique, slot, generator) + 1.0

    slot = torch.arange(S).repeat(5)
    columns = torch.tensor([0, S - 1, 0])
    want = c.sample_log_predictive(unique, slot, torch.Generator().manual_seed(1))
    c.__class__ = Shifted
    got = c.sample_scorer(unique, columns)(slot, torch.Generator().manual_seed(1))
    torch.testing.assert_close(got, want[:, columns] + 1.0, rtol=1e-12, atol=1e-12)


def test_sample_scorer_uses_an_instance_s_own_sample_log_predictive(case, monkeypatch):
    """A component's ``sample_log_predictive`` replaced (on the instance, as a subclass would
    override it) is what its ``sample_scorer`` scores by, at the columns: the planners call
    ``sample_scorer``, and a component's own fast scorer must not bypass the replacement."""
    c = case.make()
    _, unique = one_particle(c, case)
    slot = torch.arange(S).repeat(3)
    marked = torch.arange(slot.shape[0] * S, dtype=F64).reshape(-1, S)
    monkeypatch.setattr(c, "sample_log_predictive", lambda unique, slot, generator: marked)
    columns = torch.tensor([1, 1, 0])
    got = c.sample_scorer(unique, columns)(slot, torch.Generator().manual_seed(0))
    assert torch.equal(got, marked[:, columns])
