"""``StudentTDraws``: the planners' Gaussian pseudo-observations (``D ≠ 2``, float64) drawn and
scored under every slot at once (:meth:`GaussianPosition.sample_scorer`).

Three references, each independent of the fused code:

- the draws are Pyro's ``MultivariateStudentT`` draws (through :meth:`GaussianPosition.sample`)
  from the same generator, to a few ulp (``rtol`` 1e-13: only Box-Muller's last bit differs,
  tests/test_rng_normal.py), and leave the generator where Pyro's leave it;
- the scores are scipy's ``multivariate_t.logpdf`` of each slot's predictive, built from the
  NIW posterior written out in numpy (test_student_t_density.py's ``niw_reference``), to 1e-10
  absolute on log densities of order 10 to 60;
- the draws of one slot follow its Student-t: ``d / D ~ F(D, df)`` for the squared Mahalanobis
  distance ``d`` (scipy's F distribution, Kolmogorov-Smirnov at ``p > 10⁻³``, seeded).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from scipy import stats
from test_student_t_density import K, R, learned, niw_reference

from spcoae_torch.models.base import Component
from spcoae_torch.models.gaussian_position import GaussianPosition, StudentTDraws

F64 = torch.float64


def one_slot_particles(stats_):
    """The ``R K`` slots of ``stats_`` as ``R K`` one-slot particles, ``unique``'s form."""
    return {key: t.reshape(R * K, 1, *t.shape[2:]) for key, t in stats_.items()}


@pytest.mark.parametrize("D", [1, 3, 8])
def test_the_draws_are_pyro_s_from_the_same_generator(D):
    c, stats_, _ = learned(D)
    unique = one_slot_particles(stats_)
    slot = torch.arange(R * K).repeat(7)  # every slot, the empty ones (the prior) too
    ours, pyro = torch.Generator().manual_seed(4), torch.Generator().manual_seed(4)
    got = StudentTDraws.of(c, unique).draw(slot, ours)
    drawing = {key: t.transpose(0, 1) for key, t in unique.items()}  # one particle, R K slots
    want = c.sample(drawing, slot[:, None], pyro)[:, 0]
    assert got.shape == (slot.shape[0], D)
    torch.testing.assert_close(got, want, rtol=1e-13, atol=1e-13)
    assert torch.equal(ours.get_state(), pyro.get_state())


@pytest.mark.parametrize("D", [1, 3, 8])
def test_the_scores_are_scipy_s_student_t_of_every_slot(D):
    c, stats_, points = learned(D)
    unique = one_slot_particles(stats_)
    slot = torch.arange(R * K).repeat(5)
    scores = c.sample_scorer(unique)
    assert isinstance(scores, StudentTDraws)
    x = scores.draw(slot, torch.Generator().manual_seed(2)).numpy()
    got = scores.log_density(torch.as_tensor(x)).numpy()  # [N, R K]
    m0, V0 = c.m0.numpy(), c.V0.numpy()
    for r in range(R):
        for k in range(K):
            pts = np.array(points[(r, k)]).reshape(-1, D)
            want = niw_reference(m0, c.kappa0, V0, c.nu0, pts).logpdf(x)
            np.testing.assert_allclose(got[:, r * K + k], want, rtol=0, atol=1e-10)


