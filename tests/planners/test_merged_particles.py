"""The IG computed once per distinct particle (planners/distinct.py) is Algorithm 2's IG.

The planner merges copies and relabellings of a particle (with equal weights) and draws
``copies · J`` pseudo-observations for each merged one, as counts
(``rng.multinomial_counts``) in the support sampler, one ``J`` per original particle in the
component sampler. The mean of Algorithm 2's estimate given the particles is checked elsewhere
(test_independent_ig.py); merging could keep the mean and still change the law, e.g. by
drawing ``J`` instead of ``copies · J`` for a merged particle (its variance is then ``copies``
times too large). So here, against tests/planners/independent_ig.py (numpy/scipy only, one
particle at a time):

- the variance of the sampled estimate over seeds is Algorithm 2's, ``Σ_r v_r² Var_{p_r}
  (ratio_r) / J`` with ``ratio_r(s) = log f_r(s) − log Σ_r' ω_r' f_r'(s)`` (independent draws
  per particle), within 35 % (300 seeds: the sample variance's relative standard error is
  about 8 %); the mean within 5 standard errors of the exact value;
- the multinomial counts have the multinomial law (chi-square against scipy's pmf);
- the exact IG of a state with every particle doubled (weights halved) is the state's own, to
  1e-12: merging changes nothing but the rounding.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch
from independent_ig import log_joint_predictive
from scipy import stats
from scipy.special import logsumexp
from test_independent_ig import CANDIDATES, setting  # noqa: F401  (the fixture)

from spcoae_torch.engine.particles import ParticleState
from spcoae_torch.planners.distinct import distinct_particles
from spcoae_torch.planners.information_gain import InformationGain
from spcoae_torch.rng import multinomial_counts

J, SEEDS = 4, 300


def reference_moments(exported, hyper, form: str) -> tuple[np.ndarray, np.ndarray]:
    """The exact IG per pseudo-observation ``[A]`` and the variance ``[A]`` of Algorithm 2's
    estimate (``J`` independent draws per particle, averaged), one particle at a time."""
    w = exported["weights"] / exported["weights"].sum()
    R = len(w)
    means, variances = [], []
    for candidate in CANDIDATES:
        log_f = np.array(
            [
                log_joint_predictive(
                    exported["concepts"][r], exported["positions"][r], exported["xs"],
                    exported["bags"], candidate, hyper,
                )
                for r in range(R)
            ]
        )  # fmt: skip  # log p(x_a, s | Z^r) [R, G]
        log_px = logsumexp(log_f, axis=1)
        p = np.exp(log_f - log_px[:, None])  # p(s | x_a, Z^r)
        ratio = log_f - logsumexp(np.log(w)[:, None] + log_f, axis=0)  # [R, G]
        v = w if form == "paper" else np.exp(np.log(w) + log_px - logsumexp(np.log(w) + log_px))
        per_mean = (p * ratio).sum(1)
        per_var = (p * (ratio - per_mean[:, None]) ** 2).sum(1)
        means.append((v * per_mean).sum())
        variances.append((v**2 * per_var).sum() / J)
    return np.array(means), np.array(variances)


@pytest.mark.parametrize("form", ["paper", "bayes"])
@pytest.mark.parametrize("sampler", ["support", "component"])
def test_the_merged_estimate_has_algorithm_2_s_mean_and_variance(setting, sampler, form):  # noqa: F811
    name, model, pf, exported, hyper = setting
    merged = distinct_particles(model, pf.state, pf.weights(), equal_weights=True)
    assert int(merged.copies.max()) > 1, f"{name}: nothing merged, the test would be idle"
    mean, variance = reference_moments(exported, hyper, form)
    planner = InformationGain(form, J, sampler=sampler, normalise=True)
    xy = {"position": torch.as_tensor(CANDIDATES)}
    draws = torch.stack(
        [
            planner.score(
                model, pf.state, xy, weights=pf.weights(),
                generator=torch.Generator().manual_seed(seed),
            ).utilities
            for seed in range(SEEDS)
        ]
    ).numpy()  # fmt: skip
    z = (draws.mean(0) - mean) / np.sqrt(variance / SEEDS)
    assert (np.abs(z) < 5).all(), z
    np.testing.assert_allclose(draws.var(0, ddof=1) / variance, 1.0, atol=0.35)


def test_multinomial_counts_have_the_multinomial_law():
    """Every outcome of ``n = 4`` draws over 3 values (one of weight 0 between them, weights
    unnormalised) against scipy's pmf: chi-square p > 1e-3 over 15 outcomes; the counts of a
    row of total 0 are 0."""
    weights = torch.tensor([2.0, 0.0, 1.0, 5.0], dtype=torch.float64)
    generator = torch.Generator().manual_seed(0)
    n, draws = 4, 40000
    counts = multinomial_counts(weights.expand(draws, 4), torch.tensor(float(n)), generator)
    assert (counts[:, 1] == 0).all() and (counts.sum(-1) == n).all()
    outcomes = [c for c in itertools.product(range(n + 1), repeat=3) if sum(c) == n]
    keyed = (counts[:, [0, 2, 3]] * torch.tensor([25.0, 5.0, 1.0], dtype=torch.float64)).sum(-1)
    seen = torch.stack([(keyed == 25 * a + 5 * b + c).sum() for a, b, c in outcomes]).numpy()
    assert seen.sum() == draws
    pmf = stats.multinomial(n, np.array([2.0, 1.0, 5.0]) / 8).pmf(np.array(outcomes))
    assert stats.chisquare(seen, pmf * draws).pvalue > 1e-3
    none = multinomial_counts(weights.expand(3, 4), torch.zeros(3, dtype=torch.float64), generator)
    assert (none == 0).all()


def test_copies_and_draw_rows(setting):  # noqa: F811
    """Copies sum to R; each group's first particle is its representative; draw_rows lists
    each group ``copies`` times; unequal weights stay apart only with ``equal_weights``."""
    _, model, pf, _, _ = setting
    w = pf.weights()
    merged = distinct_particles(model, pf.state, w, equal_weights=True)
    R, D = pf.state.num_particles, merged.state.num_particles
    assert int(merged.copies.sum()) == R and (merged.copies >= 1).all()
    assert torch.equal(torch.bincount(merged.draw_rows(), minlength=D), merged.copies)
    assert torch.equal(merged.draw_rows(), merged.draw_rows().sort().values)
    for g in range(D):
        group = w[merged.inverse == g]
        assert (group == group[0]).all()
    torch.testing.assert_close(
        merged.weights, torch.zeros(D, dtype=w.dtype).index_add_(0, merged.inverse, w)
    )
    tilted = w * (1 + 1e-6 * torch.arange(R, dtype=w.dtype))
    apart = distinct_particles(model, pf.state, tilted / tilted.sum(), equal_weights=True)
    together = distinct_particles(model, pf.state, tilted / tilted.sum())
    assert apart.state.num_particles == R
    assert (
        together.state.num_particles == distinct_particles(model, pf.state, w).state.num_particles
    )


def test_doubling_every_particle_leaves_the_exact_ig(setting):  # noqa: F811
    _, model, pf, _, _ = setting
    w = pf.weights()
    state = pf.state
    doubled = ParticleState(
        n_ci=torch.cat([state.n_ci, state.n_ci]),
        stats={n: {k: torch.cat([t, t]) for k, t in s.items()} for n, s in state.stats.items()},
        log_weights=torch.cat([state.log_weights, state.log_weights]),
        log_evidence=state.log_evidence,
    )
    xy = {"position": torch.as_tensor(CANDIDATES)}
    for form in ("paper", "conditional", "bayes"):
        planner = InformationGain(form, J, mode="exact")
        once = planner.score(model, state, xy, weights=w).utilities
        twice = planner.score(model, doubled, xy, weights=torch.cat([w, w]) / 2).utilities
        torch.testing.assert_close(twice, once, rtol=1e-12, atol=1e-12)