def test_sample_log_predictive_scores_its_draws_as_the_default_path():
    """``sample_log_predictive`` (the scorer of one call) against the default: ``sample`` then
    ``log_predictive``, from the same seed (the generic component test at ``D = 8``)."""
    c, stats_, _ = learned(8)
    unique = one_slot_particles(stats_)
    slot = torch.arange(R * K).flip(0).repeat(9)
    got = c.sample_log_predictive(unique, slot, torch.Generator().manual_seed(6))
    want = Component.sample_log_predictive(c, unique, slot, torch.Generator().manual_seed(6))
    torch.testing.assert_close(got, want, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("D", [1, 3, 8])
def test_the_scores_at_columns_are_the_default_path_s_columns(D):
    """``sample_scorer(unique, columns)`` (a planner's distinct units: slots repeated, out of
    order, some left out) scores at those columns directly (its weights, ``df``, ``h`` and
    constants taken there once), the default path's scores at them from the same seed."""
    c, stats_, _ = learned(D)
    unique = one_slot_particles(stats_)
    slot = torch.arange(R * K).repeat(6)
    columns = torch.tensor([3, 0, 0, R * K - 1, 1, 3, 2])
    scorer = c.sample_scorer(unique, columns)
    assert isinstance(scorer, StudentTDraws)  # at the columns (fewer than the slots)
    ours, default = torch.Generator().manual_seed(9), torch.Generator().manual_seed(9)
    got = scorer(slot, ours)
    want = Component.sample_log_predictive(c, unique, slot, default)[:, columns]
    assert got.shape == (slot.shape[0], columns.shape[0])
    torch.testing.assert_close(got, want, rtol=1e-12, atol=1e-12)
    assert torch.equal(ours.get_state(), default.get_state())


def test_many_more_columns_than_slots_are_scored_at_the_slots_and_gathered():
    """More than ``COLUMNS_PER_SLOT`` columns a slot: the slots' ``StudentTDraws`` scores
    gathered, the default path's columns all the same (D = 8)."""
    c, stats_, _ = learned(8)
    unique = one_slot_particles(stats_)
    slot = torch.arange(R * K).repeat(4)
    columns = torch.arange(R * K).repeat(2).flip(0)  # twice as many columns as slots
    scorer = c.sample_scorer(unique, columns)
    assert not isinstance(scorer, StudentTDraws)
    got = scorer(slot, torch.Generator().manual_seed(2))
    want = Component.sample_log_predictive(c, unique, slot, torch.Generator().manual_seed(2))
    torch.testing.assert_close(got, want[:, columns], rtol=1e-12, atol=1e-12)


def test_a_subclass_scoring_through_its_parent_s_fast_scores_keeps_them():
    """D = 3: a subclass whose ``sample_log_predictive`` scales its parent's is scored by it
    (through ``sample_scorer``), its parent's ``StudentTDraws`` underneath, no recursion."""
    c, stats_, _ = learned(3)
    unique = one_slot_particles(stats_)
    slot = torch.arange(R * K).repeat(3)

    class Halved(GaussianPosition):
        def sample_log_predictive(self, unique, slot, generator):
            return 0.5 * super().sample_log_predictive(unique, slot, generator)

    want = c.sample_scorer(unique)(slot, torch.Generator().manual_seed(3))
    c.__class__ = Halved
    got = c.sample_scorer(unique, torch.tensor([2, 2, 0]))(slot, torch.Generator().manual_seed(3))
    torch.testing.assert_close(got, 0.5 * want[:, [2, 2, 0]], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("D", [1, 3, 8])
def test_the_draws_of_one_slot_follow_its_student_t(D):
    c, stats_, points = learned(D, seed=1)
    unique = one_slot_particles(stats_)
    r, k = 1, 2
    slot = torch.full((4000,), r * K + k)
    x = StudentTDraws.of(c, unique).draw(slot, torch.Generator().manual_seed(9)).numpy()
    t = niw_reference(c.m0.numpy(), c.kappa0, c.V0.numpy(), c.nu0, np.array(points[(r, k)]))
    diff = x - t.loc
    distance = np.einsum("ni,ij,nj->n", diff, np.linalg.inv(t.shape), diff)
    assert stats.kstest(distance / D, stats.f(D, t.df).cdf).pvalue > 1e-3
    assert stats.kstest(1.3 * distance / D, stats.f(D, t.df).cdf).pvalue < 1e-3  # it can fail


def test_the_planar_and_float32_cases_keep_the_default_path():
    planar = GaussianPosition()
    stats_ = planar.init_stats(2, 3, device=torch.device("cpu"), dtype=F64)
    unique = {key: t.reshape(6, 1, *t.shape[2:]) for key, t in stats_.items()}
    assert not isinstance(planar.sample_scorer(unique), StudentTDraws)
    c, stats3, _ = learned(3)
    single = {key: t.float() for key, t in one_slot_particles(stats3).items()}
    assert not isinstance(c.sample_scorer(single), StudentTDraws)


def test_a_subclass_that_changes_sample_or_log_predictive_keeps_the_default_path():
    class Shifted(GaussianPosition):
        def sample(self, stats, slot, generator):
            return super().sample(stats, slot, generator) + 1.0

    class Tempered(GaussianPosition):
        def log_predictive(self, stats, x):
            return 0.5 * super().log_predictive(stats, x)

    c, stats_, _ = learned(3)
    unique = one_slot_particles(stats_)
    for cls in (Shifted, Tempered):
        other = cls(m0=c.m0.tolist(), kappa0=c.kappa0, V0=c.V0.tolist(), nu0=c.nu0)
        assert not isinstance(other.sample_scorer(unique), StudentTDraws)
    assert isinstance(c.sample_scorer(unique), StudentTDraws)


@pytest.mark.parametrize("columns", [None, [3, 0, 0, 1]], ids=["every slot", "at columns"])
def test_a_distance_rounded_below_zero_scores_as_zero(columns):
    """``df + d`` is held at ``df`` (``d ≥ 0``, as :func:`mahalanobis` clamps): with the
    form's constant lowered by 1e-3 (a rounding error far larger than float64's), a value at
    its slot's mean scores ``−log Z``, the density at ``d = 0``; at columns, each column's
    own slot's ``df``."""
    c, stats_, _ = learned(3)
    unique = one_slot_particles(stats_)
    every = c.sample_scorer(unique)
    at_zero = every.constant - every.half * every.df.log()  # −log Z of every slot
    slots = torch.arange(R * K) if columns is None else torch.tensor(columns)
    scorer = c.sample_scorer(unique, None if columns is None else slots)
    weights = scorer.weights.clone()
    weights[-1] -= 1e-3
    lowered = dataclasses.replace(scorer, weights=weights)
    got = lowered.log_density(every.loc[slots]).diagonal()  # each mean at its own column
    torch.testing.assert_close(got, at_zero[slots], rtol=0, atol=1e-9)
